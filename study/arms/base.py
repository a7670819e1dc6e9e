"""The contract between the session runner and any arm, simulated or real.

Frames, signs and units (every implementation follows them):
- joint quantities are in the robot's joint order, radians, rad/s and N m;
- ``tau_measured`` is the joint torque the robot measures (link-side sensors or motor
  current), ``tau_ext`` the estimated torque that the *environment* applies to the joints,
  positive when it would accelerate the joint positively (gravity, friction and the
  commanded torque removed); under no contact it is near zero;
- ``ee_position`` (3,) m and ``ee_rotation`` (3, 3) are the hand frame in the world frame
  (z up, origin at the robot base);
- ``ee_wrench`` (6,) is the estimated external wrench on the hand, force (N) then torque
  (N m), expressed in the world frame at the hand frame's origin;
- ``time`` is seconds since the backend started, monotonic.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

import numpy as np


class StopReason(StrEnum):
    """Why an arm stopped; recorded with every stop."""

    REQUESTED = "requested"
    WATCHDOG = "watchdog"  # commands stopped arriving
    FORCE_LIMIT = "force_limit"  # interaction force above the safety limit
    VELOCITY_LIMIT = "velocity_limit"
    TORQUE_LIMIT = "torque_limit"
    CONNECTION_LOST = "connection_lost"
    ERROR = "error"


@dataclass(frozen=True)
class ArmState:
    """One sample of the arm's state; see the module docstring for frames and units."""

    time: float
    q: np.ndarray
    dq: np.ndarray
    tau_measured: np.ndarray
    tau_ext: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    ee_wrench: np.ndarray
    stopped: bool = False
    stop_reason: StopReason | None = None
    stop_detail: str = ""
    """What tripped the stop, with the value measured in the sample that tripped it (a
    backend whose loop runs apart from the caller's, like the Franka's, has moved on by the
    time the caller reads a stopped state); empty when the backend does not say."""


@dataclass(frozen=True)
class ArmCapabilities:
    """What a backend can do and the limits it enforces.

    torque_limits, velocity_limits: (dof,) absolute limits per joint (N m, rad/s);
    force_limit: interaction force (N) on the hand above which the arm stops.
    """

    name: str
    dof: int
    control_period: float
    torque_limits: np.ndarray
    velocity_limits: np.ndarray
    force_limit: float
    has_torque_control: bool
    has_impedance_control: bool
    has_native_external_torque: bool
    watchdog_timeout: float


def describe_limit(reason: StopReason | None, *, dq: np.ndarray, wrench: np.ndarray,
                   caps: ArmCapabilities) -> str:
    """The limit a stop tripped, with the measured and the limit value, e.g.
    ``force_limit: hand force 1e+05 N > 60 N``, from the sample's joint speeds ``dq``
    (dof,) and hand ``wrench`` (6,)."""
    if reason == StopReason.FORCE_LIMIT:
        force = float(np.linalg.norm(wrench[:3]))
        return f"{reason}: hand force {force:.6g} N > {caps.force_limit:.6g} N"
    if reason == StopReason.VELOCITY_LIMIT:
        ratio = np.abs(dq) / np.asarray(caps.velocity_limits, dtype=float)
        j = int(np.argmax(ratio))
        return (f"{reason}: joint {j + 1} speed {abs(float(dq[j])):.6g} rad/s > "
                f"{float(caps.velocity_limits[j]):.6g} rad/s")
    if reason == StopReason.WATCHDOG:
        return f"{reason}: no command for {caps.watchdog_timeout:.6g} s"
    return str(reason)


@dataclass(frozen=True)
class ImpedanceCommand:
    """Joint impedance set-point: tau = K (q_des - q) + D (dq_des - dq) + feedforward.

    q_des, dq_des, stiffness, damping, feedforward: (dof,).
    """

    q_des: np.ndarray
    dq_des: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    feedforward: np.ndarray


@runtime_checkable
class ArmBackend(Protocol):
    """A 1 kHz-style read / command cycle, the same for simulation and hardware.

    ``wait_for_next_cycle`` advances one control period: the simulation steps its physics,
    a real arm blocks until the next state arrives. A backend whose ``command_*`` methods
    are not called for ``watchdog_timeout`` seconds stops the arm by itself
    (``StopReason.WATCHDOG``). Torque commands are saturated at ``torque_limits`` and the
    arm stops if a joint speed exceeds ``velocity_limits``.
    """

    @property
    def capabilities(self) -> ArmCapabilities: ...

    def read(self) -> ArmState: ...

    def wait_for_next_cycle(self) -> ArmState: ...

    def command_torque(self, tau: np.ndarray) -> None: ...

    def command_impedance(self, command: ImpedanceCommand) -> None: ...

    def stop(self, reason: StopReason = StopReason.REQUESTED) -> None: ...

    def recover(self) -> None: ...

    def close(self) -> None: ...
