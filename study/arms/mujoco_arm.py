"""The simulated arm: MuJoCo physics at 1 kHz behind the ``ArmBackend`` protocol.

It behaves like a torque-controlled real arm: it compensates gravity itself, saturates
torques, stops on speed, force and watchdog limits, and reports the external torque its
*momentum observer* estimates from q, dq and the applied torque (never the simulator's
applied forces). Simulated people push it through :meth:`MuJoCoArm.apply_hand_wrench`.

Every cycle's numerics (impedance law, saturation, observer, hand kinematics and wrench,
safety checks) run compiled in ``study.arms.kernels``, on the arm's Pinocchio model; per
cycle Python only calls two kernels and ``mj_step`` and wraps the result in an ``ArmState``.
"""

from __future__ import annotations

import math
import operator
from typing import NamedTuple

import mujoco
import numpy as np

from study.arms import kernels
from study.arms.base import (
    ArmCapabilities,
    ArmState,
    ImpedanceCommand,
    StopReason,
    describe_limit,
)
from study.arms.control import ControlLimits, PlanTracker, TrackingGains, fast_constructor
from study.arms.watchdog import Watchdog
from study.robot.scene import Scene

_arm_state = fast_constructor(ArmState)
_impedance_command = fast_constructor(ImpedanceCommand)
_LIMIT_TRIPPED = {kernels.VELOCITY_LIMIT: StopReason.VELOCITY_LIMIT,
                  kernels.NOT_FINITE: StopReason.ERROR,
                  kernels.FORCE_LIMIT: StopReason.FORCE_LIMIT}


class TrackedCycles(NamedTuple):
    """What ``MuJoCoArm.track_cycles`` did: the last state, the number of cycles run, the
    largest squared hand force (N^2) of their states, and whether it stopped at the goal."""

    state: ArmState
    cycles: int
    peak_force_sq: float
    at_goal: bool


def default_limits(scene: Scene, *, force_limit: float = 60.0) -> ControlLimits:
    """The scene's torque limits, 90% of its speed limits (a margin, as the protocol's
    [safety] table) and ``force_limit`` N on the hand."""
    return ControlLimits(
        torque_limits=np.asarray(scene.torque_limits, dtype=float),
        velocity_limits=0.9 * np.asarray(scene.velocity_limits, dtype=float),
        force_limit=force_limit,
    )


class MuJoCoArm:
    """``ArmBackend`` on a :class:`~study.robot.scene.Scene`, one ``mj_step`` per cycle.

    Commands: ``command_torque(tau)`` is the joint torque *on top of* the arm's own gravity
    compensation (as on a Franka or a JACO in torque mode); ``command_impedance`` is
    evaluated every cycle against the newest state. The last command is held until the
    next one; the watchdog stops the arm if none arrives for ``watchdog_timeout`` s of
    simulated time. A stopped arm brakes and holds where it stopped (gravity compensated
    joint impedance with ``hold_stiffness``) and ignores commands until :meth:`recover`.

    scene: the robot and world (its models are used, never modified); q0: (dof,) initial
    joint angles (default ``scene.home``); limits: safety limits (default
    :func:`default_limits`); observer_gain: momentum observer bandwidth, 1/s.
    """

    def __init__(self, scene: Scene, *, q0: np.ndarray | None = None,
                 limits: ControlLimits | None = None, watchdog_timeout: float = 0.1,
                 observer_gain: float = 100.0, hold_stiffness: np.ndarray | None = None,
                 wrench_damping: float = 1e-2) -> None:
        self.scene = scene
        self.limits = default_limits(scene) if limits is None else limits
        if self.limits.dof != scene.dof:
            raise ValueError(f"limits are for {self.limits.dof} joints, the scene "
                             f"{scene.robot_name} has {scene.dof}")
        self._model = scene.mj_model
        self._data = data = mujoco.MjData(self._model)
        # views on the MjData, made once (each attribute access builds a new one)
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._qfrc_applied = data.qfrc_applied
        self._hand_point = data.site_xpos[scene.hand_site]  # a view: updated by every step
        self._model_address, self._data_address = self._model._address, data._address
        self._result = np.zeros(3)
        self._watchdog = Watchdog(watchdog_timeout)
        self._dt = float(self._model.opt.timestep)
        if np.any(np.asarray(observer_gain) <= 0) or not np.all(np.isfinite(observer_gain)):
            raise ValueError(f"observer gain must be positive and finite, got {observer_gain}")
        torque_limits = self.limits.torque_limits
        hold_stiffness = (5.0 * torque_limits if hold_stiffness is None
                          else np.asarray(hold_stiffness, dtype=float))
        chain = kernels.chain_model(
            scene.pin_model, scene.hand_frame, gain=observer_gain, torque_limits=torque_limits,
            velocity_limits=self.limits.velocity_limits,
            max_error=self.limits.max_position_error, hold_stiffness=hold_stiffness,
            hold_damping=2.0 * np.sqrt(hold_stiffness), force_limit=self.limits.force_limit,
            wrench_damping=wrench_damping, period=self._dt)
        if chain is None:
            raise ValueError(f"{scene.robot_name}: the simulated arm needs a serial chain of "
                             "revolute joints (what study.arms.kernels computes)")
        self._joints, self._extras = chain.joints, chain.extras
        self._work = kernels.work_vector(chain)
        self._n = n = scene.dof
        self._state_size = chain.state_size
        self._hold_target = self._work[5 * n:6 * n]  # views into the work vector
        self._torque_target = self._work[6 * n:7 * n]
        self._applied_wrench = np.zeros(6)
        self._pushing = False
        self._zero = np.zeros(n)
        self._dof_shape = (n,)
        # the ArmState fields' views of one state buffer (kernels' layout), in one call
        self._state_views = operator.itemgetter(
            slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n),
            slice(4 * n, 4 * n + 3), slice(4 * n + 3, 4 * n + 12), slice(4 * n + 12, None))
        self._held_set_point: tuple[np.ndarray, TrackingGains] | None = None
        self._push_in_qfrc = False
        q_start = scene.home if q0 is None else np.asarray(q0, dtype=float)
        if q_start.shape != (scene.dof,):
            raise ValueError(f"q0 must have shape ({scene.dof},), got {q_start.shape}")
        self._capabilities = ArmCapabilities(
            name=f"mujoco-{scene.robot_name}",
            dof=scene.dof,
            control_period=self._dt,
            torque_limits=self.limits.torque_limits,
            velocity_limits=self.limits.velocity_limits,
            force_limit=self.limits.force_limit,
            has_torque_control=True,
            has_impedance_control=True,
            has_native_external_torque=False,
            watchdog_timeout=watchdog_timeout,
        )
        self._closed = False
        self.reset(q_start)

    # -- simulation-only ------------------------------------------------------------------

    @property
    def data(self) -> mujoco.MjData:
        """The live MjData (for a viewer: its mouse perturbation lands in
        ``data.xfrc_applied``, which this arm leaves to MuJoCo to apply)."""
        return self._data

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> ArmState:
        """Put the arm at (q, dq) at time 0, idle and not stopped (simulation only)."""
        data = self._data
        mujoco.mj_resetData(self._model, data)
        data.qpos[:] = q
        data.qvel[:] = 0.0 if dq is None else dq
        mujoco.mj_forward(self._model, data)
        self._stopped = False
        self._stop_reason: StopReason | None = None
        self._stop_detail = ""
        self._torque_command: np.ndarray | None = None
        self._impedance_command: ImpedanceCommand | None = None
        self._held_set_point = None
        self._hold_target[:] = data.qpos
        self._watchdog.reset()
        self._applied_wrench = np.zeros(6)
        self._pushing = False
        # the observer starts here; the torque applied so far is the gravity compensation
        state = np.empty(self._state_size)
        self._observe(state, start=True)
        n = self._n
        state[2 * n:3 * n] = self._work[2 * n:3 * n]
        self._state = self._make_state(state)
        return self._state

    def apply_hand_wrench(self, wrench: np.ndarray) -> None:
        """Push the hand with wrench (6,) (force N, torque N m, world axes) applied at the
        hand frame's origin (the grasp point, not the body's centre of mass) from the next
        step on, until replaced; zeros release. Simulation only: this is the person."""
        wrench = np.array(wrench, dtype=float)  # a copy: the caller may reuse theirs
        # one dot product checks every entry (a NaN or an infinity makes it non-finite)
        size = float(wrench @ wrench) if wrench.shape == (6,) else math.nan
        if not math.isfinite(size):
            raise ValueError(f"hand wrench must be a finite (6,) vector, got {wrench!r}")
        self._applied_wrench = wrench
        self._pushing = size != 0.0

    @property
    def applied_wrench(self) -> np.ndarray:
        """The wrench :meth:`apply_hand_wrench` set (the truth the observer estimates)."""
        return self._applied_wrench.copy()

    # -- ArmBackend -----------------------------------------------------------------------

    @property
    def capabilities(self) -> ArmCapabilities:
        return self._capabilities

    def read(self) -> ArmState:
        return self._state

    def command_torque(self, tau: np.ndarray) -> None:
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.scene.dof,):
            raise ValueError(f"torque command must have shape ({self.scene.dof},), got "
                             f"{tau.shape}")
        if not np.all(np.isfinite(tau)):
            self.stop(StopReason.ERROR)
            return
        self._watchdog.kick(self._data.time)
        self._torque_command = tau.copy()
        self._torque_target[:] = tau
        self._impedance_command = None
        self._held_set_point = None

    def command_impedance(self, command: ImpedanceCommand) -> None:
        shape = self._dof_shape
        try:  # the fast path of every cycle: five attribute reads
            valid = (command.q_des.shape == shape and command.dq_des.shape == shape
                     and command.stiffness.shape == shape and command.damping.shape == shape
                     and command.feedforward.shape == shape)
        except AttributeError:
            valid = False
        if not valid:
            for name in ("q_des", "dq_des", "stiffness", "damping", "feedforward"):
                value = getattr(command, name)
                if np.shape(value) != shape:
                    raise ValueError(f"ImpedanceCommand.{name} must have shape {shape}, got "
                                     f"{np.shape(value)}")
            command = ImpedanceCommand(*(np.asarray(getattr(command, name), dtype=float)
                                         for name in ("q_des", "dq_des", "stiffness",
                                                      "damping", "feedforward")))
        self._watchdog.kick(self._data.time)
        self._impedance_command = command
        self._held_set_point = None
        self._torque_command = None

    def stop(self, reason: StopReason = StopReason.REQUESTED) -> None:
        if self._stopped:
            return
        self._stopped = True
        self._stop_reason = StopReason(reason)
        self._stop_detail = describe_limit(self._stop_reason, dq=self._state.dq,
                                           wrench=self._state.ee_wrench, caps=self.capabilities)
        self._hold_target[:] = self._qpos
        self._state = self._restate()

    def recover(self) -> None:
        """Clear a stop: the arm holds where it is until the next command."""
        self._stopped = False
        self._stop_reason = None
        self._stop_detail = ""
        self._torque_command = None
        self._impedance_command = None
        self._held_set_point = None
        self._hold_target[:] = self._qpos
        self._watchdog.reset()
        self._state = self._restate()

    def close(self) -> None:
        self._closed = True


    def wait_for_next_cycle(self) -> ArmState:
        """Apply the current command for one control period, step the physics, estimate the
        external torque and check the safety limits. Returns the new state."""
        if self._closed:
            raise RuntimeError("the MuJoCo arm was closed")
        data = self._data
        if not self._stopped and self._watchdog.check(data.time):
            self.stop(StopReason.WATCHDOG)
        state = np.empty(self._state_size)  # the new state's own buffer (states are kept)
        command = self._current_impedance_command()
        zero = self._zero
        if self._stopped or (self._torque_command is None and command is None):
            kernels.control_torque(kernels.HOLD, zero, zero, zero, zero, zero, self._joints,
                                   self._work, state, self._ctrl)
        elif command is None:
            kernels.control_torque(kernels.TORQUE, zero, zero, zero, zero, zero,
                                   self._joints, self._work, state, self._ctrl)
        else:
            kernels.control_torque(kernels.IMPEDANCE, command.q_des, command.dq_des,
                                   command.stiffness, command.damping, command.feedforward,
                                   self._joints, self._work, state, self._ctrl)
        if self._pushing or self._push_in_qfrc:
            self._apply_push()
        mujoco.mj_step(self._model, data)
        tripped = self._observe(state, start=False)
        if tripped is not None and not self._stopped:
            self._stopped = True
            self._stop_reason = tripped
            self._hold_target[:] = self._qpos
            self._state = self._make_state(state)
            self._note_trip()
            return self._state
        self._state = self._make_state(state)
        return self._state

    def track_cycles(self, tracker: PlanTracker, *, cycles: int, clock_offset: float,
                     stop_time: float = math.inf, goal_from: int | None = None,
                     goal: np.ndarray | None = None,
                     goal_tolerance: float = 0.0) -> TrackedCycles:
        """Up to ``cycles`` control cycles in compiled code, each exactly
        ``command_impedance(tracker.command(t))`` then ``wait_for_next_cycle()`` with t the
        trial time (arm time - ``clock_offset``) of the newest state, under the hand wrench
        last applied: impedance law, saturation, the observer, the force and speed limits
        and the watchdog in every cycle. Stops early after a cycle that trips a limit,
        whose trial time reaches ``stop_time`` (when the caller must act: a person's next
        decision), or, from the ``goal_from``-th cycle on, that has every joint within
        ``goal_tolerance`` of ``goal``. A stopped arm runs one ordinary cycle."""
        if self._closed:
            raise RuntimeError("the MuJoCo arm was closed")
        data = self._data
        now = data.time
        if not self._stopped and self._watchdog.check(now):
            self.stop(StopReason.WATCHDOG)
        if self._stopped or cycles < 1:
            self.command_impedance(tracker.command(now - clock_offset))
            state = self.wait_for_next_cycle()
            fx, fy, fz = state.ee_wrench[:3].tolist()
            return TrackedCycles(state, 1, fx * fx + fy * fy + fz * fz, False)
        if self._push_in_qfrc and not self._pushing:
            data.qfrc_applied[:] = 0.0
            self._push_in_qfrc = False
        reference, scalars, gains = tracker.compiled_reference()
        state = np.empty(self._state_size)
        set_point = np.empty(2 * self._n)
        result = self._result
        code = kernels.track_cycles(
            cycles, self._model_address, self._data_address, now, self._dt,
            clock_offset, stop_time, cycles + 1 if goal_from is None else goal_from,
            self._zero if goal is None else goal, goal_tolerance, self._qpos, self._qvel,
            self._ctrl, self._qfrc_applied, self._hand_point, self._applied_wrench,
            self.scene.hand_body, self._pushing, reference, scalars, gains.stiffness,
            gains.damping, self._zero, self._joints, self._extras, self._work, state,
            set_point, result)
        now = data.time
        if result[2] != now:
            raise RuntimeError(f"MuJoCo's clock {now!r} s differs from the compiled "
                               f"loop's {result[2]!r} s")
        self._push_in_qfrc = self._pushing
        self._watchdog.kick(now - self._dt)  # the last cycle's command, held
        # the last cycle's command is built only if a later cycle runs outside this loop
        self._held_set_point = (set_point, gains)
        self._impedance_command = self._torque_command = None
        if code < kernels.CYCLES_DONE:  # a limit of observe
            if code == kernels.RANK_DEFICIENT:
                self._observe_failed()
            self._stopped = True
            self._stop_reason = _LIMIT_TRIPPED[code]
            self._hold_target[:] = self._qpos
            self._state = self._make_state(state, now)
            self._note_trip()
        else:
            self._state = self._make_state(state, now)
        state_now = self._state
        return TrackedCycles(state_now, int(result[0]), float(result[1]),
                             code == kernels.GOAL_REACHED)

    # -- internals ------------------------------------------------------------------------

    def _current_impedance_command(self) -> ImpedanceCommand | None:
        """The impedance command being held (the last of ``track_cycles``' set-points, built
        now if it was not yet)."""
        held = self._held_set_point
        if held is not None:
            set_point, gains = held
            n = self._n
            self._impedance_command = _impedance_command(
                q_des=set_point[:n], dq_des=set_point[n:], stiffness=gains.stiffness,
                damping=gains.damping, feedforward=self._zero)
            self._held_set_point = None
        return self._impedance_command

    def _observe(self, state: np.ndarray, *, start: bool) -> StopReason | None:
        """The kernel after a step: the new state into ``state``; the limit it trips."""
        code = kernels.observe(self._qpos, self._qvel, self._joints, self._extras,
                               self._work, state, start)
        if code == kernels.SAFE:
            return None
        if code == kernels.RANK_DEFICIENT:
            self._observe_failed()
        return _LIMIT_TRIPPED[code]

    def _observe_failed(self) -> None:
        raise ValueError("hand Jacobian is rank deficient beyond the wrench damping "
                         f"{np.sqrt(self._extras[kernels.WRENCH_DAMPING_SQ]):g}")

    def _apply_push(self) -> None:
        data = self._data
        if self._push_in_qfrc:
            data.qfrc_applied[:] = 0.0
            self._push_in_qfrc = False
        if not self._pushing:
            return
        self._push_in_qfrc = True
        # mj_applyFT maps the wrench at a point through that point's Jacobian: a force at
        # the grasp point, not at the cup body's centre of mass as xfrc_applied would.
        point = data.site_xpos[self.scene.hand_site]
        mujoco.mj_applyFT(self._model, data, self._applied_wrench[:3],
                          self._applied_wrench[3:], point, self.scene.hand_body,
                          data.qfrc_applied)

    def _make_state(self, state: np.ndarray, time: float | None = None) -> ArmState:
        """The ``ArmState`` viewing one state buffer (see ``kernels``' layout) at ``time``
        (default the simulation's now): its arrays are never written again."""
        q, dq, tau, tau_ext, position, rotation, wrench = self._state_views(state)
        return _arm_state(
            time=float(self._data.time if time is None else time), q=q, dq=dq,
            tau_measured=tau, tau_ext=tau_ext, ee_position=position,
            ee_rotation=rotation.reshape(3, 3), ee_wrench=wrench, stopped=self._stopped,
            stop_reason=self._stop_reason, stop_detail=self._stop_detail)

    def _note_trip(self) -> None:
        """The limit the current state just tripped, kept for every later stopped state."""
        state = self._state
        self._stop_detail = describe_limit(self._stop_reason, dq=state.dq,
                                           wrench=state.ee_wrench, caps=self.capabilities)
        self._state = self._restate()

    def _restate(self) -> ArmState:
        """The current state with the current stop flags (after stop / recover)."""
        old = self._state
        return _arm_state(time=old.time, q=old.q, dq=old.dq, tau_measured=old.tau_measured,
                          tau_ext=old.tau_ext, ee_position=old.ee_position,
                          ee_rotation=old.ee_rotation, ee_wrench=old.ee_wrench,
                          stopped=self._stopped, stop_reason=self._stop_reason,
                          stop_detail=self._stop_detail)
