"""Tracking the current plan at 1 kHz: joint impedance set-points along the plan, the
impedance law with gravity compensation, and the safety limits (torque saturation, joint
speed, interaction force) every backend applies. Pure numerics: no clocks, no I/O.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from study.arms.base import ImpedanceCommand, StopReason
from study.robot.types import Trajectory

# libfranka's joint-impedance example gains: stiff enough to track a 20 s plan within a few
# milliradians, soft enough that a push of tens of newtons visibly deflects the hand.
PANDA_STIFFNESS = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
PANDA_DAMPING = (50.0, 50.0, 50.0, 20.0, 20.0, 20.0, 10.0)


def _vector(value: object, dof: int, name: str) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=float), (dof,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class ControlLimits:
    """Safety limits of one arm.

    torque_limits, velocity_limits: (dof,) absolute per-joint limits (N m, rad/s);
    force_limit: hand force (N, norm of the estimated wrench's force) above which the arm
    stops; max_position_error: (dof,) rad, the tracking error the stiffness acts on is
    clipped to this, so a replanned reference that jumps away cannot command a violent move.
    """

    torque_limits: np.ndarray
    velocity_limits: np.ndarray
    force_limit: float = 80.0
    max_position_error: np.ndarray = field(default_factory=lambda: np.full(1, 0.2))

    def __post_init__(self) -> None:
        torque = np.asarray(self.torque_limits, dtype=float)
        if torque.ndim != 1 or torque.size == 0:
            raise ValueError(f"torque_limits must be a (dof,) vector, got shape {torque.shape}")
        dof = torque.size
        for name in ("torque_limits", "velocity_limits", "max_position_error"):
            array = _vector(getattr(self, name), dof, name)
            if np.any(array <= 0):
                raise ValueError(f"{name} must be positive, got {array.tolist()}")
            object.__setattr__(self, name, array)
        if not np.isfinite(self.force_limit) or self.force_limit <= 0:
            raise ValueError(f"force_limit must be a positive number of newtons, got "
                             f"{self.force_limit}")

    @property
    def dof(self) -> int:
        return self.torque_limits.size


class TrackingReference:
    """Position and velocity set-points along a plan, for evaluation at 1 kHz.

    A clamped cubic spline through the plan's waypoints (zero velocity at start and goal,
    continuous acceleration), so velocity set-points exist and do not jump at waypoints;
    held at the end points outside the plan's time span. The coefficients are unpacked
    once per plan so that :meth:`at` costs a bisection and a Horner step.
    """

    def __init__(self, trajectory: Trajectory) -> None:
        spline = CubicSpline(trajectory.times, trajectory.waypoints, bc_type="clamped")
        self.trajectory = trajectory
        self._breaks = [float(t) for t in trajectory.times]
        # (segment, power, dof) with power 3, 2, 1, 0
        self._coefficients = np.ascontiguousarray(np.moveaxis(spline.c, 0, 1))
        self._start = trajectory.waypoints[0].copy()
        self._end = trajectory.waypoints[-1].copy()
        self._zero = np.zeros(trajectory.dof)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_des, dq_des), both (dof,), at time ``t`` seconds on the plan's clock."""
        if t <= self._breaks[0]:
            return self._start.copy(), self._zero.copy()
        if t >= self._breaks[-1]:
            return self._end.copy(), self._zero.copy()
        segment = bisect.bisect_right(self._breaks, t) - 1
        s = t - self._breaks[segment]
        # position and velocity in one small product: (2, 4) powers of s x (4, dof)
        both = np.array([[s * s * s, s * s, s, 1.0], [3.0 * s * s, 2.0 * s, 1.0, 0.0]]
                        ) @ self._coefficients[segment]
        return both[0], both[1]


def saturate(tau: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """tau (dof,) clipped per joint to +-limits (dof,) N m."""
    return np.minimum(np.maximum(tau, -limits), limits)


def check_safety(dq: np.ndarray, hand_force: np.ndarray,
                 limits: ControlLimits) -> StopReason | None:
    """Which limit a state violates, or None: joint speed |dq_j| > velocity_limits_j or
    hand force norm > force_limit (hand_force (3,) N); ERROR for a non-finite speed (a
    diverged simulation or a broken sensor). Speed is checked first because an arm out of
    control is the bigger danger."""
    excess = np.maximum.reduce(np.abs(dq) - limits.velocity_limits)
    if not excess <= 0.0:  # also true for NaN
        return StopReason.VELOCITY_LIMIT if np.isfinite(excess) else StopReason.ERROR
    if float(hand_force @ hand_force) > limits.force_limit**2:
        return StopReason.FORCE_LIMIT
    return None


def impedance_torque(q: np.ndarray, dq: np.ndarray, q_des: np.ndarray, dq_des: np.ndarray,
                     *, stiffness: np.ndarray, damping: np.ndarray,
                     max_error: np.ndarray) -> np.ndarray:
    """Joint impedance law K clip(q_des - q, +-max_error) + D (dq_des - dq), (dof,) N m.

    Without gravity and unsaturated: the arm backend adds its gravity compensation and
    saturates. The position error is clipped so that a replanned reference far from the
    arm pulls it back at a bounded torque instead of yanking it.
    """
    error = np.minimum(np.maximum(q_des - q, -max_error), max_error)
    return stiffness * error + damping * (dq_des - dq)


class GravityModel:
    """g(q) from a Pinocchio model (with its own scratch data); q is a Pinocchio
    configuration (nq,), the result (nv,) N m."""

    def __init__(self, model: pin.Model) -> None:
        self._model = model
        self._data = model.createData()

    def __call__(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self._model, self._data, q).copy()


@dataclass(frozen=True)
class TrackingGains:
    """Joint impedance gains for tracking a plan: stiffness (dof,) N m/rad and damping
    (dof,) N m s/rad."""

    stiffness: np.ndarray
    damping: np.ndarray

    def __post_init__(self) -> None:
        stiffness = np.array(self.stiffness, dtype=float)
        damping = np.array(self.damping, dtype=float)
        if stiffness.ndim != 1 or stiffness.shape != damping.shape:
            raise ValueError(f"stiffness {stiffness.shape} and damping {damping.shape} must be "
                             "(dof,) vectors of the same length")
        if np.any(stiffness < 0) or np.any(damping < 0) or not np.all(
            np.isfinite(np.r_[stiffness, damping])
        ):
            raise ValueError("stiffness and damping must be finite and non-negative")
        stiffness.setflags(write=False)
        damping.setflags(write=False)
        object.__setattr__(self, "stiffness", stiffness)
        object.__setattr__(self, "damping", damping)

    @classmethod
    def for_robot(cls, robot: str, dof: int, torque_limits: np.ndarray) -> TrackingGains:
        """libfranka's gains for the Panda; for other arms stiffness scaled to the torque
        limits (7 N m/rad per N m of limit, as the Panda's big joints) and damping 2 sqrt(K)
        (critically damped for about 1 kg m^2 of joint inertia)."""
        if robot == "panda" and dof == 7:
            return cls(np.array(PANDA_STIFFNESS), np.array(PANDA_DAMPING))
        stiffness = 7.0 * np.asarray(torque_limits, dtype=float)
        return cls(stiffness, 2.0 * np.sqrt(stiffness))


class PlanTracker:
    """Joint impedance set-points along the plan being executed.

    The study's controller tracked the current plan at the current clock time, and after a
    replan the new plan from the same time on. A replan can move the plan's configuration
    at time t by a lot, so the switch is blended: the set-point starts where the old one
    was (position and velocity) and joins the new plan over ``blend_time`` s with a cubic
    Hermite offset, keeping the commanded motion smooth (no torque step, no speed spike).
    """

    def __init__(self, trajectory: Trajectory, gains: TrackingGains, *,
                 blend_time: float = 1.0) -> None:
        if gains.stiffness.size != trajectory.dof:
            raise ValueError(f"gains are for {gains.stiffness.size} joints, the plan has "
                             f"{trajectory.dof}")
        if not blend_time > 0:
            raise ValueError(f"blend_time must be > 0 s, got {blend_time}")
        self.gains = gains
        self.blend_time = float(blend_time)
        self.reference = TrackingReference(trajectory)
        self._zero = np.zeros(trajectory.dof)
        self._offset = self._zero
        self._offset_rate = self._zero
        self._blend_start = -np.inf

    @property
    def trajectory(self) -> Trajectory:
        return self.reference.trajectory

    def set_point(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_des, dq_des), both (dof,), at time t, including any replan blending."""
        q, dq = self.reference.at(t)
        s = (t - self._blend_start) / self.blend_time
        if s < 1.0:
            s = max(s, 0.0)
            h00, h10 = (2 * s - 3) * s * s + 1, ((s - 2) * s + 1) * s
            d00, d10 = (6 * s - 6) * s, (3 * s - 4) * s + 1
            rate = self.blend_time * self._offset_rate
            q = q + h00 * self._offset + h10 * rate
            dq = dq + (d00 * self._offset + d10 * rate) / self.blend_time
        return q, dq

    def retarget(self, trajectory: Trajectory, t: float) -> None:
        """Track ``trajectory`` from time t on (a replan), blending from the current
        set-point."""
        q_old, dq_old = self.set_point(t)
        self.reference = TrackingReference(trajectory)
        q_new, dq_new = self.reference.at(t)
        self._offset, self._offset_rate = q_old - q_new, dq_old - dq_new
        self._blend_start = t

    def command(self, t: float) -> ImpedanceCommand:
        """The set-point at time t as a joint impedance command (the gains, no feedforward)."""
        q_des, dq_des = self.set_point(t)
        return ImpedanceCommand(q_des=q_des, dq_des=dq_des, stiffness=self.gains.stiffness,
                                damping=self.gains.damping, feedforward=self._zero)
