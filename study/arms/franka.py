"""A Franka (Panda / FR3) arm behind the ``ArmBackend`` protocol, on pylibfranka.

A background thread runs libfranka's 1 kHz torque loop in Python (readOnce -> observer,
limits, watchdog -> writeOnce); the trial loop reads the newest state and sets commands.
Needs the optional extra ``phri-study[franka]``; tests run it against franky-sim.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import sys
import threading
import time
from enum import Enum
from importlib import resources

import numpy as np
import pinocchio as pin

from study.arms.base import (
    ArmBackend,
    ArmCapabilities,
    ArmState,
    ImpedanceCommand,
    StopReason,
    describe_limit,
)
from study.arms.control import PANDA_DAMPING, PANDA_STIFFNESS
from study.arms.observer import MomentumObserver, estimate_wrench
from study.arms.watchdog import Watchdog
from study.robot.scene import Scene, cup_in_link, to_pin_q

DOF = 7
CONTROL_PERIOD = 1e-3  # s; the Franka sends a state and expects a command every ms
# FR3 data sheet / franka_description: joint torque limits (N m), joint speed limits (rad/s)
FR3_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
FR3_MAX_JOINT_SPEED = (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26)
# FR3 joint limits (rad) from franka_description's fr3.urdf; the Panda's differ (joint 6
# goes down to -0.0175 there, 0.4398 on the FR3), so a plan for the Panda scene can ask for
# an FR3 pose it cannot reach: set-points are clamped into these, minus a margin.
FR3_Q_LOWER = (-2.9007, -1.8361, -2.9007, -3.0770, -2.8763, 0.4398, -3.0508)
FR3_Q_UPPER = (2.9007, 1.8361, 2.9007, -0.1169, 2.8763, 4.6216, 3.0508)
MAX_TORQUE_RATE = 1000.0  # N m/s, libfranka's kMaxTorqueRate; faster changes are rejected
GRAVITY = (0.0, 0.0, -9.81)  # m/s^2 in the base frame, for libfranka's gravity model
# The scene's hand frame is the cup frame; libfranka's and franky-sim's O_T_EE (the default
# F_T_EE) is the TCP, which has the orientation of the URDF's panda_hand link.
EE_LINK = "panda_hand"
SWITCH_INTERVAL = 5e-4  # s, see FrankaArm.__init__


@dataclasses.dataclass(frozen=True)
class FrankaConfig:
    """Connection and safety settings of one Franka arm.

    robot_ip: IP address of the arm's control interface (an address, never a host name, so
    nothing is looked up); 127.0.0.1 is franky-sim. torque_limits (N m), velocity_limits
    (rad/s): (7,) per joint, the loop saturates and stops at them; force_limit: N on the
    hand; watchdog_timeout: s without a command before the arm stops by itself;
    stiffness, damping: (7,) gains of the hold that follows a (re)start; brake_damping:
    (7,) N m s/rad of the brake after a stop; brake_time: s of braking before control
    is handed back to the robot (which then holds its position); joint_margin: rad
    kept from the FR3 joint limits by every set-point; max_position_error: rad, the
    impedance error is clipped to it (a jump in the reference cannot yank the arm);
    setpoint_speed: fraction of velocity_limits at which the impedance set-point may move
    (a replan that jumps becomes a ramp);
    collision_torque (N m, 7) and collision_force (N, N m; 6): libfranka's reflex
    thresholds, set above our own limits so that our stop comes first; realtime: demand
    a real-time kernel (libfranka's kEnforce) -- required on hardware, off for franky-sim;
    observer_gain: 1/s bandwidth of the momentum observer.
    """

    robot_ip: str = "127.0.0.1"
    torque_limits: tuple[float, ...] = FR3_TORQUE_LIMITS
    velocity_limits: tuple[float, ...] = (1.0,) * DOF
    force_limit: float = 80.0
    watchdog_timeout: float = 0.5
    stiffness: tuple[float, ...] = PANDA_STIFFNESS
    damping: tuple[float, ...] = PANDA_DAMPING
    brake_damping: tuple[float, ...] = (40.0, 40.0, 40.0, 40.0, 10.0, 10.0, 5.0)
    brake_time: float = 0.3
    joint_margin: float = 0.05
    max_position_error: float = 0.2
    setpoint_speed: float = 0.6
    collision_torque: tuple[float, ...] = (100.0, 100.0, 100.0, 100.0, 30.0, 30.0, 30.0)
    collision_force: tuple[float, ...] = (150.0, 150.0, 150.0, 40.0, 40.0, 40.0)
    realtime: bool = False
    observer_gain: float = 50.0

    def __post_init__(self) -> None:
        try:
            ipaddress.ip_address(self.robot_ip)
        except ValueError as error:
            raise ValueError(
                f"robot_ip must be an IP address (e.g. 172.16.0.2), got {self.robot_ip!r}"
            ) from error
        for name, size in (("torque_limits", DOF), ("velocity_limits", DOF),
                           ("stiffness", DOF), ("damping", DOF), ("brake_damping", DOF),
                           ("collision_torque", DOF), ("collision_force", 6)):  # fmt: skip
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (size,) or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ValueError(f"{name} must be {size} non-negative numbers, got {value}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        if np.any(np.array(self.torque_limits) > np.array(FR3_TORQUE_LIMITS)):
            raise ValueError(f"torque_limits {self.torque_limits} exceed the FR3's "
                             f"{FR3_TORQUE_LIMITS}")
        if np.any(np.array(self.velocity_limits) > np.array(FR3_MAX_JOINT_SPEED)):
            raise ValueError(f"velocity_limits {self.velocity_limits} exceed the FR3's "
                             f"{FR3_MAX_JOINT_SPEED}")
        for name in ("force_limit", "watchdog_timeout", "brake_time", "max_position_error",
                     "observer_gain", "setpoint_speed"):  # fmt: skip
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not 0 <= self.joint_margin < 0.5:
            raise ValueError(f"joint_margin must be in [0, 0.5) rad, got {self.joint_margin}")


@dataclasses.dataclass(frozen=True)
class Fault:
    """Why the loop stopped: time (s, backend clock), reason and the library's message."""

    time: float
    reason: StopReason
    detail: str = ""


def fr3_dynamics_model() -> pin.Model:
    """The FR3's rigid-body dynamics (with its hand) for the momentum observer.

    Read from the MJCF that franky-sim simulates (MuJoCo Menagerie's FR3 with the Franka
    hand, armature included; fingers locked), so in simulation the observer sees exactly
    the simulated dynamics. The scene's Panda model has the same kinematics (checked to
    1e-15 m) but other link masses, so it must not be used for the FR3's dynamics.
    """
    try:
        assets = resources.files("franky_sim") / "assets" / "fr3.xml"
    except ModuleNotFoundError as error:
        raise RuntimeError(
            "the FR3 model comes with franky-sim: pip install 'phri-study[franka]'"
        ) from error
    with resources.as_file(assets) as path:
        full = pin.buildModelFromMJCF(str(path))
    fingers = [full.getJointId(name) for name in ("finger_joint1", "finger_joint2")]
    q_ref = pin.neutral(full)
    return pin.buildReducedModel(full, fingers, q_ref)


class _Mode(Enum):
    IDLE = "idle"  # the robot's own controller holds the arm; we only read
    ACTIVE = "active"  # our torque loop runs
    BRAKING = "braking"  # our loop damps the motion out before handing back to the robot
    DISCONNECTED = "disconnected"


@dataclasses.dataclass
class _Command:
    kind: str  # "hold" | "torque" | "impedance"
    tau: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(DOF))
    impedance: ImpedanceCommand | None = None
    q_hold: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(DOF))


class FrankaArm:
    """``ArmBackend`` for a Franka Panda / FR3 through libfranka (pylibfranka).

    Threads: a loop thread owns the libfranka connection; it reads every state (1 kHz),
    runs the momentum observer on (q, dq, tau_J) with the FR3 dynamics, computes the hand
    pose and wrench with the scene's kinematics, checks the watchdog and the limits, and
    writes the torque of the latest command. The caller's thread only swaps commands and
    reads states, so a slow replan never starves the 1 kHz loop.

    Command semantics (the same as the MuJoCo arm): the robot compensates gravity itself;
    ``command_torque(tau)`` is the joint torque on top of that, ``command_impedance`` is
    evaluated every millisecond: tau = K clip(q_des - q) + D (dq_des - dq) + feedforward,
    with q_des clamped into the FR3's joint limits. What the motors get (command plus the
    robot's gravity model, libfranka's ``Model.gravity``) is saturated at
    ``torque_limits``, and the command is rate-limited to 1000 N m/s (libfranka's limit).

    Until the first command the robot's own controller holds the arm (we only read); the
    first command starts torque control. A stop brakes for ``brake_time`` and hands the arm
    back to the robot; :meth:`recover` restarts control holding the current pose. A lost
    connection stops everything (``StopReason.CONNECTION_LOST``); :meth:`recover`
    reconnects. ``time`` is seconds since the adapter connected, from the robot's clock,
    monotonic across reconnections.
    """

    def __init__(self, scene: Scene, *, config: FrankaConfig | None = None,
                 dynamics: pin.Model | None = None) -> None:
        if scene.dof != DOF:
            raise ValueError(f"a Franka has 7 joints, the scene {scene.robot_name!r} has "
                             f"{scene.dof}")
        self._franka = _import_pylibfranka()
        self.config = config or FrankaConfig()
        self._scene = scene
        self._kin_data = scene.pin_model.createData()
        self._ee_to_cup = cup_in_link(scene, EE_LINK).rotation
        self._dynamics = dynamics if dynamics is not None else fr3_dynamics_model()
        if self._dynamics.nv != DOF:
            raise ValueError(f"the dynamics model has {self._dynamics.nv} joints, need 7")
        self._observer = MomentumObserver(self._dynamics, gain=self.config.observer_gain)
        self._torque_limits = np.array(self.config.torque_limits)
        self._velocity_limits = np.array(self.config.velocity_limits)
        margin = self.config.joint_margin
        self._q_lower = np.maximum(np.array(FR3_Q_LOWER), scene.q_lower) + margin
        self._q_upper = np.minimum(np.array(FR3_Q_UPPER), scene.q_upper) - margin
        self._watchdog = Watchdog(self.config.watchdog_timeout)

        self._lock = threading.Lock()
        self._new_sample = threading.Condition(self._lock)
        self._samples = 0
        self._seen = 0
        self._state: ArmState | None = None
        self._command = _Command("hold")
        self._mode = _Mode.DISCONNECTED
        self._want_active = False
        self._stop_request: StopReason | None = None
        self._stopped: StopReason | None = None
        self._stop_detail = ""  # the fault's detail while stopped: the tripping sample's values
        self._faults: list[Fault] = []
        self._closing = False
        self._thread: threading.Thread | None = None
        self._robot = None
        self._model = None
        self._last_o_t_ee: np.ndarray | None = None
        self._q_ref: np.ndarray | None = None  # slew-limited impedance set-point (loop only)
        # The 1 kHz thread and the caller share the GIL: with Python's default 5 ms switch
        # interval the caller gets the GIL ~50 times a second (measured against franky-sim);
        # 0.5 ms lets both run every cycle. Process-wide; restored by close().
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, SWITCH_INTERVAL))
        # robot clock -> backend clock: t = robot_time - robot_t0 + time_base
        self._robot_t0: float | None = None
        self._time_base = 0.0
        self._connect()

    # ------------------------------------------------------------------ protocol

    @property
    def capabilities(self) -> ArmCapabilities:
        return ArmCapabilities(
            name="franka",
            dof=DOF,
            control_period=CONTROL_PERIOD,
            torque_limits=self._torque_limits.copy(),
            velocity_limits=self._velocity_limits.copy(),
            force_limit=self.config.force_limit,
            has_torque_control=True,
            has_impedance_control=True,
            has_native_external_torque=False,  # we use the observer, not tau_ext_hat
            watchdog_timeout=self.config.watchdog_timeout,
        )

    def read(self) -> ArmState:
        with self._lock:
            if self._state is None:
                raise RuntimeError("no state received from the Franka yet")
            # what the caller has seen: the next wait_for_next_cycle returns a newer state
            self._seen = self._samples
            return self._state

    def wait_for_next_cycle(self) -> ArmState:
        """The first state newer than the last one returned by ``read`` or this method
        (blocks up to 1 s)."""
        with self._new_sample:
            if self._mode is not _Mode.DISCONNECTED:
                self._new_sample.wait_for(
                    lambda: self._samples > self._seen or self._mode is _Mode.DISCONNECTED,
                    timeout=1.0,
                )
            self._seen = self._samples
            if self._state is None:
                raise RuntimeError("no state received from the Franka")
            return self._state

    def command_torque(self, tau: np.ndarray) -> None:
        tau = _checked(tau, "tau")
        self._set_command(_Command("torque", tau=tau))

    def command_impedance(self, command: ImpedanceCommand) -> None:
        for name in ("q_des", "dq_des", "stiffness", "damping", "feedforward"):
            _checked(getattr(command, name), f"command.{name}")
        if np.any(command.stiffness < 0) or np.any(command.damping < 0):
            raise ValueError("impedance stiffness and damping must be non-negative")
        self._set_command(_Command("impedance", impedance=command))

    def stop(self, reason: StopReason = StopReason.REQUESTED) -> None:
        with self._lock:
            if self._stopped is not None:
                return
            if self._mode in (_Mode.ACTIVE, _Mode.BRAKING):
                self._stop_request = reason  # the loop brakes, then hands back
            self._mark_stopped(reason, "stop requested" if reason is StopReason.REQUESTED
                               else "")  # fmt: skip
            self._want_active = False

    def recover(self) -> None:
        """Clear a stop and hold the current pose (reconnecting first if the link died).

        Raises ConnectionError when the robot cannot be reached; the arm then stays stopped.
        """
        with self._lock:
            mode = self._mode
        if mode is _Mode.DISCONNECTED:
            self._join_thread()
            self._connect()
        else:
            # wait until a brake in progress has handed the arm back to the robot
            deadline = time.monotonic() + self.config.brake_time + 1.0
            while time.monotonic() < deadline:
                with self._lock:
                    if self._mode is not _Mode.BRAKING:
                        break
                time.sleep(0.005)
        with self._lock:
            if self._mode is _Mode.DISCONNECTED:
                raise ConnectionError(f"the Franka at {self.config.robot_ip} is unreachable")
            self._stopped, self._stop_detail = None, ""
            self._stop_request = None
            if self._state is not None:
                self._state = dataclasses.replace(self._state, stopped=False, stop_reason=None,
                                                  stop_detail="")
            self._watchdog.reset()
            q = self._state.q.copy() if self._state is not None else np.zeros(DOF)
            self._command = _Command("hold", q_hold=np.clip(q, self._q_lower, self._q_upper))
            self._want_active = True

    def close(self) -> None:
        """Stop (braking first), hand the arm back to the robot and disconnect."""
        self.stop(StopReason.REQUESTED)
        deadline = time.monotonic() + self.config.brake_time + 1.0
        while time.monotonic() < deadline:
            with self._lock:
                if self._mode in (_Mode.IDLE, _Mode.DISCONNECTED):
                    break
            time.sleep(0.005)
        with self._lock:
            self._closing = True
        self._join_thread()
        with self._lock:
            self._mode = _Mode.DISCONNECTED
            self._robot = None
            self._new_sample.notify_all()
        sys.setswitchinterval(self._switch_interval)

    # ------------------------------------------------------------------ extras

    @property
    def faults(self) -> tuple[Fault, ...]:
        """Every stop so far (time, reason, the library's message), oldest first."""
        with self._lock:
            return tuple(self._faults)

    @property
    def connected(self) -> bool:
        with self._lock:
            return self._mode is not _Mode.DISCONNECTED

    def ee_pose_reported(self) -> tuple[ArmState, np.ndarray, np.ndarray]:
        """The newest state with the robot's own hand pose for it (libfranka's O_T_EE
        turned into the cup frame): (state, position (3,), rotation (3, 3)), to check
        that the scene's kinematics (``state.ee_position``) are the robot's."""
        with self._lock:
            if self._last_o_t_ee is None or self._state is None:
                raise RuntimeError("no state received from the Franka yet")
            o_t_ee, state = self._last_o_t_ee.copy(), self._state
        return state, o_t_ee[:3, 3], o_t_ee[:3, :3] @ self._ee_to_cup

    def __enter__(self) -> FrankaArm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ connection

    def _connect(self) -> None:
        franka = self._franka
        config = franka.RealtimeConfig.kEnforce if self.config.realtime \
            else franka.RealtimeConfig.kIgnore  # fmt: skip
        try:
            robot = franka.Robot(self.config.robot_ip, config)
            robot.set_collision_behavior(
                list(self.config.collision_torque), list(self.config.collision_torque),
                list(self.config.collision_force), list(self.config.collision_force),
            )  # fmt: skip
            model = robot.load_model()
            first = robot.read_once()
            if first.robot_mode == franka.RobotMode.Reflex:
                # a reflex (e.g. after a collision) latches until it is acknowledged
                robot.automatic_error_recovery()
                first = robot.read_once()
        except RuntimeError as error:  # NetworkException, CommandException, ...
            raise ConnectionError(
                f"cannot connect to the Franka at {self.config.robot_ip}: {error}"
            ) from error
        self._robot, self._model = robot, model
        self._last_o_t_ee = None
        robot_time = first.time.to_sec()
        with self._lock:
            if self._state is not None:  # reconnect: keep the clock monotonic
                self._time_base = self._state.time + CONTROL_PERIOD
            self._robot_t0 = robot_time
            self._mode = _Mode.IDLE
        self._observer.reset(np.array(first.q), np.array(first.dq))
        self._publish(first, self._time_of(first), np.zeros(DOF))
        self._thread = threading.Thread(target=self._run, name="franka-1kHz", daemon=True)
        self._thread.start()

    def _join_thread(self) -> None:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._thread = None

    # ------------------------------------------------------------------ the loop thread

    def _run(self) -> None:
        franka = self._franka
        detail, reason = "", StopReason.CONNECTION_LOST
        try:
            while True:
                with self._lock:
                    if self._closing:
                        return
                    start = self._want_active
                if start:
                    self._run_active()
                else:
                    state = self._robot.read_once()  # blocks until the next state
                    self._cycle(state, active=False)
        except franka.NetworkException as error:
            detail = f"connection lost: {error}"
        except franka.ControlException as error:  # a reflex or a rejected command
            reason, detail = StopReason.ERROR, f"control error: {error}"
        except RuntimeError as error:
            reason, detail = StopReason.ERROR, f"libfranka error: {error}"
        with self._lock:
            self._mode = _Mode.DISCONNECTED
            self._want_active = False
            self._robot = None
            self._mark_stopped(reason, detail)
            self._new_sample.notify_all()

    def _run_active(self) -> None:
        franka = self._franka
        control = self._robot.start_torque_control()
        with self._lock:
            self._mode = _Mode.ACTIVE
        sent = np.zeros(DOF)
        brake_until: float | None = None
        self._q_ref = None  # the set-point ramp starts where the arm is
        t_last: float | None = None
        while True:
            state, _ = control.readOnce()
            t, tau_state = self._cycle(state, active=True)
            dt = CONTROL_PERIOD if t_last is None else min(max(t - t_last, 0.0), 0.01)
            t_last = t
            with self._lock:
                closing = self._closing
                if self._stop_request is not None and brake_until is None:
                    brake_until = t + self.config.brake_time
                    self._mode = _Mode.BRAKING
                command = self._command
            dq = np.array(state.dq)
            braked = brake_until is not None and (
                t >= brake_until or float(np.max(np.abs(dq))) < 0.01
            )
            finished = braked or closing
            if brake_until is not None:
                target = -np.array(self.config.brake_damping) * dq
            else:
                target = self._torque(command, tau_state, dt)
            # rate limit: libfranka rejects torque steps above 1000 N m/s
            step = MAX_TORQUE_RATE * CONTROL_PERIOD
            sent = sent + np.clip(target - sent, -step, step)
            # the motors apply command + gravity: keep that sum within the limits
            state.O_ddP_O = list(GRAVITY)  # libfranka's model takes gravity from the state
            gravity = np.array(self._model.gravity(state))
            sent = np.clip(sent, -self._torque_limits - gravity, self._torque_limits - gravity)
            torques = franka.Torques(sent.tolist())
            if finished:
                torques = franka.Torques([0.0] * DOF)
                torques.motion_finished = True
            control.writeOnce(torques)
            if finished:
                with self._lock:
                    self._mode = _Mode.IDLE
                    self._stop_request = None
                    self._want_active = False
                return

    def _torque(self, command: _Command, q_dq: tuple, dt: float) -> np.ndarray:
        """Torque to send for ``command`` (without gravity: the robot adds it)."""
        q, dq = q_dq
        if command.kind == "torque":
            return command.tau
        if command.kind == "hold":
            q_des, dq_des = command.q_hold, np.zeros(DOF)
            stiffness = np.array(self.config.stiffness)
            damping = np.array(self.config.damping)
            feedforward = np.zeros(DOF)
        else:
            imp = command.impedance
            q_des, dq_des = imp.q_des, imp.dq_des
            stiffness, damping, feedforward = imp.stiffness, imp.damping, imp.feedforward
        q_des = np.clip(q_des, self._q_lower, self._q_upper)
        # Slew limit: a replanned reference that jumps becomes a ramp at setpoint_speed,
        # so a new plan can never drive a joint past its speed limit by itself.
        speed = self.config.setpoint_speed * self._velocity_limits
        if self._q_ref is None:
            self._q_ref = q.copy()
        self._q_ref = self._q_ref + np.clip(q_des - self._q_ref, -speed * dt, speed * dt)
        dq_ref = np.clip(dq_des, -speed, speed)
        bound = self.config.max_position_error
        error = np.clip(self._q_ref - q, -bound, bound)
        return stiffness * error + damping * (dq_ref - dq) + feedforward

    def _cycle(self, state: object, *, active: bool) -> tuple[float, tuple]:
        """Observer, pose, limits and watchdog for one state; publishes it."""
        q, dq = np.array(state.q), np.array(state.dq)
        tau_j = np.array(state.tau_J)
        t = self._time_of(state)
        with self._lock:
            dt = t - self._state.time if self._state is not None else CONTROL_PERIOD
        if dt <= 0.0:
            # the same state again (the first readOnce after start_torque_control repeats
            # the last read_once): nothing new to observe or publish
            return t, (q, dq)
        # After a stalled cycle (a loaded machine, franky-sim's real-time clock) dt is the
        # whole gap; the observer holds its estimate over a gap it cannot integrate
        # (MAX_GAIN_STEP) rather than trip the force limit on a diverging one.
        tau_ext = self._observer.update(q, dq, tau_j, max(dt, CONTROL_PERIOD))
        wrench = self._publish(state, t, tau_ext)
        if active:
            reason = None
            if np.any(np.abs(dq) > self._velocity_limits):
                reason = StopReason.VELOCITY_LIMIT
            elif float(np.linalg.norm(wrench[:3])) > self.config.force_limit:
                reason = StopReason.FORCE_LIMIT
            elif self._watchdog.check(t):
                reason = StopReason.WATCHDOG
            if reason is not None:
                with self._lock:
                    if self._stopped is None:
                        self._stop_request = reason
                        self._mark_stopped(reason, describe_limit(
                            reason, dq=dq, wrench=wrench, caps=self.capabilities))
        return t, (q, dq)

    def _publish(self, state: object, t: float, tau_ext: np.ndarray) -> np.ndarray:
        q = np.array(state.q)
        model, data = self._scene.pin_model, self._kin_data
        q_pin = to_pin_q(self._scene, q)
        pin.framesForwardKinematics(model, data, q_pin)
        placement = data.oMf[self._scene.hand_frame]
        jacobian = pin.computeFrameJacobian(
            model, data, q_pin, self._scene.hand_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        wrench = estimate_wrench(jacobian, tau_ext)
        with self._lock:
            self._last_o_t_ee = np.array(state.O_T_EE).reshape(4, 4, order="F")
            self._state = ArmState(
                time=t,
                q=q,
                dq=np.array(state.dq),
                tau_measured=np.array(state.tau_J),
                tau_ext=tau_ext,
                ee_position=placement.translation.copy(),
                ee_rotation=placement.rotation.copy(),
                ee_wrench=wrench,
                stopped=self._stopped is not None,
                stop_reason=self._stopped,
                stop_detail=self._stop_detail,
            )
            self._samples += 1
            self._new_sample.notify_all()
        return wrench

    def _time_of(self, state: object) -> float:
        return state.time.to_sec() - self._robot_t0 + self._time_base

    # ------------------------------------------------------------------ helpers

    def _set_command(self, command: _Command) -> None:
        with self._lock:
            if self._mode is _Mode.DISCONNECTED:
                return  # nothing to command; read() reports CONNECTION_LOST
            if self._stopped is not None:
                return  # stopped stays stopped until recover()
            self._command = command
            now = self._state.time if self._state is not None else 0.0
            self._watchdog.kick(now)
            self._want_active = True

    def _mark_stopped(self, reason: StopReason, detail: str) -> None:
        """Caller holds the lock."""
        if self._stopped is None or reason is StopReason.CONNECTION_LOST:
            # the state's account starts with the reason, as describe_limit's do
            self._stopped = reason
            self._stop_detail = (detail if not detail or detail.startswith(f"{reason}:")
                                 else f"{reason}: {detail}")
            now = self._state.time if self._state is not None else 0.0
            self._faults.append(Fault(time=now, reason=reason, detail=detail))
            if self._state is not None:
                self._state = dataclasses.replace(self._state, stopped=True, stop_reason=reason,
                                                  stop_detail=self._stop_detail)


def _checked(value: np.ndarray, name: str) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (DOF,):
        raise ValueError(f"{name} must have shape (7,), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values: {array}")
    return array


def _import_pylibfranka():
    try:
        import pylibfranka
    except ImportError as error:
        raise RuntimeError(
            "the Franka backend needs pylibfranka: pip install 'phri-study[franka]'"
        ) from error
    return pylibfranka


def move_to(arm: ArmBackend, q_goal: np.ndarray, *, stiffness: np.ndarray,
            damping: np.ndarray, max_speed: float = 0.3, tolerance: float = 0.02,
            settle_time: float = 2.0) -> ArmState:
    """Drive ``arm`` to ``q_goal`` (dof,) rad along a minimum-jerk joint path; blocks.

    For a real arm before a trial (a simulation can simply reset). The path
    q(s) = q0 + (10 s^3 - 15 s^4 + 6 s^5) (q_goal - q0) peaks at 1.875 |dq| / T, so
    T = 1.875 max|q_goal - q0| / max_speed (at least 0.5 s); impedance set-points follow
    it on the arm's clock, then hold q_goal until every joint is within ``tolerance`` rad
    (or ``settle_time`` s passed). Raises RuntimeError if the arm stops on the way.
    """
    state = arm.read()
    q_goal = np.asarray(q_goal, dtype=float)
    if q_goal.shape != state.q.shape:
        raise ValueError(f"q_goal must have shape {state.q.shape}, got {q_goal.shape}")
    if not max_speed > 0:
        raise ValueError(f"max_speed must be positive, got {max_speed}")
    q0 = state.q.copy()
    delta = q_goal - q0
    duration = max(1.875 * float(np.max(np.abs(delta))) / max_speed, 0.5)
    t0 = state.time
    zero = np.zeros_like(q0)
    while True:
        if state.stopped:
            raise RuntimeError(f"the arm stopped while moving ({state.stop_reason})")
        s = min(max((state.time - t0) / duration, 0.0), 1.0)
        shape = s**3 * (10 - 15 * s + 6 * s**2)
        speed = 30 * s**2 * (1 - s) ** 2 / duration
        arm.command_impedance(ImpedanceCommand(
            q_des=q0 + shape * delta, dq_des=speed * delta, stiffness=stiffness,
            damping=damping, feedforward=zero,
        ))  # fmt: skip
        state = arm.wait_for_next_cycle()
        if s >= 1.0 and (np.all(np.abs(state.q - q_goal) < tolerance)
                         or state.time - t0 > duration + settle_time):
            return state


def prepare_for_trial(arm: FrankaArm, start: np.ndarray, *, max_speed: float = 0.3,
                      tolerance: float = 0.02) -> ArmState:
    """Before each trial on the real arm: clear the previous trial's stop (reconnecting if
    the link had dropped) and move to ``start`` (dof,) slowly with the hold gains.
    Raises ConnectionError if the robot is unreachable, RuntimeError if it stops."""
    if arm.read().stopped:
        arm.recover()
    return move_to(arm, start, stiffness=np.array(arm.config.stiffness),
                   damping=np.array(arm.config.damping), max_speed=max_speed,
                   tolerance=tolerance)
