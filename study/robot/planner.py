"""Trajectory optimisation for the arm: xi*(theta) = argmin efficiency + theta . Phi (Eq. 2).

The planner every arm trial replans with after each correction, and the implicit derivative
d Phi(xi*(theta)) / d theta (Eq. 8) that the principled one-at-a-time learner needs.

Decision variables are the waypoints after the fixed start (all but the last for a joint
goal, including the last for a hand-position goal), bounded by the joint limits. The cost is
  C(xi) = efficiency(xi) + theta . Phi(xi)
          + w_table * sum_k max(0, clearance - height_k)^2     (the cup kept above the table)
          + w_table * sum_m sum_s max(0, r_s + margin - z_ms)^2 (every body above it too)
          + w_goal * ||p_{N-1} - goal||^2                    (hand-position goal only)
with z_ms the height of sphere s of ``scene.table_spheres`` (radius r_s; they cover the
forearm, wrist, hand, fingers and cup) at every waypoint m and at every midpoint
(q_k + q_{k+1}) / 2 of the plan's linear interpolation (``Trajectory.at``): a wrist turning
fast between two waypoints sweeps the cup lower than at either. Whatever the learned
weights, no plan passes through the table (a negative cup weight may turn the cup on its
side, but the wrist stays above the table). Midpoint terms couple neighbouring waypoints,
so the Hessian stays block tridiagonal.
minimised by projected Newton steps with the exact Hessian (features.py): a warm-started
replan converges in a few steps, and to the accuracy Eq. 8 needs. L-BFGS-B with analytic
gradients is available for comparison (``PlannerOptions(method="lbfgsb")``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.optimize

from study.robot import kernels
from study.robot.features import FeatureSet, HandKinematics, efficiency, efficiency_gradient
from study.robot.scene import Scene, hand_pose
from study.robot.types import Plan, Trajectory


@dataclass(frozen=True)
class PlannerOptions:
    """Numerical options of ``ArmPlanner`` (all keyword-only at construction).

    clearance: minimum hand height above the table (m; the cup hangs 9 cm below the hand);
    body_margin: minimum gap (m) between the table top and every collision sphere of the
    arm (``scene.table_spheres``); table_penalty, goal_penalty: weights of the quadratic
    penalties (table_penalty for both table hinges); max_iterations:
    iterations per plan; gradient_tolerance: max-abs projected gradient at which a plan
    counts as converged; method: "newton" (projected Newton with the exact Hessian, the
    default) or "lbfgsb" (scipy's L-BFGS-B with the analytic gradient); keep_hessian: the
    Newton solver evaluates and keeps the Hessian at each optimum, so that
    ``feature_jacobian`` of the latest plan costs one linear solve (about 10% of a replan);
    compiled: evaluate the cost, its gradient and Hessian in compiled code
    (``study.robot.kernels``; False runs the numpy reference they are tested against).
    """

    clearance: float = 0.12
    body_margin: float = 0.01
    table_penalty: float = 200.0
    goal_penalty: float = 1000.0
    max_iterations: int = 200
    gradient_tolerance: float = 1e-8
    method: str = "newton"
    keep_hessian: bool = True
    compiled: bool = True

    def __post_init__(self) -> None:
        if self.method not in ("newton", "lbfgsb"):
            raise ValueError(f"method must be 'newton' or 'lbfgsb', got {self.method!r}")
        if self.clearance < 0 or self.body_margin < 0:
            raise ValueError("clearance and body_margin must be >= 0")
        if self.table_penalty <= 0 or self.goal_penalty <= 0:
            raise ValueError("the penalty weights must be positive")
        if self.max_iterations < 1 or not self.gradient_tolerance > 0:
            raise ValueError("max_iterations must be >= 1 and gradient_tolerance positive")


class ArmPlanner:
    """The ``Planner`` of the simulated arm (``study.robot.types.Planner``).

    scene: the robot; start: (dof,) fixed first waypoint; exactly one of goal_q (dof,)
    (joint goal, the last waypoint is fixed) or goal_position (3,) (the hand's position at
    the last waypoint, in the world frame); feature_names: the learned features in protocol
    order (theta follows it); n_waypoints: N; horizon: duration T (s) of every plan;
    efficiency_weight: the fixed weight of the efficiency term (the study: 1).

    Plan from one thread at a time (the solver keeps its last optimum for
    ``feature_jacobian``); ``feature_set`` may be used from any thread.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        start: np.ndarray,
        goal_q: np.ndarray | None = None,
        goal_position: np.ndarray | None = None,
        feature_names: Sequence[str],
        n_waypoints: int,
        horizon: float,
        efficiency_weight: float,
        options: PlannerOptions | None = None,
    ):
        self.scene = scene
        self.options = PlannerOptions() if options is None else options
        self.feature_names = tuple(feature_names)
        if "efficiency" in self.feature_names:
            raise ValueError("efficiency has a fixed weight; it cannot be a learned feature")
        self.feature_set = FeatureSet(scene, self.feature_names,
                                      compiled=self.options.compiled)
        if n_waypoints < 3:
            raise ValueError(f"n_waypoints must be at least 3, got {n_waypoints}")
        if not horizon > 0:
            raise ValueError(f"horizon must be positive, got {horizon}")
        self.n_waypoints = int(n_waypoints)
        self.horizon = float(horizon)
        self.times = np.linspace(0.0, self.horizon, self.n_waypoints)
        self.efficiency_weight = float(efficiency_weight)
        self.start = self._check_configuration(start, "start")
        if (goal_q is None) == (goal_position is None):
            raise ValueError("give exactly one of goal_q (joint goal) or goal_position")
        self.goal_q = None if goal_q is None else self._check_configuration(goal_q, "goal_q")
        if goal_position is not None:
            goal_position = np.array(goal_position, dtype=float)
            if goal_position.shape != (3,) or not np.all(np.isfinite(goal_position)):
                raise ValueError(f"goal_position must be 3 finite numbers, got {goal_position}")
            if goal_position[2] < scene.table_height + self.options.clearance:
                raise ValueError(
                    f"goal_position height {goal_position[2]} m is below the table clearance"
                )
        self.goal_position = goal_position
        dof = scene.dof
        # free waypoint rows: 1..N-2 (joint goal) or 1..N-1 (position goal)
        last = self.n_waypoints - 1 if self.goal_q is not None else self.n_waypoints
        self._rows = np.arange(1, last)
        lower = np.tile(scene.q_lower, (len(self._rows), 1)).ravel()
        upper = np.tile(scene.q_upper, (len(self._rows), 1)).ravel()
        self._lower, self._upper = lower, upper
        self._bounds = scipy.optimize.Bounds(lower, upper)
        # efficiency's Hessian is constant: 2 (D^T D) (x) I restricted to the free rows
        difference = np.diff(np.eye(self.n_waypoints), axis=0)
        laplacian = (difference.T @ difference)[np.ix_(self._rows, self._rows)]
        self._efficiency_hessian = (
            2.0 * self.efficiency_weight * np.kron(laplacian, np.eye(dof))
        )
        # C couples only neighbouring waypoints: its Hessian is block tridiagonal, a band
        # of half-width 2 dof - 1 (kept when variables at bounds are removed)
        self._bandwidth = 2 * dof - 1
        self._optimum_cache: tuple | None = None
        self._midpoint_cache: tuple | None = None
        self._goal_configuration: np.ndarray | None = None
        self._cost_params = np.zeros(kernels.COST_PARAMS)
        self._cost_params[[kernels.EFFICIENCY_WEIGHT, kernels.TABLE_PENALTY,
                           kernels.GOAL_PENALTY, kernels.CLEARANCE, kernels.BODY_MARGIN]] = (
            self.efficiency_weight, self.options.table_penalty, self.options.goal_penalty,
            self.options.clearance, self.options.body_margin)
        if goal_position is not None:
            self._cost_params[kernels.HAS_GOAL] = 1.0
            self._cost_params[kernels.GOAL:kernels.GOAL + 3] = goal_position
        if self.feature_set.table is not None:
            # compiled now, for writable and read-only waypoints and weights alike (a
            # trial's replans pass read-only ones), not at a trial's first replan: nothing
            # else may have planned before the trial (given feature ranges calibrate none)
            rest = np.tile(self.start, (self.n_waypoints, 1))
            for waypoints in kernels.writable_and_read_only(rest):
                for theta in kernels.writable_and_read_only(np.zeros(len(self.feature_names))):
                    self._terms(waypoints, theta, 2)

    # ------------------------------------------------------------------------------------
    # Planner protocol

    def plan(self, theta: np.ndarray, *, warm_start: Trajectory | None = None) -> Plan:
        """xi*(theta) for the learned weights theta (F,), warm-started from a trajectory
        (any number of waypoints: it is resampled at this planner's times).

        ``Plan.cost`` and ``Plan.trace`` are values of C above (penalties included);
        ``Plan.converged`` means the projected gradient is below ``gradient_tolerance``.
        """
        theta = self._check_theta(theta)
        x0 = self._initial_guess(warm_start)
        if self.options.method == "newton":
            x, iterations, trace, final = self._solve_newton(x0, theta)
        else:
            x, iterations, trace = self._solve_lbfgsb(x0, theta)
            final = None
        waypoints = self._waypoints(x)
        if final is None:  # the solver stopped before evaluating its last iterate
            final = self._terms(waypoints, theta, order=1)
        gradient = final.gradient[self._rows].ravel()
        converged = self._projected_gradient_norm(x, gradient) <= self.options.gradient_tolerance
        return Plan(
            theta=theta.copy(),
            trajectory=Trajectory(waypoints=waypoints, times=self.times),
            features=final.features.copy(),
            cost=final.value,
            converged=bool(converged),
            iterations=iterations,
            trace=tuple(trace),
        )

    def _solve_newton(self, x: np.ndarray, theta: np.ndarray):
        """Projected Newton with the exact Hessian (Bertsekas 1982): variables at (or
        within eps of) a bound that the gradient pushes into are moved onto it; the rest
        take a Levenberg-damped Newton step; the step is projected onto the bounds, with
        Armijo backtracking along the projection arc. (x, iterations, trace)."""
        options = self.options
        damping = 0.0
        trace = [self._value(x, theta)]
        for iteration in range(options.max_iterations):
            # one pass for value, gradient and Hessian: most iterates need the Hessian, and
            # the optimum keeps it for feature_jacobian (Eq. 8 then costs one solve)
            terms, second_order = self._hessian(x, theta)
            hessian, gradient, _, value = second_order
            projected = self._projected_gradient_norm(x, gradient)
            if projected <= options.gradient_tolerance:
                kept = second_order if options.keep_hessian else None
                self._optimum_cache = (x.copy(), theta.copy(), kept)
                return x, iteration, trace, terms
            # epsilon-active set (Bertsekas): variables within eps of a bound that the
            # gradient pushes into it take a scaled gradient step (the projection puts them
            # on the bound); the others a Newton step. Without the eps a variable next to
            # its bound is clipped every iteration and the steps shrink to nothing.
            eps = min(1e-3, projected)
            held = ((x <= self._lower + eps) & (gradient > 0)) | (
                (x >= self._upper - eps) & (gradient < 0)
            )
            free = ~held
            band_free = _band(hessian, free, self._bandwidth)
            g_free = gradient[free][:, None]
            diagonal = np.diag(hessian)
            scale = max(1.0, float(np.max(np.abs(diagonal))))
            held_step = -gradient[held] / np.maximum(diagonal[held], 1e-3 * scale)
            solved = np.empty_like(g_free)
            accepted = False
            while not accepted and damping <= 1e8 * scale:
                if not kernels.band_cholesky_solve(band_free, damping, g_free, solved):
                    damping = max(10 * damping, 1e-6 * scale)
                    continue
                direction = np.empty_like(x)
                direction[free] = -solved[:, 0]
                direction[held] = held_step
                step = 1.0
                for _ in range(6):
                    candidate = np.clip(x + step * direction, self._lower, self._upper)
                    new_value = self._value(candidate, theta)
                    predicted = gradient @ (candidate - x)
                    # below the cost's rounding error the Armijo test is noise: near the
                    # optimum the quadratic model is trusted (Newton converges quadratically)
                    if new_value <= value + 1e-4 * predicted or (
                        abs(predicted) < 1e-13 * max(1.0, abs(value)) and step == 1.0
                    ):
                        accepted = True
                        break
                    step *= 0.5
                if not accepted:
                    damping = max(10 * damping, 1e-6 * scale)
            if not accepted:  # no descent possible at machine precision
                return x, iteration, trace, terms
            x = candidate
            trace.append(new_value)
            damping = damping / 10  # a step was accepted: trust the Newton model more
            if damping < 1e-9 * scale:
                damping = 0.0
        return x, options.max_iterations, trace, None

    def _solve_lbfgsb(self, x0: np.ndarray, theta: np.ndarray):
        """scipy's L-BFGS-B with the analytic gradient (kept for comparison)."""
        trace: list[float] = []

        def record(intermediate_result):
            trace.append(float(intermediate_result.fun))

        result = scipy.optimize.minimize(
            self._objective, x0, args=(theta,), jac=True, method="L-BFGS-B",
            bounds=self._bounds, callback=record,
            options={"maxiter": self.options.max_iterations, "maxcor": 20, "ftol": 1e-15,
                     "gtol": self.options.gradient_tolerance},
        )  # fmt: skip
        return result.x, int(result.nit), trace

    def feature_jacobian(self, plan: Plan, *, reuse_solver_hessian: bool = True) -> np.ndarray:
        """J[:, i] = d Phi(xi*(theta)) / d theta_i (F, F) by implicit differentiation (Eq. 8).

        At the optimum grad C = 0 on the free variables, so d xi*/d theta = -H^-1 G with H
        the exact Hessian of C and G[:, i] = d Phi_i / d xi; J = -G^T H^-1 G. Variables at an
        active joint-limit bound stay there (d xi = 0) and are left out of the system.
        When ``plan`` is this planner's latest optimum the Hessian its solver evaluated
        there (``PlannerOptions.keep_hessian``) is reused; ``reuse_solver_hessian=False``
        recomputes kinematics and Hessian.
        """
        x = self._variables(plan.trajectory.waypoints)
        theta = self._check_theta(plan.theta)
        cached = self._optimum_cache
        if (
            reuse_solver_hessian
            and cached is not None
            and np.array_equal(cached[0], x)
            and np.array_equal(cached[1], theta)
        ):
            second_order = cached[2]  # what the solver evaluated at this optimum
        else:
            second_order = None
        if second_order is None:
            second_order = self._hessian(x, theta)[1]
        hessian, gradient, feature_gradients, _ = second_order
        free = ~self._active_bounds(x, gradient)
        h = hessian[np.ix_(free, free)]
        g = feature_gradients[free]  # (n_free, F)
        solved = np.empty_like(g)
        if not kernels.band_cholesky_solve(_band(hessian, free, self._bandwidth), 0.0,
                                           np.ascontiguousarray(g), solved):
            # not a strict minimum: the least-squares answer
            solved = np.linalg.lstsq(h, g, rcond=None)[0]
        return -g.T @ solved

    def feature_jacobian_by_replanning(self, plan: Plan, *, step: float = 1e-3) -> np.ndarray:
        """J by F + 1 warm-started re-solves and forward differences (the lab code's way)."""
        theta = self._check_theta(plan.theta)
        base = self.plan(theta, warm_start=plan.trajectory)
        jacobian = np.empty((len(theta), len(theta)))
        for i in range(len(theta)):
            shifted = theta.copy()
            shifted[i] += step
            moved = self.plan(shifted, warm_start=base.trajectory)
            jacobian[:, i] = (moved.features - base.features) / step
        return jacobian

    # ------------------------------------------------------------------------------------
    # cost, gradient and Hessian

    def cost_and_gradient(
        self, waypoints: np.ndarray, theta: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """C(xi) and dC/dxi (N, dof) for full waypoints (N, dof) (rows of fixed waypoints
        are included but not optimised)."""
        theta = self._check_theta(theta)
        terms = self._terms(self._check_waypoints(waypoints), theta, order=1)
        return terms.value, terms.gradient

    def _objective(self, x: np.ndarray, theta: np.ndarray) -> tuple[float, np.ndarray]:
        terms = self._terms(self._waypoints(x), theta, order=1)
        return terms.value, terms.gradient[self._rows].ravel()

    def _terms(self, waypoints: np.ndarray, theta: np.ndarray, order: int) -> _CostTerms:
        """C and its derivatives up to ``order`` at waypoints (N, dof): compiled
        (``kernels.cost``) or, without a kernel table, the numpy reference."""
        table = self.feature_set.table
        if table is None:
            return self._reference_terms(waypoints, theta, order)
        n, dof = waypoints.shape
        f = len(theta)
        features = np.empty(f)
        if order >= 1:
            gradient, feature_gradients = np.empty((n, dof)), np.empty((f, n, dof))
        else:
            gradient, feature_gradients = _NOTHING2, _NOTHING3
        if order >= 2:
            blocks, coupling = np.empty((n, dof, dof)), np.empty((n - 1, dof, dof))
        else:
            blocks = coupling = _NOTHING3
        value = kernels.cost(waypoints, theta, self.feature_set.codes, order,
                             self.feature_set.params, self._cost_params, table.joints,
                             table.frame, table.spheres, gradient, features, feature_gradients,
                             blocks, coupling)
        return _CostTerms(value, features, gradient if order >= 1 else None,
                          feature_gradients if order >= 1 else None,
                          blocks if order >= 2 else None, coupling if order >= 2 else None)

    def _reference_terms(self, waypoints: np.ndarray, theta: np.ndarray,
                         order: int) -> _CostTerms:
        """The numpy reference of ``kernels.cost`` (the features' ``terms`` on batched
        kinematics)."""
        kin = self._kinematics(waypoints, jacobians=order >= 1)
        value, gradient, (blocks, feature_gradients, coupling) = self._cost(
            waypoints, theta, kin, order)
        terms = self.feature_set.terms(kin, 0)
        features = np.array([terms[name].value.sum() for name in self.feature_names])
        return _CostTerms(value, features, gradient, feature_gradients, blocks, coupling)

    def _cost(self, waypoints: np.ndarray, theta: np.ndarray, kin: HandKinematics, order: int):
        """C, and for order >= 1 its gradient (N, dof) and a tuple (blocks, the learned
        features' gradients (F, N, dof), coupling); for order 2 blocks are the per-waypoint
        Hessian blocks (N, dof, dof) of every term except efficiency (whose Hessian is
        constant) and coupling the blocks d^2 C / dq_k dq_{k+1} (N - 1, dof, dof) of the
        midpoint terms (the numpy reference)."""
        options = self.options
        value = self.efficiency_weight * efficiency(waypoints)
        terms = self.feature_set.terms(kin, order)
        height = kin.position[:, 2] - self.scene.table_height
        violation = np.maximum(0.0, options.clearance - height)
        violation[0] = 0.0  # the start is given
        value += options.table_penalty * np.sum(violation**2)
        sphere_violation = self._sphere_violation(kin)
        value += options.table_penalty * np.sum(sphere_violation**2)
        midpoints, mid_violation = self._midpoints(waypoints)
        value += options.table_penalty * np.sum(mid_violation**2)
        for weight, name in zip(theta, self.feature_names, strict=True):
            value += weight * terms[name].value.sum()
        if self.goal_position is not None:
            error = kin.position[-1] - self.goal_position
            value += options.goal_penalty * error @ error
        if order == 0:
            return float(value), None, (None, None, None)
        gradient = self.efficiency_weight * efficiency_gradient(waypoints)
        feature_gradients = np.stack([terms[name].gradient for name in self.feature_names])
        gradient += np.tensordot(theta, feature_gradients, axes=1)
        dz = kin.linear[:, 2, :]
        gradient -= 2 * options.table_penalty * violation[:, None] * dz
        sphere_dz = kin.sphere_linear[:, :, 2, :]  # (N, S, dof)
        gradient -= 2 * options.table_penalty * (sphere_violation[:, None, :] @ sphere_dz)[:, 0]
        # midpoint terms: Jacobians only where a midpoint is below its clearance
        mids = np.flatnonzero((mid_violation > 0).any(axis=1))
        if mids.size:
            active_kin = self._midpoint_kinematics(midpoints, mids)
            active_violation = mid_violation[mids]
            mid_dz = active_kin.sphere_linear[:, :, 2, :]
            mid_gradient = -2 * options.table_penalty * (
                active_violation[:, None, :] @ mid_dz
            )[:, 0]  # d / d midpoint
            # each of a midpoint's two waypoints moves it by half
            np.add.at(gradient, mids, 0.5 * mid_gradient)
            np.add.at(gradient, mids + 1, 0.5 * mid_gradient)
        if self.goal_position is not None:
            gradient[-1] += 2 * options.goal_penalty * kin.linear[-1].T @ error
        if order == 1:
            return float(value), gradient, (None, feature_gradients, None)
        blocks = np.zeros((waypoints.shape[0], self.scene.dof, self.scene.dof))
        for weight, name in zip(theta, self.feature_names, strict=True):
            blocks += weight * terms[name].hessian
        position_hessian = kin.position_hessian()
        active = (violation > 0).astype(float)
        blocks += 2 * options.table_penalty * (
            active[:, None, None] * dz[:, :, None] * dz[:, None, :]
            - violation[:, None, None] * position_hessian[:, 2]
        )
        blocks += self._sphere_hessian(kin, sphere_violation)
        coupling = np.zeros((waypoints.shape[0] - 1, self.scene.dof, self.scene.dof))
        if mids.size:  # d^2 / dq_a dq_b of a midpoint term: 1/4 of its Hessian, a, b in k, k+1
            quarter = 0.25 * self._sphere_hessian(active_kin, active_violation)
            np.add.at(blocks, mids, quarter)
            np.add.at(blocks, mids + 1, quarter)
            coupling[mids] = quarter
        if self.goal_position is not None:
            jac = kin.linear[-1]
            blocks[-1] += 2 * options.goal_penalty * (
                jac.T @ jac + np.einsum("c,cij->ij", error, position_hessian[-1])
            )
        return float(value), gradient, (blocks, feature_gradients, coupling)

    def _kinematics(self, waypoints: np.ndarray, *, jacobians: bool = True) -> HandKinematics:
        """Kinematics at the waypoints (N, dof); those of their midpoints come from the same
        batched pass and are kept for ``_midpoints`` (the cost asks for them next)."""
        waypoints = np.asarray(waypoints, dtype=float)
        midpoints = 0.5 * (waypoints[:-1] + waypoints[1:])
        both = self.feature_set.kinematics(np.vstack([waypoints, midpoints]),
                                           jacobians=jacobians)  # fmt: skip
        n = waypoints.shape[0]
        mid = _rows_of(both, slice(n, None))
        violation = self._sphere_violation(mid, skip_start=False)
        self._midpoint_cache = (waypoints.tobytes(), midpoints, violation,
                                mid if jacobians else None)  # fmt: skip
        return _rows_of(both, slice(0, n))

    def _midpoints(self, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Midpoints (N - 1, dof) of the waypoints and their sphere violations (N - 1, S)."""
        if self._midpoint_cache is None or self._midpoint_cache[0] != waypoints.tobytes():
            self._kinematics(waypoints, jacobians=False)
        return self._midpoint_cache[1], self._midpoint_cache[2]

    def _midpoint_kinematics(self, midpoints: np.ndarray, mids: np.ndarray) -> HandKinematics:
        """Kinematics with Jacobians at the midpoints ``mids``."""
        kept = self._midpoint_cache[3]
        if kept is not None and np.array_equal(self._midpoint_cache[1], midpoints):
            return _rows_of(kept, mids)
        return self.feature_set.kinematics(midpoints[mids])

    def _sphere_hessian(self, kin: HandKinematics, violation: np.ndarray) -> np.ndarray:
        """Hessian blocks (n, dof, dof) of w_table * sum_s violation^2 at n configurations."""
        blocks = np.zeros((violation.shape[0], self.scene.dof, self.scene.dof))
        rows, spheres = np.nonzero(violation > 0)
        if rows.size:  # only the spheres below their clearance have curvature
            gap = violation[rows, spheres]
            slope = kin.sphere_linear[rows, spheres, 2]  # (A, dof)
            curvature = kin.sphere_height_hessian(rows, spheres)
            np.add.at(
                blocks, rows,
                2 * self.options.table_penalty * (slope[:, :, None] * slope[:, None, :]
                                                  - gap[:, None, None] * curvature),
            )  # fmt: skip
        return blocks

    def _sphere_violation(self, kin: HandKinematics, *, skip_start: bool = True) -> np.ndarray:
        """max(0, table + r_s + margin - z_ks), (n, S); zero on the given start."""
        spheres = self.scene.table_spheres
        heights = kin.sphere_position[:, :, 2]
        if spheres is None:
            return np.zeros(heights.shape)
        required = self.scene.table_height + spheres.radius + self.options.body_margin
        violation = np.maximum(0.0, required[None, :] - heights)
        if skip_start:
            violation[0] = 0.0
        return violation

    def _value(self, x: np.ndarray, theta: np.ndarray) -> float:
        """C at the variables x (no derivatives: the line search's cost)."""
        return self._terms(self._waypoints(x), theta, order=0).value

    def _hessian(self, x: np.ndarray, theta: np.ndarray):
        """(the cost terms at x, (exact Hessian of C over the free variables (n, n), its
        gradient (n,), the learned features' gradients (n, F), C))."""
        terms = self._terms(self._waypoints(x), theta, order=2)
        gradient, blocks, coupling = terms.gradient, terms.blocks, terms.coupling
        feature_gradients = terms.feature_gradients
        # the free rows are consecutive waypoints: coupling[rows[i]] joins rows i and i + 1
        hessian = np.empty(self._efficiency_hessian.shape)
        kernels.assemble_hessian(self._efficiency_hessian, blocks, coupling, self._rows[0],
                                 hessian)
        g = feature_gradients[:, self._rows].reshape(len(theta), -1).T
        return terms, (hessian, gradient[self._rows].ravel(), g, terms.value)

    def hessian(self, waypoints: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Exact Hessian of C over the free waypoints, (n, n) with n = rows x dof (rows in
        waypoint order, joints fastest)."""
        return self._hessian(self._variables(waypoints), self._check_theta(theta))[1][0]

    # ------------------------------------------------------------------------------------
    # helpers

    def _active_bounds(self, x: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """Variables at a bound whose gradient pushes them into it (n,) bool."""
        tolerance = 1e-9
        at_lower = (x <= self._lower + tolerance) & (gradient > 0)
        at_upper = (x >= self._upper - tolerance) & (gradient < 0)
        return at_lower | at_upper

    def _projected_gradient_norm(self, x: np.ndarray, gradient: np.ndarray) -> float:
        projected = x - np.clip(x - gradient, self._lower, self._upper)
        return float(np.max(np.abs(projected))) if projected.size else 0.0

    def _waypoints(self, x: np.ndarray) -> np.ndarray:
        waypoints = np.empty((self.n_waypoints, self.scene.dof))
        waypoints[0] = self.start
        waypoints[self._rows] = x.reshape(len(self._rows), self.scene.dof)
        if self.goal_q is not None:
            waypoints[-1] = self.goal_q
        return waypoints

    def _check_waypoints(self, waypoints: np.ndarray) -> np.ndarray:
        waypoints = np.asarray(waypoints, dtype=float)
        if waypoints.ndim != 2 or waypoints.shape[1] != self.scene.dof or len(waypoints) < 2:
            raise ValueError(f"waypoints must have shape (N >= 2, {self.scene.dof}), got "
                             f"{waypoints.shape}")
        return waypoints

    def _variables(self, waypoints: np.ndarray) -> np.ndarray:
        waypoints = np.asarray(waypoints, dtype=float)
        if waypoints.shape != (self.n_waypoints, self.scene.dof):
            raise ValueError(
                f"expected waypoints of shape {(self.n_waypoints, self.scene.dof)}, "
                f"got {waypoints.shape}"
            )
        return waypoints[self._rows].ravel().copy()

    def _initial_guess(self, warm_start: Trajectory | None) -> np.ndarray:
        if warm_start is None:
            goal = self.goal_q if self.goal_q is not None else self.goal_configuration()
            s = np.linspace(0.0, 1.0, self.n_waypoints)[:, None]
            waypoints = (1 - s) * self.start + s * goal
        else:
            if warm_start.dof != self.scene.dof:
                raise ValueError(
                    f"warm start has {warm_start.dof} joints, the robot has {self.scene.dof}"
                )
            # resample onto this planner's times (same relative timing)
            s = (warm_start.times - warm_start.times[0]) / warm_start.duration
            u = np.linspace(0.0, 1.0, self.n_waypoints)
            waypoints = np.column_stack(
                [np.interp(u, s, warm_start.waypoints[:, j]) for j in range(self.scene.dof)]
            )
        return np.clip(waypoints[self._rows].ravel(), self._lower, self._upper)

    def goal_configuration(self) -> np.ndarray:
        """A joint configuration reaching the goal (the joint goal itself, or for a
        hand-position goal the closest-to-start solution of a bounded least-squares IK
        that keeps the cup's orientation of the start), (dof,)."""
        if self.goal_q is not None:
            return self.goal_q.copy()
        if self._goal_configuration is not None:
            return self._goal_configuration.copy()
        scene = self.scene
        start_axis = hand_pose(scene, self.start)[1] @ scene.cup_axis
        data = scene.pin_model.createData()

        def residual(q):
            position, rotation = hand_pose(scene, q, data)
            return np.concatenate(
                [position - self.goal_position, 0.1 * (rotation @ scene.cup_axis - start_axis),
                 0.01 * (q - self.start)]
            )  # fmt: skip

        result = scipy.optimize.least_squares(
            residual, self.start, bounds=(scene.q_lower, scene.q_upper)
        )
        self._goal_configuration = result.x
        return result.x.copy()

    def _check_configuration(self, q: np.ndarray, name: str) -> np.ndarray:
        q = np.array(q, dtype=float)
        scene = self.scene
        if q.shape != (scene.dof,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be {scene.dof} finite joint angles, got {q}")
        outside = (q < scene.q_lower) | (q > scene.q_upper)
        if outside.any():
            joints = [scene.joint_names[j] for j in np.flatnonzero(outside)]
            raise ValueError(f"{name} is outside the joint limits at {joints}")
        return q

    def _check_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (len(self.feature_names),) or not np.all(np.isfinite(theta)):
            raise ValueError(
                f"theta must have {len(self.feature_names)} finite weights for "
                f"{self.feature_names}, got {theta}"
            )
        return theta


class _CostTerms(NamedTuple):
    """C (value) and the learned features Phi (F,) at one trajectory; for order >= 1 the
    gradients dC/dxi (N, dof) and dPhi/dxi (F, N, dof); for order 2 the Hessian blocks
    (N, dof, dof) of every term but efficiency and the couplings (N - 1, dof, dof)."""

    value: float
    features: np.ndarray
    gradient: np.ndarray | None
    feature_gradients: np.ndarray | None
    blocks: np.ndarray | None
    coupling: np.ndarray | None


_NOTHING2, _NOTHING3 = np.zeros((0, 0)), np.zeros((0, 0, 0))  # the kernel's unused outputs


def _rows_of(kin: HandKinematics, rows) -> HandKinematics:
    """The kinematics of some configurations (a slice or index array) of ``kin``."""
    fields = {name: None if getattr(kin, name) is None else getattr(kin, name)[rows]
              for name in ("position", "axis", "linear", "angular", "sphere_position",
                           "sphere_linear")}  # fmt: skip
    return HandKinematics(**fields)


def _band(matrix: np.ndarray, free: np.ndarray, bandwidth: int) -> np.ndarray:
    """Upper banded storage (bandwidth + 1, n_free) (LAPACK's layout) of the symmetric
    matrix (n, n) restricted to the variables ``free`` (n,) bool."""
    band = np.empty((bandwidth + 1, matrix.shape[0]))
    count = kernels.free_band(matrix, free, bandwidth, band)
    return band[:, :count]
