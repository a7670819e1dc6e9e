"""The arm planner: optimality, exact Hessian, implicit d Phi / d theta, warm starts, limits."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from study.design import load_design
from study.robot.features import hand_kinematics
from study.robot.planner import ArmPlanner, PlannerOptions
from study.robot.scene import load_scene

PROTOCOLS = Path(__file__).resolve().parents[2] / "protocol"
DESIGNS = {"panda": load_design(PROTOCOLS / "hri2018.toml"),
           "jaco": load_design(PROTOCOLS / "hri2018-kinova-j2s6s200.toml")}
PANDA = load_scene("panda")
TASKS = DESIGNS["panda"].tasks
TIGHT = PlannerOptions(gradient_tolerance=1e-11)


def _planner(task="one_feature", *, n=10, scene=PANDA, options=TIGHT):
    spec = TASKS[task]
    return ArmPlanner(
        scene, start=spec.start, goal_q=spec.goal, goal_position=spec.goal_position,
        feature_names=("cup", "table"), n_waypoints=n, horizon=20.0, efficiency_weight=1.0,
        options=options,
    )  # fmt: skip


def _protocol_planner(robot, task, scene):
    from study.assembly import planner_factory

    return planner_factory(DESIGNS[robot], task, scene)()


def _free_gradient(planner, plan):
    _, gradient = planner.cost_and_gradient(plan.trajectory.waypoints, plan.theta)
    rows = np.arange(1, planner.n_waypoints - (planner.goal_position is None))
    waypoints = plan.trajectory.waypoints[rows]
    at_bound = (waypoints <= PANDA.q_lower + 1e-9) | (waypoints >= PANDA.q_upper - 1e-9)
    return gradient[rows][~at_bound]


def _central_jacobian(planner, plan, step=1e-4):
    jacobian = np.empty((2, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = step
        up = planner.plan(plan.theta + e, warm_start=plan.trajectory)
        down = planner.plan(plan.theta - e, warm_start=plan.trajectory)
        assert up.converged and down.converged
        jacobian[:, i] = (up.features - down.features) / (2 * step)
    return jacobian


@pytest.mark.parametrize("task", ["one_feature", "two_feature"])
@pytest.mark.parametrize("theta", [(0.0, 1.0), (0.7, 0.4), (-0.5, -0.3)])
def test_plan_is_a_stationary_point_within_the_limits(task, theta):
    planner = _planner(task)
    plan = planner.plan(np.array(theta))
    assert plan.converged
    assert np.abs(_free_gradient(planner, plan)).max() < 1e-8
    waypoints = plan.trajectory.waypoints
    np.testing.assert_array_equal(waypoints[0], TASKS[task].start)
    assert np.all(waypoints >= PANDA.q_lower) and np.all(waypoints <= PANDA.q_upper)
    heights = hand_kinematics(PANDA, waypoints, jacobians=False).position[:, 2]
    # the squared hinge lets the hand sink at most gradient / (2 w) below the clearance
    assert heights[1:].min() > planner.options.clearance - 0.005
    if planner.goal_position is not None:
        end = hand_kinematics(PANDA, waypoints[-1:], jacobians=False).position[0]
        assert np.linalg.norm(end - planner.goal_position) < 0.005
    np.testing.assert_allclose(plan.trajectory.times, np.linspace(0, 20.0, 10))
    assert all(b <= a + 1e-12 for a, b in zip(plan.trace, plan.trace[1:], strict=False))
    assert plan.cost == pytest.approx(plan.trace[-1])
    np.testing.assert_allclose(plan.features, planner.feature_set.evaluate(waypoints))


def test_zero_weights_and_a_joint_goal_give_the_straight_line():
    planner = _planner("one_feature")
    plan = planner.plan(np.zeros(2))
    spec = TASKS["one_feature"]
    s = np.linspace(0, 1, 10)[:, None]
    # the straight line stays above the clearance here, so it is the efficiency optimum
    line = spec.start + s * (spec.goal - spec.start)
    np.testing.assert_allclose(plan.trajectory.waypoints, line, atol=1e-9)


@pytest.mark.parametrize("task", ["one_feature", "two_feature"])
def test_planner_hessian_matches_finite_differences(task):
    planner = _planner(task, n=5)
    rng = np.random.default_rng(4)
    waypoints = planner.plan(np.array([0.3, 0.8])).trajectory.waypoints.copy()
    rows = np.arange(1, 5 if planner.goal_position is not None else 4)
    # off the optimum; a joint goal stays where it is (midpoint terms couple it to row 3)
    waypoints[rows] += rng.normal(0, 0.05, waypoints[rows].shape)
    theta = np.array([0.3, 0.8])
    hessian = planner.hessian(waypoints, theta)
    heights = hand_kinematics(PANDA, waypoints, jacobians=False).position[rows, 2]
    assert np.any(heights < planner.options.clearance)  # the table hinge is part of the test
    step = 1e-6
    numeric = np.empty_like(hessian)
    for column, (row, joint) in enumerate(np.ndindex(len(rows), PANDA.dof)):
        plus, minus = waypoints.copy(), waypoints.copy()
        plus[rows[row], joint] += step
        minus[rows[row], joint] -= step
        g_plus = planner.cost_and_gradient(plus, theta)[1][rows].ravel()
        g_minus = planner.cost_and_gradient(minus, theta)[1][rows].ravel()
        numeric[:, column] = (g_plus - g_minus) / (2 * step)
    np.testing.assert_allclose(hessian, numeric, atol=2e-5 * np.abs(numeric).max())
    np.testing.assert_allclose(hessian, hessian.T, atol=1e-9)


@pytest.mark.parametrize("task", ["one_feature", "two_feature"])
def test_implicit_jacobian_matches_replanning_and_a_refined_reference(task):
    planner = _planner(task)
    plan = planner.plan(np.array([0.4, 0.6]))
    implicit = planner.feature_jacobian(plan)
    reference = _central_jacobian(planner, plan)
    scale = np.abs(reference).max()
    np.testing.assert_allclose(implicit, reference, atol=1e-5 * scale)
    # F + 1 forward-difference re-solves carry an O(step) error
    replanned = planner.feature_jacobian_by_replanning(plan, step=1e-3)
    np.testing.assert_allclose(implicit, replanned, atol=5e-3 * scale)
    finer = planner.feature_jacobian_by_replanning(plan, step=1e-5)
    assert np.abs(finer - implicit).max() < np.abs(replanned - implicit).max()
    # dPhi_i / dtheta_i <= 0: raising a weight never raises its feature at a minimum
    assert np.all(np.diag(implicit) < 0)


def test_implicit_jacobian_without_the_solver_cache_and_at_active_joint_limits():
    # tighten a limit of the joint whose unconstrained plan leaves the range of its two ends
    # furthest (above the higher end or below the lower), to short of where the plan goes
    free_plan = _planner("one_feature").plan(np.array([0.2, 0.9]))
    waypoints = free_plan.trajectory.waypoints
    ends = waypoints[[0, -1]]
    beyond = np.vstack([waypoints.max(axis=0) - ends.max(axis=0),
                        ends.min(axis=0) - waypoints.min(axis=0)])  # rise, dip
    side, joint = np.unravel_index(np.argmax(beyond), beyond.shape)
    assert beyond[side, joint] > 0.06
    lower, upper = PANDA.q_lower.copy(), PANDA.q_upper.copy()
    if side == 0:
        upper[joint] = limit = waypoints[:, joint].max() - 0.05
    else:
        lower[joint] = limit = waypoints[:, joint].min() + 0.05
    task = TASKS["one_feature"]
    assert np.all((lower <= task.start) & (task.start <= upper))
    assert np.all((lower <= task.goal) & (task.goal <= upper))
    scene = dataclasses.replace(PANDA, q_lower=lower, q_upper=upper)
    planner = _planner("one_feature", scene=scene)
    plan = planner.plan(np.array([0.2, 0.9]))
    assert plan.converged
    assert np.sum(np.isclose(plan.trajectory.waypoints[:, joint], limit)) >= 1
    reference = _central_jacobian(planner, plan)
    implicit = planner.feature_jacobian(plan, reuse_solver_hessian=False)
    np.testing.assert_allclose(implicit, reference, atol=1e-5 * np.abs(reference).max())
    planner.plan(np.array([0.0, 0.0]))  # another optimum in the solver's cache
    np.testing.assert_allclose(planner.feature_jacobian(plan), implicit, atol=1e-12)


def test_warm_start_needs_fewer_iterations_and_finds_the_same_plan():
    planner = _planner("two_feature", n=20, options=PlannerOptions())
    previous = planner.plan(np.array([0.2, 0.3]))
    theta = np.array([0.35, 0.45])  # a correction's update (alpha = 2, |dPhi| ~ 0.1)
    cold = planner.plan(theta)
    warm = planner.plan(theta, warm_start=previous.trajectory)
    assert warm.converged and cold.converged
    assert warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.features, cold.features, atol=1e-6)
    # a warm start with another resolution is resampled
    coarse = previous.trajectory.with_waypoints(previous.trajectory.waypoints)
    resampled = _planner("two_feature", n=12, options=PlannerOptions()).plan(
        theta, warm_start=coarse
    )
    assert resampled.converged and resampled.trajectory.n_waypoints == 12


def test_lbfgsb_reaches_the_same_optimum_as_newton():
    theta = np.array([0.5, 0.5])
    newton = _planner("one_feature", n=6).plan(theta)
    lbfgsb = _planner(
        "one_feature", n=6, options=PlannerOptions(method="lbfgsb", max_iterations=3000,
                                                   gradient_tolerance=1e-7)
    ).plan(theta)  # fmt: skip
    np.testing.assert_allclose(lbfgsb.features, newton.features, atol=1e-4)
    assert newton.cost <= lbfgsb.cost + 1e-9


def test_jaco_plans_with_continuous_joints():
    jaco = load_scene("jaco")
    spec = DESIGNS["jaco"].tasks["two_feature"]
    planner = _protocol_planner("jaco", spec, jaco)
    plan = planner.plan(spec.theta_star)
    assert plan.converged
    end = hand_kinematics(jaco, plan.trajectory.waypoints[-1:], jacobians=False).position[0]
    assert np.linalg.norm(end - spec.goal_position) < 0.005
    implicit = planner.feature_jacobian(plan)
    assert implicit.shape == (2, 2) and np.all(np.diag(implicit) < 0)


def test_bad_input_is_rejected_with_a_clear_message():
    spec = TASKS["one_feature"]
    common = {"feature_names": ("cup", "table"), "n_waypoints": 10, "horizon": 20.0,
              "efficiency_weight": 1.0}
    with pytest.raises(ValueError, match="exactly one of goal_q"):
        ArmPlanner(PANDA, start=spec.start, goal_q=spec.goal, goal_position=(0.4, 0, 0.3),
                   **common)
    outside = spec.start.copy()
    outside[3] = 0.5
    with pytest.raises(ValueError, match="panda_joint4"):
        ArmPlanner(PANDA, start=outside, goal_q=spec.goal, **common)
    with pytest.raises(ValueError, match="below the table clearance"):
        ArmPlanner(PANDA, start=spec.start, goal_position=(0.4, 0.2, 0.05), **common)
    planner = _planner()
    with pytest.raises(ValueError, match="2 finite weights"):
        planner.plan(np.zeros(3))
    with pytest.raises(ValueError, match="fixed weight"):
        ArmPlanner(PANDA, start=spec.start, goal_q=spec.goal,
                   **{**common, "feature_names": ("efficiency",)})
    with pytest.raises(ValueError, match="method"):
        PlannerOptions(method="sqp")


STUDY_GRID = [(c, t) for c in (-1.0, -0.5, 0.0, 0.5, 1.0) for t in (-1.0, -0.5, 0.0, 0.5, 1.0)]
# bodies whose origins must stay above the table (the wrist hit it before the fix)
ORIGINS = {
    "panda": ("panda_link5", "panda_link6", "panda_link7", "panda_hand", "cup"),
    "jaco": ("j2s6s200_link_4", "j2s6s200_link_5", "j2s6s200_link_6", "cup"),
}


# The default suite plans the grid's corners, edges and centre (9 of 25 weights, where the
# extremes are); the slow one every weight and the JACO2 too.
CORNERS = [(c, t) for c in (-1.0, 0.0, 1.0) for t in (-1.0, 0.0, 1.0)]


@pytest.mark.parametrize(("robot", "grid"), [
    ("panda", CORNERS),
    pytest.param("panda", STUDY_GRID, marks=pytest.mark.slow),
    pytest.param("jaco", STUDY_GRID, marks=pytest.mark.slow),
], ids=["panda-corners", "panda-grid", "jaco-grid"])
def test_no_weight_on_the_study_grid_plans_through_the_table(robot, grid):
    import mujoco
    import pinocchio as pin

    from study.arms.control import TrackingReference
    from study.robot.scene import to_pin_q

    scene = PANDA if robot == "panda" else load_scene(robot)
    model, data = scene.mj_model, mujoco.MjData(scene.mj_model)
    table = model.geom("table").id
    pin_data = scene.pin_model.createData()
    frames = [scene.pin_model.getFrameId(name) for name in ORIGINS[robot]]
    spheres = scene.table_spheres
    lowest_origin, lowest_sphere = np.inf, np.inf
    for name, spec in DESIGNS[robot].tasks.items():
        planner = _protocol_planner(robot, spec, scene)
        previous = None
        for theta in grid:
            plan = planner.plan(np.array(theta), warm_start=previous)
            assert plan.converged, (name, theta)
            previous = plan.trajectory
            kin = hand_kinematics(scene, plan.trajectory.waypoints, jacobians=False)
            gaps = kin.sphere_position[:, :, 2] - spheres.radius - scene.table_height
            lowest_sphere = min(lowest_sphere, gaps.min())
            for q in plan.trajectory.waypoints:
                pin.framesForwardKinematics(scene.pin_model, pin_data, to_pin_q(scene, q))
                heights = [pin_data.oMf[f].translation[2] for f in frames]
                lowest_origin = min(lowest_origin, min(heights) - scene.table_height)
            # the executed path every 0.1 s, collided in MuJoCo: the plan interpolated
            # linearly (Trajectory.at) and the controller's set-points (a cubic spline)
            reference = TrackingReference(plan.trajectory)
            for t in np.arange(0.0, plan.trajectory.duration + 1e-9, 0.1):
                for q in (plan.trajectory.at(t), reference.at(t)[0]):
                    data.qpos[:] = q
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_collision(model, data)
                    touching = [
                        model.body(model.geom_bodyid[c.geom[0] + c.geom[1] - table]).name
                        for c in data.contact[: data.ncon] if table in c.geom
                    ]  # fmt: skip
                    assert not touching, (name, theta, t, touching)
    assert lowest_sphere > 0.0  # every collision sphere clear of the table top
    assert lowest_origin > 0.03
