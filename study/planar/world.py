"""The paper's Section 3 world: a point robot in the vertical plane and its exact planner.

x is the distance from the person standing at x = 0, y the height above the table at
y = 0. The plan is the true optimum of length + theta . (table, human), a bounded QP.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.optimize import lsq_linear

from study.robot.types import Plan, Trajectory

FEATURE_NAMES = ("table", "human")
# The coordinate each learned feature sums: table -> y (height), human -> x (distance).
_AXIS = {"table": 1, "human": 0}


@dataclass(frozen=True, eq=False)  # arrays: compare by identity
class PlanarWorld:
    """Fixed start and goal (2,) as (x, y), ``n_steps`` steps (n_steps + 1 waypoints).

    Features of a trajectory with waypoints q_0 .. q_N (N = n_steps), paper Section 3:
    - length (fixed weight ``length_weight``): sum_k ||q_{k+1} - q_k||^2;
    - table: sum_{k=1..N} y_k (height above the table; the start is skipped as in the study);
    - human: sum_{k=1..N} x_k (distance from the person).
    ``lower`` (2,) bounds every waypoint from below: x >= 0 (the person's body) and
    y >= 0 (the table surface). Units are arbitrary (the paper states none).

    Defaults: the person stands beside the start; start and goal are 4 units above the
    table and 10 apart, so the desired plan for theta* = (0.5, 0) dips to about 0.9 above
    the table (bounds inactive) while large weights press the plan onto the table or
    against the body (bounds active).
    """

    start: np.ndarray = field(default_factory=lambda: np.array([1.0, 4.0]))
    goal: np.ndarray = field(default_factory=lambda: np.array([11.0, 4.0]))
    n_steps: int = 10
    length_weight: float = 1.0
    lower: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        for name in ("start", "goal", "lower"):
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != (2,) or not np.all(np.isfinite(value)):
                raise ValueError(f"PlanarWorld.{name} must be a finite (x, y) pair, got {value}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if self.n_steps < 2:
            raise ValueError(f"PlanarWorld.n_steps must be >= 2, got {self.n_steps}")
        if not self.length_weight > 0:
            raise ValueError(f"PlanarWorld.length_weight must be > 0, got {self.length_weight}")
        if np.any(self.start < self.lower) or np.any(self.goal < self.lower):
            raise ValueError("PlanarWorld start and goal must satisfy the lower bounds")

    @property
    def n_waypoints(self) -> int:
        return self.n_steps + 1

    @property
    def times(self) -> np.ndarray:
        """(N + 1,) one second per step."""
        return np.arange(self.n_waypoints, dtype=float)

    def features(self, trajectory: Trajectory) -> np.ndarray:
        """Learned features (table, human) of ``trajectory``, (2,)."""
        waypoints = self._waypoints(trajectory)
        return np.array([waypoints[1:, _AXIS[name]].sum() for name in FEATURE_NAMES])

    def length(self, trajectory: Trajectory) -> float:
        """The fixed-weight feature sum_k ||q_{k+1} - q_k||^2."""
        return float(np.sum(np.diff(self._waypoints(trajectory), axis=0) ** 2))

    def cost(self, trajectory: Trajectory, theta: np.ndarray) -> float:
        """length_weight * length + theta . Phi (Eq. 1 plus the fixed-weight term)."""
        return self.length_weight * self.length(trajectory) + float(
            np.dot(theta, self.features(trajectory))
        )

    def straight_line(self) -> Trajectory:
        fractions = np.linspace(0.0, 1.0, self.n_waypoints)[:, None]
        return Trajectory(self.start + fractions * (self.goal - self.start), self.times)

    def _waypoints(self, trajectory: Trajectory) -> np.ndarray:
        if trajectory.waypoints.shape != (self.n_waypoints, 2):
            raise ValueError(
                f"planar trajectories have shape ({self.n_waypoints}, 2), "
                f"got {trajectory.waypoints.shape}"
            )
        return trajectory.waypoints


def _check_theta(theta: np.ndarray) -> np.ndarray:
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (len(FEATURE_NAMES),) or not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be finite with shape (2,) for {FEATURE_NAMES}, got {theta}")
    return theta


@dataclass(frozen=True, eq=False)
class PlanarPlanner:
    """Exact planner for ``PlanarWorld`` (implements ``study.robot.types.Planner``).

    The decision variables are the free waypoints q_1 .. q_{N-1}. Length is a separable
    quadratic per axis, the features are linear, the bounds are boxes, so each axis is a
    strictly convex box-constrained QP; it is solved exactly by bounded-variable least
    squares (scipy's BVLS) on the Cholesky factor and polished by an exact solve on the
    free set. ``warm_start`` is accepted for the protocol and ignored (no iterations to
    save).
    """

    world: PlanarWorld = field(default_factory=PlanarWorld)
    feature_names: tuple[str, ...] = FEATURE_NAMES
    bound_tolerance: float = 1e-9

    @property
    def n_free(self) -> int:
        return self.world.n_steps - 1

    def hessian(self) -> np.ndarray:
        """Hessian of the cost in one axis' free coordinates, (N-1, N-1): 2 w tridiag(-1, 2, -1)."""
        n = self.n_free
        laplacian = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
        return 2.0 * self.world.length_weight * laplacian

    def gradient(self, trajectory: Trajectory, theta: np.ndarray) -> np.ndarray:
        """d cost / d free waypoints, (N-1, 2) (the endpoints are fixed)."""
        theta = _check_theta(theta)
        waypoints = self.world._waypoints(trajectory)
        steps = np.diff(waypoints, axis=0)
        grad = 2.0 * self.world.length_weight * (steps[:-1] - steps[1:])
        for i, name in enumerate(FEATURE_NAMES):
            grad[:, _AXIS[name]] += theta[i]
        return grad

    def plan(self, theta: np.ndarray, *, warm_start: Trajectory | None = None) -> Plan:
        theta = _check_theta(theta)
        world = self.world
        hessian = self.hessian()
        upper = scipy.linalg.cholesky(hessian, lower=False)  # hessian = U^T U
        waypoints = np.empty((world.n_waypoints, 2))
        waypoints[0], waypoints[-1] = world.start, world.goal
        iterations = 0
        for i, name in enumerate(FEATURE_NAMES):
            axis = _AXIS[name]
            # cost along this axis = 1/2 z^T Q z + g^T z + const, with the fixed endpoints'
            # pull in g; equal to 1/2 ||U z + U^-T g||^2 + const, a bounded least squares.
            linear = np.full(self.n_free, theta[i])
            linear[0] -= 2.0 * world.length_weight * world.start[axis]
            linear[-1] -= 2.0 * world.length_weight * world.goal[axis]
            target = -scipy.linalg.solve_triangular(upper, linear, trans="T")
            result = lsq_linear(
                upper, target, bounds=(world.lower[axis], np.inf), method="bvls", tol=1e-12
            )
            iterations += int(result.nit)
            z = self._polish(hessian, linear, result.x, world.lower[axis])
            waypoints[1:-1, axis] = z
        trajectory = Trajectory(waypoints, world.times)
        cost = world.cost(trajectory, theta)
        stationarity = self._kkt_residual(trajectory, theta)
        return Plan(
            theta=theta,
            trajectory=trajectory,
            features=world.features(trajectory),
            cost=cost,
            converged=bool(stationarity < 1e-8),
            iterations=iterations,
            trace=(cost,),
        )

    def _polish(self, hessian, linear, z, lower) -> np.ndarray:
        # BVLS gives the right active set; re-solve the free coordinates exactly with the
        # active ones held on the bound, so the optimality conditions hold to round-off.
        active = z <= lower + self.bound_tolerance
        free = ~active
        polished = np.where(active, lower, z)
        if free.any():
            rhs = -linear[free] - hessian[np.ix_(free, active)] @ polished[active]
            polished[free] = np.linalg.solve(hessian[np.ix_(free, free)], rhs)
        return polished if np.all(polished >= lower - self.bound_tolerance) else z

    def active_bounds(self, trajectory: Trajectory) -> np.ndarray:
        """(N-1, 2) True where a free waypoint coordinate lies on its lower bound."""
        free = self.world._waypoints(trajectory)[1:-1]
        return free <= self.world.lower[None, :] + self.bound_tolerance

    def _kkt_residual(self, trajectory: Trajectory, theta: np.ndarray) -> float:
        """Largest violation of the KKT conditions: zero gradient off the bounds, and a
        non-negative multiplier (gradient >= 0) on the bounds."""
        grad = self.gradient(trajectory, theta)
        active = self.active_bounds(trajectory)
        violation = np.where(active, np.maximum(-grad, 0.0), np.abs(grad))
        return float(violation.max(initial=0.0))

    def feature_jacobian(self, plan: Plan) -> np.ndarray:
        """J[:, i] = d Phi(xi*(theta)) / d theta_i by implicit differentiation, (F, F).

        At the optimum grad C(xi*, theta) = 0 on the free coordinates, so
        d xi_free / d theta = -H_ff^-1 d(grad_free C) / d theta = -H_ff^-1 G_f, with G
        the features' gradients (the cost is linear in theta); coordinates on an active
        bound stay there (a one-sided derivative when a multiplier is exactly zero). Then
        J = G_f^T d xi_free / d theta.
        """
        names = self.feature_names
        active = self.active_bounds(plan.trajectory).ravel()  # (N-1)*2, row-major (k, axis)
        size = active.shape[0]
        feature_gradients = np.zeros((size, len(names)))
        for i, name in enumerate(names):
            feature_gradients[_AXIS[name] :: 2, i] = 1.0
        full_hessian = np.kron(self.hessian(), np.eye(2))  # the axes do not interact
        free = ~active
        g_free = feature_gradients[free]
        d_xi = -np.linalg.solve(full_hessian[np.ix_(free, free)], g_free)
        return g_free.T @ d_xi

    def feature_jacobian_by_replanning(self, plan: Plan, *, step: float = 1e-4) -> np.ndarray:
        """The paper's J: F + 1 optimisations (theta and theta + step e_i), forward
        differences, (F, F). Exact while the active set does not change within ``step``."""
        base = self.plan(plan.theta)
        columns = []
        for i in range(len(self.feature_names)):
            theta = np.array(plan.theta)
            theta[i] += step
            columns.append((self.plan(theta).features - base.features) / step)
        return np.stack(columns, axis=1)
