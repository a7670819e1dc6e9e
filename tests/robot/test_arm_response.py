"""scripts/arm_response.py linearises the update of one push at a pose; on a plan that
holds that pose, the exact update (the deformation of paper Eq. 3, the features of the
deformed waypoints, Eq. 7) must agree with it to first order, on our Panda and, when the
authors' recorded study is at ../shared/data, on their JACO2."""

from pathlib import Path

import numpy as np
import pytest

from study.design import load_design
from study.robot.deform import deform, propagation_vector
from study.robot.types import Trajectory

ROOT = Path(__file__).resolve().parents[2]
AUTHORS = ROOT.parent / "shared" / "data" / "iact_control"


def _study():
    design = load_design(ROOT / "protocol" / "hri2018.toml")
    return {"thresholds": np.zeros(7), "mu": design.interaction.admittance_gain,
            "alpha": np.asarray(design.learner.alpha, dtype=float),
            "weights": propagation_vector(design.interaction.deformation_window)}


def _exact(features, q, jacobian, wrench, study):
    """-alpha (Phi(xi_c) - Phi(xi)) on a still plan at q (10 waypoints), pushed at 0."""
    still = Trajectory(waypoints=np.repeat(q[None, :], 10, axis=0),
                       times=np.linspace(0.0, 9.0, 10))
    corrected = deform(still, 0, study["mu"] * (jacobian.T @ wrench), window=5)
    before = sum(features(w) for w in still.waypoints[1:])
    after = sum(features(w) for w in corrected.waypoints[1:])
    return -study["alpha"] * (after - before)


def _check(script, features, q, jacobian, study):
    gradient = script._gradient(features, q)
    for wrench in (np.r_[0.0, 0.0, -2.0, 0.0, 0.0, 0.0], np.r_[0.0, 0.0, 0.0, 0.2, -0.1, 0.0]):
        errors = []
        for scale in (1.0, 0.5):
            linear = script._update(jacobian, gradient, scale * wrench, **study)
            exact = _exact(features, q, jacobian, scale * wrench, study)
            assert np.linalg.norm(linear) > 1e-4
            np.testing.assert_allclose(linear, exact, rtol=0.1, atol=1e-5)
            errors.append(np.linalg.norm(linear - exact))
        # first order: half the push, a quarter of the error (second-order remainder)
        assert errors[1] < 0.3 * errors[0] + 1e-12


def test_the_panda_update_is_the_exact_one_to_first_order(load_script):
    from study.robot.scene import load_scene

    script, study = load_script("arm_response"), _study()
    scene = load_scene("panda")
    arm = script.PandaArm(scene, ("cup", "table"))
    q = np.array(scene.home) + np.array([0.1, 0.2, 0.0, -0.2, 0.3, 0.6, 0.0])  # cup tilted
    _check(script, arm.features, q, arm.jacobian(q), study)


@pytest.mark.skipif(not AUTHORS.is_dir(), reason="the authors' recorded study is not here")
def test_the_jaco_update_is_the_exact_one_to_first_order(load_script):
    script, study = load_script("arm_response"), _study()
    arm = script.JacoArm(AUTHORS)
    q = np.array(arm.protocol["tasks"]["one_feature"]["start"])
    _check(script, arm.features, q, arm.jacobian(q), study)
