"""The planar world's planner returns the true optimum (KKT conditions, bounds active or
not) and its implicit-differentiation J agrees with re-planning and finite differences."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from study.planar.world import PlanarPlanner, PlanarWorld
from study.robot.types import Trajectory

PLANNER = PlanarPlanner()
WORLD = PLANNER.world


def test_features_and_length_by_hand():
    waypoints = np.column_stack([np.arange(11.0), np.r_[0.0, np.ones(9), 2.0]])
    trajectory = Trajectory(waypoints, WORLD.times)
    # table skips the start: 9 * 1 + 2; human: 1 + 2 + ... + 10.
    np.testing.assert_allclose(WORLD.features(trajectory), [11.0, 55.0])
    assert WORLD.length(trajectory) == pytest.approx(10 * 1.0 + 1.0 + 1.0)


def test_desired_plan_is_the_hand_computed_parabola():
    # Unconstrained: 2 (2 y_k - y_{k-1} - y_{k+1}) + 0.5 = 0, so y_k = 4 - k (10 - k) / 8.
    plan = PLANNER.plan(np.array([0.5, 0.0]))
    k = np.arange(11)
    np.testing.assert_allclose(plan.trajectory.waypoints[:, 1], 4 - k * (10 - k) / 8, atol=1e-12)
    np.testing.assert_allclose(plan.trajectory.waypoints[:, 0], 1.0 + k, atol=1e-12)
    assert plan.converged and not PLANNER.active_bounds(plan.trajectory).any()


thetas = st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)).map(np.array)


def _flat_cost(theta):
    def cost(z):
        waypoints = np.vstack([WORLD.start, z.reshape(-1, 2), WORLD.goal])
        return WORLD.cost(Trajectory(waypoints, WORLD.times), theta)

    return cost


@settings(max_examples=60, deadline=None)
@given(theta=thetas)
def test_plan_satisfies_kkt(theta):
    plan = PLANNER.plan(theta)
    free = plan.trajectory.waypoints[1:-1]
    assert np.all(free >= WORLD.lower - 1e-12)
    grad = PLANNER.gradient(plan.trajectory, theta)
    active = PLANNER.active_bounds(plan.trajectory)
    np.testing.assert_allclose(grad[~active], 0.0, atol=1e-9)  # stationary off the bounds
    assert np.all(grad[active] >= -1e-9)  # multipliers >= 0 on the bounds
    assert plan.converged
    assert plan.cost == pytest.approx(WORLD.cost(plan.trajectory, theta))


def test_plan_beats_a_general_solver_and_feasible_perturbations():
    rng = np.random.default_rng(1)
    for theta in (np.array([1.0, 1.0]), np.array([1.5, -0.3]), np.array([-0.7, 1.2])):
        plan = PLANNER.plan(theta)
        cost = _flat_cost(theta)
        general = minimize(cost, WORLD.straight_line().waypoints[1:-1].ravel(),
                           method="L-BFGS-B", bounds=[(0, None)] * 18)
        assert plan.cost <= general.fun + 1e-9
        assert PLANNER.active_bounds(plan.trajectory).any()  # these weights press on a bound
        z = plan.trajectory.waypoints[1:-1].ravel()
        for _ in range(200):
            other = np.maximum(z + rng.normal(0, 0.05, z.shape), 0.0)
            assert cost(other) >= plan.cost - 1e-12


@pytest.mark.parametrize(
    "theta",
    [np.array([0.0, 0.0]), np.array([0.5, 0.0]), np.array([0.3, -0.4]),
     np.array([1.0, 1.0]), np.array([1.0, -1.0])],
)
def test_implicit_jacobian_matches_replanning_and_central_differences(theta):
    plan = PLANNER.plan(theta)
    implicit = PLANNER.feature_jacobian(plan)
    replanned = PLANNER.feature_jacobian_by_replanning(plan, step=1e-6)
    np.testing.assert_allclose(implicit, replanned, rtol=1e-5, atol=1e-6)
    step = 1e-5
    central = np.column_stack([
        (PLANNER.plan(theta + step * e).features - PLANNER.plan(theta - step * e).features)
        / (2 * step)
        for e in np.eye(2)
    ])
    np.testing.assert_allclose(implicit, central, rtol=1e-5, atol=1e-6)
    assert np.all(np.diag(implicit) < 0)  # cost form: a larger weight lowers its feature


def test_unconstrained_jacobian_by_hand():
    # dPhi_i/dtheta_i = -1^T H^-1 1 = -(1/4) sum_k k (10 - k) = -41.25 with H = 4 tridiag.
    np.testing.assert_allclose(
        PLANNER.feature_jacobian(PLANNER.plan(np.zeros(2))), np.diag([-41.25, -41.25])
    )


def test_bad_input():
    with pytest.raises(ValueError, match="theta"):
        PLANNER.plan(np.zeros(3))
    with pytest.raises(ValueError, match="lower"):
        PlanarWorld(start=np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="n_steps"):
        PlanarWorld(n_steps=1)
    with pytest.raises(ValueError, match="shape"):
        WORLD.features(Trajectory(np.zeros((3, 2)), np.arange(3.0)))
