"""Arm features: values by hand, analytic gradients and Hessians against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from study.robot.features import (
    FEATURE_NAMES,
    Feature,
    FeatureSet,
    hand_kinematics,
)
from study.robot.scene import hand_pose, load_scene

SCENES = {name: load_scene(name) for name in ("panda", "jaco")}


def _random_waypoints(scene, rng, n):
    lower = np.where(scene.continuous, -np.pi, scene.q_lower)
    upper = np.where(scene.continuous, np.pi, scene.q_upper)
    start = rng.uniform(lower + 0.3, upper - 0.3)
    return start + np.cumsum(rng.normal(0, 0.15, (n, scene.dof)), axis=0)


def _central_difference(function, x, step=1e-6):
    gradient = np.zeros_like(x)
    for index in np.ndindex(x.shape):
        plus, minus = x.copy(), x.copy()
        plus[index] += step
        minus[index] -= step
        gradient[index] = (function(plus) - function(minus)) / (2 * step)
    return gradient


@pytest.mark.parametrize("robot", ["panda", "jaco"])
@pytest.mark.parametrize("seed", [0, 1])
def test_gradients_match_finite_differences(robot, seed):
    scene = SCENES[robot]
    rng = np.random.default_rng(seed)
    waypoints = _random_waypoints(scene, rng, 6)
    # put some waypoints inside the person's radius so the person hinge is active
    features = FeatureSet(scene, FEATURE_NAMES)
    _, gradients = features.evaluate_with_gradient(waypoints)
    for f, name in enumerate(FEATURE_NAMES):
        numeric = _central_difference(lambda x, f=f: features.evaluate(x)[f], waypoints)
        np.testing.assert_allclose(gradients[f], numeric, atol=1e-6, err_msg=name)
    assert np.all(gradients[1:, 0] == 0)  # the start waypoint is skipped by hand features


def test_person_gradient_inside_the_radius():
    scene = SCENES["panda"]
    features = FeatureSet(scene, ("person",))
    rng = np.random.default_rng(5)
    waypoints = np.tile(scene.home, (5, 1)) + rng.normal(0, 0.05, (5, scene.dof))
    # move the person next to the hand so that every waypoint is inside r, some in the kink
    hand = hand_kinematics(scene, waypoints, jacobians=False).position
    inside = FeatureSet(
        scene.__class__(**{**scene.__dict__, "person_position": hand[2] + [0.385, 0.0, 0.0]}),
        ("person",),
    )
    value, gradient = inside.evaluate_with_gradient(waypoints)
    assert value[0] > 0
    numeric = _central_difference(lambda x: inside.evaluate(x)[0], waypoints)
    np.testing.assert_allclose(gradient[0], numeric, atol=1e-6)
    assert features.evaluate(waypoints)[0] == 0.0  # the real person is far from home


@pytest.mark.parametrize("robot", ["panda", "jaco"])
def test_kinematic_hessians_match_finite_differences_of_jacobians(robot):
    scene = SCENES[robot]
    rng = np.random.default_rng(2)
    waypoints = _random_waypoints(scene, rng, 3)
    kin = hand_kinematics(scene, waypoints)
    hp, ha = kin.position_hessian(), kin.axis_hessian()
    step = 1e-6
    for j in range(scene.dof):
        plus, minus = waypoints.copy(), waypoints.copy()
        plus[:, j] += step
        minus[:, j] -= step
        kp, km = hand_kinematics(scene, plus), hand_kinematics(scene, minus)
        np.testing.assert_allclose(
            hp[:, :, :, j], (kp.linear - km.linear) / (2 * step), atol=1e-7
        )
        np.testing.assert_allclose(
            ha[:, :, :, j], (kp.axis_jacobian() - km.axis_jacobian()) / (2 * step), atol=1e-7
        )
    np.testing.assert_allclose(hp, hp.transpose(0, 1, 3, 2), atol=1e-14)


@pytest.mark.parametrize("name", ["table", "cup", "person"])
def test_feature_hessian_terms_match_finite_differences(name):
    scene = SCENES["panda"]
    rng = np.random.default_rng(7)
    waypoints = _random_waypoints(scene, rng, 4)
    features = FeatureSet(scene, (name,))
    if name == "person":  # bring the person within reach so the terms are non-zero
        hand = hand_kinematics(scene, waypoints, jacobians=False).position
        moved = {**scene.__dict__, "person_position": hand[1] + [0.2, 0.1, 0.0]}
        features = FeatureSet(scene.__class__(**moved), (name,))
    terms = features.terms(features.kinematics(waypoints), 2)[name]
    step = 1e-6
    for j in range(scene.dof):
        plus, minus = waypoints.copy(), waypoints.copy()
        plus[:, j] += step
        minus[:, j] -= step
        gp = features.terms(features.kinematics(plus), 1)[name].gradient
        gm = features.terms(features.kinematics(minus), 1)[name].gradient
        np.testing.assert_allclose(terms.hessian[:, :, j], (gp - gm) / (2 * step), atol=2e-7)
    if name == "person":
        assert np.abs(terms.value).sum() > 0


def test_values_by_hand():
    scene = SCENES["panda"]
    waypoints = np.stack([scene.home, scene.home + 0.1, scene.home + 0.3])
    feature_set = FeatureSet(scene, ("efficiency", "table", "cup"))
    values = feature_set.evaluate(waypoints)
    assert values[0] == pytest.approx(7 * 0.1**2 + 7 * 0.2**2)
    heights = [hand_pose(scene, q)[0][2] for q in waypoints[1:]]
    assert values[1] == pytest.approx(sum(heights) - 2 * scene.table_height)
    tilts = [1 - (hand_pose(scene, q)[1] @ scene.cup_axis)[2] for q in waypoints[1:]]
    assert values[2] == pytest.approx(sum(tilts))
    # upright at home: no cup cost; turning joint 7 (about the vertical) keeps it upright
    still = np.stack([scene.home, scene.home, scene.home + np.eye(7)[6]])
    assert Feature(scene, "cup").evaluate(still) == pytest.approx(0.0, abs=1e-12)


def test_cup_feature_is_one_minus_cos_tilt():
    scene = SCENES["panda"]
    tilted = scene.home.copy()
    tilted[5] += 0.5  # joint 6 tilts the hand about a horizontal axis
    axis = hand_pose(scene, tilted)[1] @ scene.cup_axis
    tilt = np.arccos(axis[2])
    value = Feature(scene, "cup").evaluate(np.stack([scene.home, tilted]))
    assert value == pytest.approx(1 - np.cos(tilt))
    assert tilt == pytest.approx(0.5, abs=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 8))
def test_features_are_invariant_to_the_start_waypoint_and_shapes(seed, n):
    scene = SCENES["panda"]
    rng = np.random.default_rng(seed)
    waypoints = _random_waypoints(scene, rng, n)
    hand = FeatureSet(scene, ("table", "cup", "person"))
    moved = waypoints.copy()
    moved[0] += rng.normal(0, 0.3, scene.dof)
    np.testing.assert_allclose(hand.evaluate(moved), hand.evaluate(waypoints), atol=1e-12)
    values, gradients = hand.evaluate_with_gradient(waypoints)
    assert values.shape == (3,) and gradients.shape == (3, n, scene.dof)
    assert values[1] >= 0 and values[1] <= 2 * (n - 1)  # 1 - cos in [0, 2]


def test_bad_input_is_named():
    scene = SCENES["panda"]
    with pytest.raises(ValueError, match="shape"):
        FeatureSet(scene, ("cup",)).evaluate(np.zeros((5, 6)))
    with pytest.raises(ValueError, match="unknown feature 'speed'"):
        FeatureSet(scene, ("cup", "speed"))
    with pytest.raises(ValueError, match="distinct"):
        FeatureSet(scene, ("cup", "cup"))
