"""The default tasks: poses as documented, and the theta0 plan visibly wrong against theta*."""

from __future__ import annotations

import numpy as np
import pytest

from study.robot.features import hand_kinematics
from study.robot.scene import hand_pose, load_scene
from study.robot.tasks import (
    HANDOVER_POSITION,
    PLACE_POSITION,
    SHELF_PLACE_POSITION,
    SHELF_POSITION,
    TaskSpec,
    default_tasks,
    efficiency_weight,
    solve_ik,
)

ROBOTS = ("panda", "jaco")


def _tilt_degrees(scene, q):
    axis = hand_pose(scene, q)[1] @ scene.cup_axis
    return float(np.degrees(np.arccos(np.clip(axis[2], -1, 1))))


def _profile(scene, plan):
    kin = hand_kinematics(scene, plan.trajectory.waypoints, jacobians=False)
    tilt = np.degrees(np.arccos(np.clip(kin.axis[:, 2], -1, 1)))
    return kin.position[1:, 2].mean(), tilt


@pytest.mark.parametrize("robot", ROBOTS)
def test_task_poses_are_as_documented(robot):
    scene = load_scene(robot)
    tasks = default_tasks(robot)
    assert set(tasks) == {"familiarisation", "one_feature", "two_feature"}
    one, two = tasks["one_feature"], tasks["two_feature"]
    start = hand_pose(scene, one.start)[0]
    assert np.linalg.norm(start - HANDOVER_POSITION[robot]) < 2e-3
    assert np.linalg.norm(start[:2] - scene.person_position[:2]) < 0.4  # near the person
    assert _tilt_degrees(scene, one.start) < 1.0
    np.testing.assert_allclose(hand_pose(scene, one.goal_q)[0], PLACE_POSITION, atol=2e-3)
    assert _tilt_degrees(scene, one.goal_q) < 1.0
    familiarisation = tasks["familiarisation"]
    np.testing.assert_allclose(hand_pose(scene, familiarisation.goal_q)[0],
                               SHELF_PLACE_POSITION, atol=3e-3)  # fmt: skip
    assert _tilt_degrees(scene, familiarisation.goal_q) < 2.0
    shelf = hand_pose(scene, familiarisation.start)[0]
    if robot == "panda":
        assert np.linalg.norm(shelf - SHELF_POSITION[robot]) < 2e-3
        assert _tilt_degrees(scene, familiarisation.start) < 1.0
    else:  # the JACO's familiarisation starts tilted
        assert 30 < _tilt_degrees(scene, familiarisation.start) < 40
    assert 30 < _tilt_degrees(scene, two.start) < 40  # Task 2: the cup starts tilted
    np.testing.assert_allclose(two.goal_position, PLACE_POSITION)
    for task in tasks.values():
        assert np.all(task.start >= scene.q_lower) and np.all(task.start <= scene.q_upper)
        assert task.theta0.tolist() == [0.0, 0.0]
        assert task.feature_names == ("cup", "table")
    assert tasks["familiarisation"].theta_star.tolist() == [1.0, 0.0]
    assert one.theta_star.tolist() == [0.0, 1.0]
    assert two.theta_star.tolist() == [1.0, 1.0]


@pytest.mark.parametrize("robot", ROBOTS)
def test_initial_trajectory_is_visibly_too_high_and_tilted_in_task_two(robot):
    scene = load_scene(robot)
    for name in ("one_feature", "two_feature"):
        task = default_tasks(robot)[name]
        planner = task.planner(scene)
        initial, ideal = planner.plan(task.theta0), planner.plan(task.theta_star)
        assert initial.converged and ideal.converged
        high, _ = _profile(scene, initial)
        low, _ = _profile(scene, ideal)
        assert high - low > 0.1, (name, high, low)  # mean hand height, metres
        assert ideal.features[1] < 0.6 * initial.features[1]  # table feature
        for plan in (initial, ideal):  # the study's 20 s horizon keeps speeds moderate
            steps = np.diff(plan.trajectory.waypoints, axis=0)
            speed = np.abs(steps / np.diff(plan.trajectory.times)[:, None])
            assert np.all(speed < 0.7 * scene.velocity_limits), name
        if name == "two_feature":
            assert initial.features[0] > 5 * ideal.features[0]  # the cup stays tilted
            assert initial.features[0] > 0.5


def test_panda_familiarisation_tilts_the_cup_mid_task_only_under_theta0():
    scene = load_scene("panda")
    task = default_tasks("panda")["familiarisation"]
    planner = task.planner(scene)
    _, tilt0 = _profile(scene, planner.plan(task.theta0))
    _, tilt_star = _profile(scene, planner.plan(task.theta_star))
    assert tilt0[0] < 1 and tilt0[-1] < 1  # upright at both ends
    assert tilt0.max() > 25
    assert tilt_star.max() < 10


def test_solve_ik_reaches_a_reachable_target():
    scene = load_scene("panda")
    q = solve_ik(scene, np.array([0.5, 0.1, 0.3]))
    position, _ = hand_pose(scene, q)
    np.testing.assert_allclose(position, [0.5, 0.1, 0.3], atol=1e-4)
    assert _tilt_degrees(scene, q) < 0.5


def test_task_spec_validation_names_the_problem():
    task = default_tasks("panda")["one_feature"]
    with pytest.raises(ValueError, match="theta_star needs one weight per feature"):
        TaskSpec(name="x", robot="panda", feature_names=("cup", "table"), theta0=(0, 0),
                 theta_star=(1,), start=task.start, goal_q=task.goal_q)  # fmt: skip
    with pytest.raises(ValueError, match="exactly one of goal_q, goal_position"):
        TaskSpec(name="x", robot="panda", feature_names=("cup",), theta0=(0,),
                 theta_star=(1,), start=task.start)  # fmt: skip
    with pytest.raises(ValueError, match="no default tasks for robot 'ur5'"):
        default_tasks("ur5")
    with pytest.raises(ValueError, match="is for panda, not jaco"):
        task.planner(load_scene("jaco"))


def test_efficiency_weight_is_n_minus_one_and_resolution_independent():
    scene = load_scene("panda")
    task = default_tasks("panda")["one_feature"]
    assert task.planner(scene).efficiency_weight == task.n_waypoints - 1
    # (N - 1) * sum of squared steps of one path is the same at any resolution
    s = np.linspace(0, 1, 200)[:, None]
    path = task.start + np.sin(np.pi * s / 2) * (task.goal_q - task.start)
    values = []
    for n in (10, 20, 40):
        waypoints = path[np.linspace(0, 199, n).round().astype(int)]
        values.append(efficiency_weight(n) * np.sum(np.diff(waypoints, axis=0) ** 2))
    np.testing.assert_allclose(values, values[1], rtol=0.02)
    fixed = TaskSpec(name="x", robot="panda", feature_names=("cup", "table"), theta0=(0, 0),
                     theta_star=(0, 1), start=task.start, goal_q=task.goal_q,
                     efficiency_weight=1.0)  # fmt: skip
    assert fixed.planner(scene).efficiency_weight == 1.0
    with pytest.raises(ValueError, match="efficiency_weight must be positive"):
        TaskSpec(name="x", robot="panda", feature_names=("cup",), theta0=(0,), theta_star=(1,),
                 start=task.start, goal_q=task.goal_q, efficiency_weight=0.0)  # fmt: skip
