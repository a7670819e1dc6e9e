"""One headless trial: 1 kHz tracking of the current plan, and at about 10 Hz, while the
person pushes, deform -> learn -> replan (paper Eq. 3, 7-10), everything reported to a sink.

``run_trial`` gets every part (arm, human, learner, planner, sink) as an argument and never
chooses one; ``study.assembly`` builds them from the protocol.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from study.arms.base import ArmBackend, ArmCapabilities, ArmState, StopReason, describe_limit
from study.arms.control import PlanTracker, TrackingGains
from study.humans.base import Human
from study.recording.format import STATUS_ABORTED, STATUS_COMPLETE
from study.recording.sink import TrialSink
from study.robot.interaction import (
    Correction,
    InteractionConfig,
    correction_from_torque,
    threshold_torque,
    threshold_torque_counted,
)
from study.robot.learners import Learner, LearnerConfig
from study.robot.types import Plan, Planner, Trajectory, WeightUpdate

if TYPE_CHECKING:
    from study.design import TaskDesign


@runtime_checkable
class PushableArm(Protocol):
    """A simulated arm that a simulated person can push (``MuJoCoArm``)."""

    def apply_hand_wrench(self, wrench: np.ndarray) -> None: ...


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial apart from the parts that run it.

    task: the task (name, theta0, theta_star in learned-feature order); strategy: the
    learner's name (recorded; the learner itself is passed to ``run_trial``); seed: the
    trial's seed (recorded; draws happen in the parts built from it); control_rate (Hz)
    must match the arm's control period; recording_rate (Hz): joint states and interaction
    samples to the sink; update_rate (Hz): how often a push above threshold may trigger
    deform -> learn -> replan; interaction:
    thresholds, admittance gain, window; learner_config: the learner's configuration
    (recorded for provenance); gains: tracking impedance (None: the backend's robot
    defaults); horizon: s of the plan; settle_time: s allowed after the horizon to reach
    the goal; goal_tolerance: rad per joint; concurrent_learning: learn
    and replan in a worker thread while control continues (hardware); False runs them
    between two control cycles, which in simulation costs no simulated time.
    """

    task: TaskDesign
    strategy: str
    seed: int
    interaction: InteractionConfig
    learner_config: LearnerConfig
    control_rate: float
    recording_rate: float
    update_rate: float
    horizon: float
    settle_time: float
    goal_tolerance: float
    gains: TrackingGains | None = None
    concurrent_learning: bool = False

    def __post_init__(self) -> None:
        for name in ("control_rate", "recording_rate", "update_rate", "horizon"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"TrialSpec.{name} must be > 0, got {value}")
        if self.recording_rate > self.control_rate or self.update_rate > self.control_rate:
            raise ValueError("TrialSpec.recording_rate and update_rate cannot exceed "
                             f"control_rate {self.control_rate} Hz")
        if self.settle_time < 0 or self.goal_tolerance <= 0:
            raise ValueError("TrialSpec.settle_time must be >= 0 and goal_tolerance > 0")
        theta0 = np.asarray(self.task.theta0, dtype=float)
        if theta0.shape != (self.learner_config.n_features,):
            raise ValueError(f"task {self.task.name!r} has {theta0.shape[0]} weights but the "
                             f"learner learns {self.learner_config.feature_names}")


@dataclass(frozen=True)
class TrialResult:
    """How a trial went.

    status: "complete" or "aborted"; stop_reason: the arm's, if a safety limit or the
    watchdog stopped it; duration: s; theta_final: (F,); updates: every WeightUpdate;
    n_corrections: pushes turned into corrections; interaction_time_s: recording samples
    with any joint above threshold x recording period; peak_force_n: largest estimated hand
    force (N, 1 kHz); executed: the executed joint trajectory at the recording rate;
    final_plan, ideal_plan: plans for theta_final and theta*; phi_*: (F,) their features
    and the executed trajectory's, resampled on the planner's waypoint times.
    """

    status: str
    stop_reason: StopReason | None
    duration: float
    theta_final: np.ndarray
    updates: tuple[WeightUpdate, ...]
    n_corrections: int
    interaction_time_s: float
    peak_force_n: float
    executed: Trajectory
    final_plan: Plan
    ideal_plan: Plan
    phi_executed: np.ndarray
    phi_final_plan: np.ndarray
    phi_ideal: np.ndarray
    control_steps: int
    events: tuple[tuple[float, str, str], ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class _Learned:
    correction: Correction
    update: WeightUpdate
    plan: Plan


def _learning_step(correction: Correction, plan: Plan, theta: np.ndarray, learner: Learner,
                   planner: Planner,
                   features: Callable[[Trajectory], np.ndarray]) -> _Learned:
    """Eq. 7 or 9-10 from one correction, then a full replan warm-started from ``plan``."""
    delta_phi = features(correction.corrected) - features(plan.trajectory)
    update = learner.update(theta, delta_phi, time=correction.time,
                            jacobian=lambda: planner.feature_jacobian(plan))
    new_plan = planner.plan(update.theta_after, warm_start=plan.trajectory)
    return _Learned(correction, update, new_plan)


class _InlineWorker:
    """Learns and replans at once, between two control cycles."""

    def __init__(self, step: Callable[..., _Learned]) -> None:
        self._step = step
        self._done: _Learned | None = None

    @property
    def busy(self) -> bool:
        return False

    @property
    def pending(self) -> bool:
        """A finished step waits for ``poll``."""
        return self._done is not None

    def submit(self, *args: Any) -> bool:
        self._done = self._step(*args)
        return True

    def poll(self) -> _Learned | None:
        done, self._done = self._done, None
        return done

    def close(self) -> None:
        pass


class _ThreadWorker:
    """Learns and replans in one worker thread while the control loop keeps running; a
    push sample that arrives while it is busy is dropped (the next one will be taken)."""

    def __init__(self, step: Callable[..., _Learned]) -> None:
        self._step = step
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._done: _Learned | None = None
        self._error: BaseException | None = None

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def pending(self) -> bool:
        """A step runs or waits for ``poll``."""
        return self.busy or self._done is not None or self._error is not None

    def submit(self, *args: Any) -> bool:
        if self.busy:
            return False

        def work() -> None:
            try:
                result = self._step(*args)
            except BaseException as error:  # re-raised in the control thread by poll()
                with self._lock:
                    self._error = error
                return
            with self._lock:
                self._done = result

        self._thread = threading.Thread(target=work, name="phri-learn", daemon=True)
        self._thread.start()
        return True

    def poll(self) -> _Learned | None:
        with self._lock:
            if self._error is not None:
                error, self._error = self._error, None
                raise error
            done, self._done = self._done, None
        return done

    def close(self) -> None:
        if self._thread is not None:
            self._thread.join()


def default_features(planner: Planner) -> Callable[[Trajectory], np.ndarray]:
    """Phi of a trajectory in the planner's learned-feature order, from the planner's
    ``feature_set`` (``ArmPlanner``)."""
    feature_set = getattr(planner, "feature_set", None)
    if feature_set is None:
        raise ValueError("the planner has no feature_set; pass features= to run_trial")
    return lambda trajectory: feature_set.evaluate(trajectory.waypoints)


def executed_on_plan_times(times: np.ndarray, q: np.ndarray,
                           plan_times: np.ndarray) -> Trajectory:
    """The executed joint samples (S,), (S, dof) resampled at the plan's waypoint times (held
    at the last sample if the trial ended early), so its features compare with a plan's."""
    columns = [np.interp(plan_times, times, q[:, j]) for j in range(q.shape[1])]
    return Trajectory(waypoints=np.stack(columns, axis=1), times=plan_times)


def run_trial(spec: TrialSpec, *, arm: ArmBackend, human: Human, learner: Learner,
              planner: Planner, sink: TrialSink,
              should_abort: Callable[[], bool] | None = None,
              features: Callable[[Trajectory], np.ndarray] | None = None,
              ideal_plan: Plan | None = None,
              initial_plan: Plan | None = None) -> TrialResult:
    """Run one trial from the arm's current state to the goal (or an abort / safety stop).

    Per control cycle: the human acts (a simulated person's wrench is applied to a
    ``PushableArm``), the arm gets the impedance set-point of the current plan at the trial
    time, and one cycle passes. Every 1/recording_rate s the joint state and the
    interaction (estimated hand wrench, tau_ext, thresholded tau_ext) go to the sink; every
    1/update_rate s a thresholded torque that is not zero becomes a correction, a learning
    step and a full replan from the original start, tracked from that moment. A safety stop
    records the sample that tripped it and the limit's name and value. At the end the sink
    gets the features of the executed trajectory, of the plan for the final theta and of the
    ideal plan for theta*. ``should_abort`` is polled at the update rate.
    features: Phi of a trajectory (default the planner's ``feature_set``); ideal_plan: the
    planner's plan for theta* if the caller has it already (it is planned otherwise);
    initial_plan: the plan for theta0, made ahead (on hardware, before the move to the start:
    then no planning time falls between that move and the first command, which a short
    watchdog would punish); planned here otherwise.
    """
    loop = _TrialLoop(spec, arm=arm, human=human, learner=learner, planner=planner,
                      sink=sink, should_abort=should_abort,
                      features=default_features(planner) if features is None else features,
                      initial_plan=initial_plan)
    try:
        loop.run()
    except BaseException as error:
        _stop_on_error(loop, error)
        raise
    finally:
        loop.worker.close()
        if loop.pushable:
            arm.apply_hand_wrench(np.zeros(6))
    return loop.finish(ideal_plan)


def _stop_on_error(loop: _TrialLoop, error: BaseException) -> None:
    """Ctrl-C, SIGTERM (raised as an interrupt) or an error mid-trial: the arm is stopped
    at once, not left holding its last command until it is closed, and the recording says
    so before the error ends it as aborted."""
    with contextlib.suppress(Exception):  # the original error is the one to report
        loop.arm.stop(StopReason.REQUESTED)
        loop.event(loop.t, "arm_stopped", f"{type(error).__name__}: {error}")


def _check_parts(spec: TrialSpec, caps: Any, initial_plan: Plan | None,
                 theta: np.ndarray) -> None:
    if abs(caps.control_period * spec.control_rate - 1.0) > 1e-6:
        raise ValueError(f"the arm {caps.name} runs at {1 / caps.control_period:g} Hz, the "
                         f"trial spec at {spec.control_rate:g} Hz")
    if spec.interaction.thresholds.shape != (caps.dof,):
        raise ValueError(f"{spec.interaction.thresholds.size} torque thresholds for an arm "
                         f"with {caps.dof} joints")
    if initial_plan is not None and not np.allclose(initial_plan.theta, theta):
        raise ValueError(f"initial_plan is for theta {initial_plan.theta}, the task's theta0 "
                         f"is {theta}")


def limit_detail(state: ArmState, caps: ArmCapabilities) -> str:
    """The limit a stopped arm's state tripped, with the measured and the limit value:
    the backend's own account when it gives one (it saw the sample that tripped), else
    computed from this state (:func:`study.arms.base.describe_limit`)."""
    if state.stop_detail:
        return state.stop_detail
    return describe_limit(state.stop_reason, dq=state.dq, wrench=state.ee_wrench, caps=caps)


class _TrialLoop:
    """The state of one running trial; ``run`` walks the control cycles, ``finish`` ends
    the trial and reports its features. Split from ``run_trial`` only to keep each step
    readable: one object per trial, nothing shared."""

    def __init__(self, spec: TrialSpec, *, arm: ArmBackend, human: Human, learner: Learner,
                 planner: Planner, sink: TrialSink, should_abort: Callable[[], bool] | None,
                 features: Callable[[Trajectory], np.ndarray],
                 initial_plan: Plan | None) -> None:
        self.spec, self.arm, self.human, self.planner, self.sink = (spec, arm, human, planner,
                                                                    sink)
        self.should_abort, self.features = should_abort, features
        self.caps = caps = arm.capabilities
        self.theta = np.asarray(spec.task.theta0, dtype=float).copy()
        _check_parts(spec, caps, initial_plan, self.theta)
        self.gains = spec.gains if spec.gains is not None else TrackingGains.for_robot(
            caps.name.removeprefix("mujoco-"), caps.dof, caps.torque_limits)
        self.pushable = isinstance(arm, PushableArm)
        self.record_every = max(1, round(spec.control_rate / spec.recording_rate))
        self.thresholds = spec.interaction.thresholds
        self.update_every = max(1, round(spec.control_rate / spec.update_rate))
        self.state = arm.read()
        self.t0 = self.state.time
        self.plan = planner.plan(self.theta) if initial_plan is None else initial_plan
        self.tracker = PlanTracker(self.plan.trajectory, self.gains)
        self.goal = self.plan.trajectory.waypoints[-1]
        step = _ThreadWorker if spec.concurrent_learning else _InlineWorker
        self.worker = step(lambda c, p, th: _learning_step(c, p, th, learner, planner,
                                                           features))
        self.executed_t: list[float] = [0.0]
        self.executed_q: list[np.ndarray] = [self.state.q.copy()]
        self.updates: list[WeightUpdate] = []
        self.events: list[tuple[float, str, str]] = []
        self.n_corrections = 0
        self.interaction_samples = 0
        self.peak_force_sq = 0.0
        self.status, self.stop_reason = STATUS_COMPLETE, None
        self.k, self.t = 0, 0.0

    def event(self, time: float, kind: str, detail: str = "") -> None:
        self.events.append((time, kind, detail))
        self.sink.event(time, kind, detail)

    def run(self) -> None:
        """Every control cycle until the goal is reached after the horizon, an abort, a
        safety stop, or the end of the settling time."""
        spec, sink = self.spec, self.sink
        sink.event(0.0, "start", f"task={spec.task.name} strategy={spec.strategy} "
                   f"seed={spec.seed}")
        sink.theta(0.0, self.theta)
        sink.plan(0.0, self.plan.trajectory, self.theta)
        max_steps = round((spec.horizon + spec.settle_time) * spec.control_rate)
        horizon_steps = round(spec.horizon * spec.control_rate)
        last_wrench: np.ndarray | None = None
        batched = self._can_batch()
        while self.k < max_steps:
            wrench = self.human.act(self.t, self.state, self.tracker.trajectory)
            if wrench is not None and wrench is not last_wrench:
                if not self.pushable:
                    raise ValueError(f"the simulated human pushes but the arm "
                                     f"{self.caps.name} cannot be pushed (no "
                                     "apply_hand_wrench)")
                self.arm.apply_hand_wrench(wrench)
                last_wrench = wrench
            if batched:
                state = self.state = self._batch(max_steps, horizon_steps)
            else:
                self.arm.command_impedance(self.tracker.command(self.t))
                state = self.state = self.arm.wait_for_next_cycle()
                self.k += 1
                self._note_force(state)
            self.t = state.time - self.t0
            if state.stopped:
                self._safety_stop(state)
                return
            self._apply_learned()
            if not self._sample(state):
                return
            if self.k >= horizon_steps and np.all(np.abs(state.q - self.goal)
                                                  < spec.goal_tolerance):
                return
        self.event(self.t, "goal_not_reached", f"after {spec.settle_time} s of settling")

    def _can_batch(self) -> bool:
        """Whether the cycles between two moments the loop must act (a recording or
        learning sample, the person's next decision, a learned step to apply) can run in
        one call of the arm: a simulated arm that tracks a ``PlanTracker`` itself
        (``MuJoCoArm.track_cycles``), a person who says when they decide next, and learning
        between cycles. Each batched cycle is the cycle this loop would run."""
        return (callable(getattr(type(self.arm), "track_cycles", None))
                and getattr(self.human, "next_decision", None) is not None
                and not self.spec.concurrent_learning)

    def _batch(self, max_steps: int, horizon_steps: int) -> ArmState:
        """The cycles up to the next moment the loop must act, in one call of the arm."""
        k = self.k
        cycles = 1 if self.worker.pending else min(
            self.record_every - k % self.record_every,
            self.update_every - k % self.update_every, max_steps - k)
        done = self.arm.track_cycles(self.tracker, cycles=cycles, clock_offset=self.t0,
                                     stop_time=self.human.next_decision,
                                     goal_from=horizon_steps - k, goal=self.goal,
                                     goal_tolerance=self.spec.goal_tolerance)
        self.k = k + done.cycles
        if done.peak_force_sq > self.peak_force_sq:
            self.peak_force_sq = done.peak_force_sq
        return done.state

    def _note_force(self, state: ArmState) -> None:
        fx, fy, fz, _, _, _ = state.ee_wrench.tolist()  # cheaper than numpy at (3,)
        force_sq = fx * fx + fy * fy + fz * fz
        if force_sq > self.peak_force_sq:
            self.peak_force_sq = force_sq

    def _safety_stop(self, state: ArmState) -> None:
        """The sample that tripped a limit is recorded, then the limit and its value."""
        self.status, self.stop_reason = STATUS_ABORTED, state.stop_reason
        self._record(state, threshold_torque(state.tau_ext, self.spec.interaction.thresholds))
        self.event(self.t, "safety_stop", limit_detail(state, self.caps))

    def _apply_learned(self) -> None:
        learned = self.worker.poll()
        if learned is None:
            return
        self.theta = learned.update.theta_after
        self.plan = learned.plan
        self.tracker.retarget(self.plan.trajectory, self.t)
        self.goal = self.plan.trajectory.waypoints[-1]
        self.sink.update(self.t, learned.update)
        self.sink.theta(self.t, self.theta)
        self.sink.plan(self.t, self.plan.trajectory, self.theta)
        self.updates.append(learned.update)

    def _record(self, state: ArmState, tau_thresholded: np.ndarray,
                pushed: bool | None = None) -> bool:
        """Send the sample to the sink and keep q; True when any joint is above threshold
        (``pushed``, if the caller counted already)."""
        self.sink.joint_state(self.t, state.q, state.dq, state.tau_measured)
        self.sink.interaction(self.t, state.ee_wrench, state.tau_ext, tau_thresholded)
        self.executed_t.append(self.t)
        self.executed_q.append(state.q.copy())
        if pushed is None:
            pushed = np.count_nonzero(tau_thresholded) != 0
        self.interaction_samples += pushed
        return pushed

    def _sample(self, state: ArmState) -> bool:
        """Record at the recording rate; at the update rate, poll for an abort and turn a
        push above threshold into a correction. False when the trial was aborted."""
        recording = self.k % self.record_every == 0
        learning = self.k % self.update_every == 0
        if not (recording or learning):
            return True
        tau_thresholded, above = threshold_torque_counted(state.tau_ext, self.thresholds)
        pushed = above > 0
        if recording:
            self._record(state, tau_thresholded, pushed)
        if learning:
            if self.should_abort is not None and self.should_abort():
                self.status = STATUS_ABORTED
                self.event(self.t, "abort", "requested by the experimenter")
                # at once: the arm must not hold its last command while the trial is wound
                # up (the final plans take a while; on hardware the person is still there)
                self.arm.stop(StopReason.REQUESTED)
                return False
            if not self.worker.busy and pushed:
                correction = correction_from_torque(self.plan.trajectory, self.t,
                                                    tau_thresholded, self.spec.interaction)
                if correction is not None:
                    self.n_corrections += 1
                    self.sink.correction(self.t, correction.index, correction.delta_q,
                                         correction.corrected)
                    self.worker.submit(correction, self.plan, self.theta)
        return True

    def finish(self, ideal_plan: Plan | None) -> TrialResult:
        """Stop the arm, take a step that finished after the last cycle, and report the
        features of the executed trajectory, the final plan and the ideal plan."""
        t, theta, plan = self.t, self.theta, self.plan
        learned = self.worker.poll() if self.status == STATUS_COMPLETE else None
        if learned is not None:  # a concurrent step that finished after the last cycle
            theta = learned.update.theta_after
            self.sink.update(t, learned.update)
            self.sink.theta(t, theta)
            self.updates.append(learned.update)
        if self.status == STATUS_COMPLETE:
            self.arm.stop(StopReason.REQUESTED)
        executed = executed_on_plan_times(np.array(self.executed_t),
                                          np.array(self.executed_q), plan.trajectory.times)
        # the plan being tracked is already the optimum for the final theta when it converged
        final_plan = plan if plan.converged and np.array_equal(plan.theta, theta) else (
            self.planner.plan(theta, warm_start=plan.trajectory))
        theta_star = np.asarray(self.spec.task.theta_star, dtype=float)
        if ideal_plan is None or not np.array_equal(ideal_plan.theta, theta_star):
            ideal_plan = self.planner.plan(theta_star, warm_start=final_plan.trajectory)
        phi_executed = self.features(executed)
        self.sink.trial_end(t, status=self.status, phi_executed=phi_executed,
                            phi_final_plan=final_plan.features, phi_ideal=ideal_plan.features)
        return TrialResult(
            status=self.status, stop_reason=self.stop_reason, duration=t,
            theta_final=np.array(theta), updates=tuple(self.updates),
            n_corrections=self.n_corrections,
            interaction_time_s=self.interaction_samples * self.record_every
            * (1.0 / self.spec.control_rate),
            peak_force_n=math.sqrt(self.peak_force_sq), executed=executed,
            final_plan=final_plan, ideal_plan=ideal_plan, phi_executed=phi_executed,
            phi_final_plan=final_plan.features, phi_ideal=ideal_plan.features,
            control_steps=self.k, events=tuple(self.events))
