"""One participant's session: walks the precomputed trial plan (familiarisation, then per
condition the instructions, the trials and the questionnaire), recording every attempt.

The arm, person, learner, planner and recorder come from ``SessionBackends`` (the runner
never chooses them). Every random draw is seeded from (protocol seed, participant, trial).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.conditions import Condition
from study.design import StudyDesign, TaskDesign
from study.questionnaire.administer import Respondent, experience_from_summaries
from study.recording.format import TrialInfo
from study.recording.sessions import Session, SessionStore
from study.recording.sink import TeeSink, TrialSink
from study.robot.types import WeightUpdate
from study.schedule import TrialSlot, trial_plan

QUESTIONNAIRE_STREAM = 10_000  # seed stream for questionnaire answers (above trial indices)


# ----------------------------------------------------------------- seeds
def trial_seed(entropy: tuple[int, ...], participant_index: int, trial_index: int,
               attempt: int = 1) -> int:
    """The seed of one trial attempt: numpy SeedSequence over (entropy..., participant,
    trial[, attempt]); a repeated attempt gets fresh draws, the first is the canonical one."""
    key = [*entropy, participant_index, trial_index] + ([attempt] if attempt > 1 else [])
    return int(np.random.SeedSequence(key).generate_state(1, np.uint64)[0])


def respondent_rng(entropy: tuple[int, ...], participant_index: int) -> np.random.Generator:
    """Draws a simulated respondent's traits (separate from the arm-side person's)."""
    return np.random.default_rng(np.random.SeedSequence(
        [*entropy, participant_index, QUESTIONNAIRE_STREAM]))


def participant_seed_sequence(entropy: tuple[int, ...], participant_index: int
                              ) -> np.random.SeedSequence:
    """Seeds what belongs to the person, not a trial (a simulated participant's traits):
    the same on every trial and after a resume."""
    return np.random.SeedSequence([*entropy, participant_index])


# ----------------------------------------------------------------- what the backends see
@dataclass(frozen=True)
class TrialContext:
    """Everything a backend factory may need to build its part for one trial attempt."""

    design: StudyDesign
    participant_id: str
    participant_index: int
    entropy: tuple[int, ...]
    slot: TrialSlot
    attempt: int
    seed: int

    @property
    def condition(self) -> Condition:
        return self.slot.condition

    @property
    def task(self) -> TaskDesign:
        return self.design.tasks[self.slot.condition.task]

    def rng(self) -> np.random.Generator:
        """A fresh Generator for this trial attempt (same seed, same draws)."""
        return np.random.default_rng(self.seed)

    def participant_rng(self) -> np.random.Generator:
        """A fresh Generator for the person's traits (the same for all their trials)."""
        return np.random.default_rng(participant_seed_sequence(self.entropy,
                                                               self.participant_index))


RecorderFactory = Callable[[Path, TrialInfo], AbstractContextManager[Any]]


@dataclass(frozen=True)
class SessionBackends:
    """The parts a session runs with, as factories called once per trial attempt.

    run_trial(ctx, sink, should_abort) runs one trial, reporting to ``sink`` (at least
    ``update`` and ``trial_end``) and polling ``should_abort``; make_recorder(path, info)
    returns the trial's recording sink as a context manager (``McapRecorder``);
    joint_names: (dof,) names written into every recording.
    """

    run_trial: Callable[[TrialContext, TrialSink, Callable[[], bool]], object]
    make_recorder: RecorderFactory
    joint_names: tuple[str, ...]
    sample_period: float


@dataclass
class OutcomeTap:
    """A sink that keeps a trial's summary for the manifest, the console and the simulated
    questionnaire: theta_final, DotFinal, the number of updates and of updates that moved a
    weight away from theta* (per feature, like CupAway / TableAway but per update), the
    peak hand force (the sample that tripped a limit included) and the safety stops."""

    theta0: np.ndarray
    theta_star: np.ndarray
    feature_names: tuple[str, ...]
    theta_final: np.ndarray = field(init=False)
    updates: int = 0
    updates_away: int = 0
    away: np.ndarray = field(init=False)
    status: str | None = None
    duration: float = 0.0
    peak_force: float = 0.0
    safety_stops: int = 0

    def __post_init__(self) -> None:
        self.theta_final = np.array(self.theta0, dtype=float)
        self.away = np.zeros(len(self.feature_names), dtype=int)

    def joint_state(self, t, q, dq, tau) -> None:
        self.duration = max(self.duration, t)

    def interaction(self, t, wrench, tau_ext, tau_thresholded) -> None:
        self.peak_force = max(self.peak_force, float(np.linalg.norm(np.asarray(wrench)[:3])))

    def theta(self, t, theta) -> None:
        self.theta_final = np.array(theta, dtype=float)

    def plan(self, t, trajectory, theta) -> None:
        pass

    def correction(self, t, index, delta_q, corrected) -> None:
        pass

    def update(self, t: float, update: WeightUpdate) -> None:
        self.updates += 1
        before = np.abs(update.theta_before - self.theta_star)
        after = np.abs(update.theta_after - self.theta_star)
        moved_away = after > before + 1e-12
        self.away += moved_away
        self.updates_away += bool(np.any(moved_away))
        self.theta_final = np.array(update.theta_after, dtype=float)

    def event(self, t, kind, detail="") -> None:
        self.safety_stops += kind == "safety_stop"

    def trial_end(self, t, *, status, phi_executed, phi_final_plan, phi_ideal) -> None:
        self.status = status
        self.duration = max(self.duration, t)

    def summary(self) -> dict[str, object]:
        return {
            "status": self.status or "aborted",
            "theta_final": dict(zip(self.feature_names, map(float, self.theta_final),
                                    strict=True)),
            "dot_final": float(self.theta_final @ self.theta_star),
            "dot_ideal": float(self.theta_star @ self.theta_star),
            "updates": int(self.updates),
            "updates_away": int(self.updates_away),
            "away": dict(zip(self.feature_names, map(int, self.away), strict=True)),
            "duration_s": float(self.duration),
            "peak_force_n": float(self.peak_force),
            "safety_stops": int(self.safety_stops),
        }


# ----------------------------------------------------------------- the session walk
class SessionStopped(RuntimeError):
    """The session cannot continue now (too many aborted attempts); resume later."""


@dataclass(frozen=True)
class SessionOutcome:
    participant_id: str
    complete: bool
    trials_run: int
    folder: Path


def run_session(
    design: StudyDesign,
    session: Session,
    *,
    backends: SessionBackends,
    respondent: Respondent,
    console: Any = None,
    store: SessionStore | None = None,
    max_attempts: int = 3,
    on_trial_done: Callable[[TrialSlot, Mapping[str, object]], None] | None = None,
) -> SessionOutcome:
    """Run (or resume) ``session`` to the end.

    Recovers attempts left 'running' by a crash, skips what the manifest says is done,
    shows each condition's instructions, repeats aborted trials (at most ``max_attempts``
    attempts of one trial in this run, then ``SessionStopped``), gives the questionnaire
    after each condition, and marks the session complete (also in ``store``'s
    participants.tsv). Holds the participant's lock throughout (``Session.locked``): a
    second process gets ``ParticipantBusy`` before anything is recovered or run.
    """
    from study.console import QuietConsole

    console = console if console is not None else QuietConsole()
    with session.locked():  # one process per participant (ParticipantBusy otherwise)
        return _walk_session(design, session, backends=backends, respondent=respondent,
                             console=console, store=store, max_attempts=max_attempts,
                             on_trial_done=on_trial_done)


def _walk_session(design: StudyDesign, session: Session, *, backends: SessionBackends,
                  respondent: Respondent, console: Any, store: SessionStore | None,
                  max_attempts: int, on_trial_done) -> SessionOutcome:
    session.check_protocol(design)
    for note in session.recover_torn_attempts():
        console.message(f"recovered: {note}")
    plan = trial_plan(design, session.participant_index)
    done = sum(session.trial_done(slot.index) for slot in plan)
    console.start_session(session.participant_id, total_trials=len(plan), done_trials=done)
    runs = 0
    try:
        fam = [slot for slot in plan if slot.kind == "familiarisation"]
        if fam and not all(session.trial_done(s.index) for s in fam):
            console.show_instructions("Familiarisation", design.instructions.for_condition(
                fam[0].condition))
        for slot in fam:
            runs += _run_until_done(design, session, slot, backends, console, max_attempts,
                                    on_trial_done)
        positions = sorted({slot.position for slot in plan if slot.kind == "experimental"})
        for position in positions:
            slots = [s for s in plan if s.position == position and s.kind == "experimental"]
            condition = slots[0].condition
            entry = session.condition_entry(position)
            trials_left = not all(session.trial_done(s.index) for s in slots)
            if trials_left:
                console.show_instructions(f"Condition {position}: {condition}",
                                          design.instructions.for_condition(condition))
                session.mark_instructions_shown(position)
            for slot in slots:
                runs += _run_until_done(design, session, slot, backends, console,
                                        max_attempts, on_trial_done)
            if entry["questionnaire"] != "answered":
                _give_questionnaire(design, session, condition, position, slots, respondent)
        session.mark_complete()
        if store is not None:
            store.set_status(session.participant_id, "complete")
    finally:
        console.close()
    return SessionOutcome(participant_id=session.participant_id, complete=session.complete,
                          trials_run=runs, folder=session.folder)


def _run_until_done(design: StudyDesign, session: Session, slot: TrialSlot,
                    backends: SessionBackends, console: Any, max_attempts: int,
                    on_trial_done) -> int:
    runs = 0
    while not session.trial_done(slot.index):
        if runs >= max_attempts:
            raise SessionStopped(
                f"trial {slot.index} ({slot.condition}, repetition {slot.k}) was attempted "
                f"{runs} times in a row without completing; check the setup, then "
                f"`phri session resume {session.participant_id}` (the limit is per run)")
        _run_attempt(design, session, slot, backends, console, on_trial_done)
        runs += 1
    return runs


def _run_attempt(design: StudyDesign, session: Session, slot: TrialSlot,
                 backends: SessionBackends, console: Any, on_trial_done) -> None:
    seed = trial_seed(session.entropy, session.participant_index, slot.index,
                      session.next_attempt(slot.index))
    attempt, path = session.start_attempt(slot, seed=seed)
    tap: OutcomeTap | None = None
    status = "aborted"
    try:  # from the moment the manifest says "running": an interrupt anywhere is recorded
        ctx = TrialContext(design=design, participant_id=session.participant_id,
                           participant_index=session.participant_index,
                           entropy=session.entropy, slot=slot, attempt=attempt, seed=seed)
        task = ctx.task
        info = TrialInfo(
            participant=session.participant_id, task=slot.condition.task,
            strategy=slot.condition.strategy, trial=slot.index, seed=seed,
            protocol_sha256=design.sha256, feature_names=design.learned_features,
            joint_names=backends.joint_names, theta0=task.theta0, theta_star=task.theta_star,
            sample_period=backends.sample_period,
            condition=slot.condition.name, familiarisation=slot.kind == "familiarisation",
            extra={"attempt": str(attempt), "position": str(slot.position), "k": str(slot.k),
                   "protocol": design.name},
        )
        tap = OutcomeTap(theta0=task.theta0, theta_star=task.theta_star,
                         feature_names=design.learned_features)
        label = f"{slot.index:02d} {slot.condition} #{slot.k} (attempt {attempt})"
        console.begin_trial(label, feature_names=design.learned_features, theta0=task.theta0)
        with backends.make_recorder(path, info) as recorder:
            sink = TeeSink(recorder, tap, console)
            backends.run_trial(ctx, sink, console.should_abort)
        status = tap.status or "aborted"
    except BaseException as error:
        # The recorder has closed the file as aborted (if it had opened one); the manifest
        # says so, then the error (a bug, Ctrl-C) propagates and the session can be resumed.
        with contextlib.suppress(Exception):
            session.finish_attempt(slot.index, status="aborted",
                                   summary=None if tap is None else tap.summary(),
                                   detail=f"{type(error).__name__}: {error}")
            console.end_trial("aborted", counts_as_done=False)
        raise
    session.finish_attempt(slot.index, status=status, summary=tap.summary())
    console.end_trial(status, counts_as_done=status == "complete")
    if on_trial_done is not None:
        on_trial_done(slot, tap.summary())


def _give_questionnaire(design: StudyDesign, session: Session, condition: Condition,
                        position: int, slots: list[TrialSlot], respondent: Respondent) -> None:
    summaries = [s for s in (session.last_complete_summary(slot.index) for slot in slots)
                 if s is not None]
    experience = experience_from_summaries(condition, summaries)
    rng = np.random.default_rng(np.random.SeedSequence(
        [*session.entropy, session.participant_index, QUESTIONNAIRE_STREAM + position]))
    answers = respondent.answer(design.questionnaire, experience, rng=rng)
    session.save_answers(condition, position, answers, questionnaire=design.questionnaire,
                         source=respondent.source)
