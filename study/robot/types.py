"""Frozen records passed between the numerics and the rest of the toolkit.

Shapes are stated per field. Weight vectors ``theta`` always cover the *learned* features
only, in the protocol's order (e.g. ``("cup", "table")``); features with a fixed weight
(efficiency in the study) live inside the planner's cost and never appear in ``theta``.
Records compare by identity (``eq=False``): their array fields have no single truth value.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


def _as_float_array(value: object, name: str, ndim: int) -> np.ndarray:
    array = np.array(value, dtype=float)  # a private copy: records are immutable
    if array.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time-parameterised path through configuration space (the paper's xi).

    waypoints: (N, dof) configurations; times: (N,) strictly increasing seconds.
    """

    waypoints: np.ndarray
    times: np.ndarray

    def __post_init__(self) -> None:
        waypoints = _as_float_array(self.waypoints, "waypoints", 2)
        times = _as_float_array(self.times, "times", 1)
        if waypoints.shape[0] != times.shape[0]:
            raise ValueError(
                f"waypoints has {waypoints.shape[0]} rows but times has {times.shape[0]}"
            )
        if waypoints.shape[0] < 2:
            raise ValueError("a trajectory needs at least two waypoints")
        if np.any(np.diff(times) <= 0):
            raise ValueError("times must be strictly increasing")
        object.__setattr__(self, "waypoints", waypoints)
        object.__setattr__(self, "times", times)

    @property
    def n_waypoints(self) -> int:
        return self.waypoints.shape[0]

    @property
    def dof(self) -> int:
        return self.waypoints.shape[1]

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def at(self, t: float) -> np.ndarray:
        """Configuration at time ``t`` by linear interpolation, held at both ends. (dof,)"""
        return np.array(
            [np.interp(t, self.times, self.waypoints[:, j]) for j in range(self.dof)]
        )

    def with_waypoints(self, waypoints: np.ndarray) -> Trajectory:
        """The same timing with other waypoints (for example a corrected trajectory)."""
        return Trajectory(waypoints=waypoints, times=self.times)


@dataclass(frozen=True, eq=False)
class WeightUpdate:
    """One learning step from one correction (paper Eq. 7, 9-10).

    theta_before, theta_after: (F,) learned weights; delta_phi: (F,) observed feature
    difference Phi(xi_c) - Phi(xi); chosen: index of the updated feature for the
    one-at-a-time strategies, None for all-at-once; scores: (F,) what the feature was
    chosen by (normalised |delta_phi| for Eq. 10, J(theta_i) . delta_phi for Eq. 9), or
    empty for all-at-once.
    """

    time: float
    strategy: str
    theta_before: np.ndarray
    theta_after: np.ndarray
    delta_phi: np.ndarray
    chosen: int | None = None
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        for name in ("theta_before", "theta_after", "delta_phi"):
            object.__setattr__(self, name, _as_float_array(getattr(self, name), name, 1))
        object.__setattr__(self, "scores", _as_float_array(self.scores, "scores", 1))
        n = self.theta_before.shape[0]
        if self.theta_after.shape[0] != n or self.delta_phi.shape[0] != n:
            raise ValueError("theta_before, theta_after and delta_phi must have equal length")
        if self.chosen is not None and not 0 <= self.chosen < n:
            raise ValueError(f"chosen feature index {self.chosen} is outside 0..{n - 1}")


@dataclass(frozen=True, eq=False)
class Plan:
    """The planner's answer for one theta.

    trajectory: the optimal xi*(theta); features: (F,) learned features Phi(xi*);
    cost: theta . Phi plus the fixed-weight terms; trace: objective value per iteration.
    """

    theta: np.ndarray
    trajectory: Trajectory
    features: np.ndarray
    cost: float
    converged: bool
    iterations: int
    trace: tuple[float, ...] = ()


class Planner(Protocol):
    """argmin over trajectories of the fixed-weight cost + theta . Phi(xi) (paper Eq. 2)."""

    feature_names: tuple[str, ...]

    def plan(self, theta: np.ndarray, *, warm_start: Trajectory | None = None) -> Plan:
        """Optimal trajectory for the learned weights ``theta`` (F,)."""
        ...

    def feature_jacobian(self, plan: Plan) -> np.ndarray:
        """J with J[:, i] = d Phi(xi*(theta)) / d theta_i at ``plan`` (paper Eq. 8), (F, F).

        Computed by implicit differentiation of the optimum.
        """
        ...
