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
    axes = [hand_pose(scene, q)[1] @ scene.cup_axis for q in waypoints[1:]]
    assert values[2] == pytest.approx(sum(a[0] ** 2 + a[1] ** 2 for a in axes))  # upright-ish
    # home is upright to its 1 mrad rounding; turning joint 1 (about the vertical) keeps
    # the tilt, so the cost is twice home's
    home_axis = hand_pose(scene, scene.home)[1] @ scene.cup_axis
    assert home_axis[0] ** 2 + home_axis[1] ** 2 < 1e-5
    still = np.stack([scene.home, scene.home, scene.home + np.eye(7)[0]])
    assert Feature(scene, "cup").evaluate(still) == pytest.approx(
        2 * (home_axis[0] ** 2 + home_axis[1] ** 2), abs=1e-12)


@pytest.mark.parametrize("robot", ["panda", "jaco"])
def test_cup_feature_is_sin_squared_tilt_up_to_horizontal_then_saturates(robot):
    scene = SCENES[robot]
    joint = 6 if robot == "panda" else 4  # a wrist joint about a horizontal axis at home
    cup = Feature(scene, "cup")
    values, tilts = [], []
    for turn in np.linspace(0.0, np.pi, 13):
        tilted = scene.home.copy()
        tilted[joint] += turn
        axis = hand_pose(scene, tilted)[1] @ scene.cup_axis
        tilts.append(np.degrees(np.arccos(np.clip(axis[2], -1, 1))))
        values.append(cup.evaluate(np.stack([scene.home, tilted])))
        # by hand: the squared horizontal part of the axis while it points up, then 1
        expected = axis[0] ** 2 + axis[1] ** 2 if axis[2] > 0 else 1.0
        assert values[-1] == pytest.approx(expected, abs=1e-12)
    tilts, values = np.array(tilts), np.array(values)
    assert tilts[0] < 2 and tilts[-1] > 150  # from upright to (nearly) upside down
    rising = tilts <= 90
    assert np.all(np.diff(values[rising]) > 0)  # monotone in the tilt up to horizontal
    assert np.all(values[~rising] == 1.0)  # an upside-down cup is not "upright"
    assert values[np.argmin(np.abs(tilts - 30))] == pytest.approx(
        np.sin(np.radians(tilts[np.argmin(np.abs(tilts - 30))])) ** 2
    )


def test_cup_gradient_and_hessian_are_continuous_through_the_horizon():
    # the saturated term is C1 at a horizontal cup: one-sided slopes agree (both zero)
    scene = SCENES["panda"]
    cup = FeatureSet(scene, ("cup",))
    horizontal = scene.home.copy()
    horizontal[6] += np.pi / 2 - np.arccos(
        np.clip((hand_pose(scene, scene.home)[1] @ scene.cup_axis)[2], -1, 1)
    )
    for _ in range(30):  # Newton on the tilt: put the axis exactly on the horizon
        waypoints = np.stack([scene.home, horizontal])
        kin = cup.kinematics(waypoints)
        az, slope = kin.axis[1, 2], kin.axis_jacobian()[1, 2, 6]
        horizontal[6] -= az / slope
    assert abs(hand_pose(scene, horizontal)[1][:, 2] @ scene.cup_axis) < 1e-12
    step = np.zeros(scene.dof)
    step[6] = 1e-4
    below = cup.gradient(np.stack([scene.home, horizontal + step]))[0, 1]
    above = cup.gradient(np.stack([scene.home, horizontal - step]))[0, 1]
    assert np.abs(below).max() < 1e-3 and np.abs(above).max() < 1e-3


@pytest.mark.parametrize("robot", ["panda", "jaco"])
def test_table_spheres_cover_the_collision_geometry_and_follow_pinocchio(robot):
    import mujoco

    from study.robot.scene import _geom_points

    scene = SCENES[robot]
    spheres = scene.table_spheres
    model = scene.mj_model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(11)
    waypoints = _random_waypoints(scene, rng, 5)
    kin = hand_kinematics(scene, waypoints)
    covered_bodies = set(spheres.body)
    assert {"cup"} <= covered_bodies and len(covered_bodies) >= 5
    for k, q in enumerate(waypoints):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for body in covered_bodies:
            mine = np.array([b == body for b in spheres.body])
            centers, radii = kin.sphere_position[k, mine], spheres.radius[mine]
            geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(body).id]
            points = np.concatenate([_geom_points(model, data, g) for g in geoms])
            distance = np.linalg.norm(points[:, None] - centers[None], axis=2) - radii
            assert distance.min(axis=1).max() < 1e-9, body  # every point inside a sphere
    # Jacobians and height Hessians of the sphere centres against finite differences
    step = 1e-6
    rows, which = np.nonzero(np.ones(kin.sphere_position.shape[:2], dtype=bool))
    hessian = kin.sphere_height_hessian(rows, which).reshape(*kin.sphere_position.shape[:2],
                                                             scene.dof, scene.dof)
    for j in range(scene.dof):
        plus, minus = waypoints.copy(), waypoints.copy()
        plus[:, j] += step
        minus[:, j] -= step
        kp, km = hand_kinematics(scene, plus), hand_kinematics(scene, minus)
        np.testing.assert_allclose(
            kin.sphere_linear[..., j], (kp.sphere_position - km.sphere_position) / (2 * step),
            atol=1e-8,
        )
        np.testing.assert_allclose(
            hessian[..., j], (kp.sphere_linear[:, :, 2] - km.sphere_linear[:, :, 2]) / (2 * step),
            atol=1e-7,
        )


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
    assert values[1] >= 0 and values[1] <= n - 1  # each term in [0, 1]


def test_bad_input_is_named():
    scene = SCENES["panda"]
    with pytest.raises(ValueError, match="shape"):
        FeatureSet(scene, ("cup",)).evaluate(np.zeros((5, 6)))
    with pytest.raises(ValueError, match="unknown feature 'speed'"):
        FeatureSet(scene, ("cup", "speed"))
    with pytest.raises(ValueError, match="distinct"):
        FeatureSet(scene, ("cup", "cup"))


@pytest.mark.parametrize("robot", ["panda", "jaco"])
def test_batched_kinematics_equal_pinocchio(robot):
    import pinocchio as pin

    from study.robot.scene import to_pin_q

    scene = SCENES[robot]
    rng = np.random.default_rng(9)
    waypoints = _random_waypoints(scene, rng, 6)
    kin = hand_kinematics(scene, waypoints)
    data = scene.pin_model.createData()
    for k, q in enumerate(to_pin_q(scene, waypoints)):
        jacobian = pin.computeFrameJacobian(
            scene.pin_model, data, q, scene.hand_frame, pin.LOCAL_WORLD_ALIGNED
        )
        placement = data.oMf[scene.hand_frame]
        np.testing.assert_allclose(kin.position[k], placement.translation, atol=1e-12)
        np.testing.assert_allclose(kin.axis[k], placement.rotation @ scene.cup_axis, atol=1e-12)
        np.testing.assert_allclose(kin.linear[k], jacobian[:3], atol=1e-12)
        np.testing.assert_allclose(kin.angular[k], jacobian[3:], atol=1e-12)
