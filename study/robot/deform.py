"""Correction propagation (paper Eq. 3): xi_c = xi + M^-1 (0, .., delta_q, .., 0)^T.

A configuration change at the current waypoint is smoothed over the next ``window``
waypoints with the study's H = R^-1 e1 (Dragan's M^-1); xi_c only feeds the learner.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from study.robot.types import Trajectory


@lru_cache(maxsize=32)
def _propagation_vector(n: int) -> np.ndarray:
    # A: (n + 2, n) finite-difference matrix, column j holds the stencil (1, -2, 1) at rows
    # j..j+2, so ||A d||^2 is the squared acceleration of a displacement d that is zero just
    # before and after the window; R = A^T A is the smoothness metric M.
    a = np.zeros((n + 2, n))
    for column in range(n):
        a[column : column + 3, column] = (1.0, -2.0, 1.0)
    h = np.linalg.solve(a.T @ a, np.eye(n)[0])
    h *= np.sqrt(n) / np.linalg.norm(h)  # the study's scaling, ||H|| = sqrt(n)
    h.setflags(write=False)
    return h


def propagation_vector(n: int) -> np.ndarray:
    """H = R^-1 e1 with R = A^T A, rescaled so ||H|| = sqrt(n); (n,).

    n = 5 gives about [1.003, 1.338, 1.204, 0.803, 0.334]. Cached; returns a read-only array.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"propagation window must be a positive integer, got {n!r}")
    return _propagation_vector(int(n))


def deform(
    trajectory: Trajectory, index: int, delta_q: np.ndarray, *, window: int = 5
) -> Trajectory | None:
    """The corrected trajectory xi_c of Eq. 3, or None near the end.

    trajectory: the current plan xi, waypoints (N, dof); index: the waypoint the robot is at
    when pushed (0 <= index < N); delta_q: (dof,) configuration change, already multiplied
    by the caller's admittance gain (the study: delta_q = mu * tau, mu = -0.01).

    Convention (as in the study, "n = 5 waypoints after the current one"): waypoints
    index + 1 .. index + window are shifted, waypoint index + k by H[k - 1] * delta_q; the
    current and all other waypoints are unchanged. When the window would run past the last
    waypoint (index + window > N - 1) the study makes no update, and neither do we: None.
    """
    delta_q = np.asarray(delta_q, dtype=float)
    if delta_q.shape != (trajectory.dof,):
        raise ValueError(f"delta_q must have shape ({trajectory.dof},), got {delta_q.shape}")
    if not np.all(np.isfinite(delta_q)):
        raise ValueError(f"delta_q contains non-finite values: {delta_q}")
    last = trajectory.n_waypoints - 1
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index <= last:
        raise ValueError(f"waypoint index {index!r} is outside 0..{last}")
    h = propagation_vector(window)
    if index + window > last:
        return None
    waypoints = np.array(trajectory.waypoints)
    waypoints[index + 1 : index + 1 + window] += h[:, None] * delta_q[None, :]
    return trajectory.with_waypoints(waypoints)
