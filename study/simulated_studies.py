"""Whole simulated studies: every participant's session with simulated people, run in
this process or in worker processes, recorded exactly like a real study.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from pathlib import Path
from typing import Any

from study.assembly import make_backends, simulated_kind
from study.console import QuietConsole
from study.design import StudyDesign, load_design
from study.recording.sessions import SessionStore
from study.runner import (
    SessionStopped,
    respondent_rng,
    run_session,
)


def participant_id(index: int) -> str:
    return f"P{index + 1:02d}"


def simulate_participant(protocol: str | StudyDesign, out: str, index: int, seed: int, *,
                         human: str = "simulated:noisy", progress_queue: Any = None,
                         max_attempts: int = 5, sha256: str | None = None,
                         trials: Any = None, stop: Any = None) -> dict[str, object]:
    """One simulated participant's whole session (a worker process's job). An existing,
    unfinished session of the same study and seed is resumed; a finished one is kept.
    ``trials``: a ``study.cluster.TrialTasks`` that runs the trials on a cluster (this
    process then replays and writes them); None runs them here. ``stop``: an Event; once
    it is set no session starts, and a running one aborts its trial and raises
    ``StudyStopped`` (``_StopConsole``)."""
    if stop is not None and stop.is_set():
        return {"participant": participant_id(index), "trials_run": 0, "complete": False}
    design = protocol if isinstance(protocol, StudyDesign) else load_design(protocol)
    if sha256 is not None and design.sha256 != sha256:
        raise ValueError(f"{protocol}: changed while the study was being simulated "
                         f"(sha256 {design.sha256[:12]}..., expected {sha256[:12]}...)")
    store = SessionStore(Path(out))
    pid = participant_id(index)
    entropy = (design.seed, seed)
    if (store.participant_dir(pid) / "session.json").exists():
        session = store.open(pid)
        if session.entropy != entropy:
            raise ValueError(f"{session.folder}: recorded with entropy {list(session.entropy)}"
                             f", not {list(entropy)} (protocol seed, --seed); use another --out")
        if session.complete:
            return {"participant": pid, "trials_run": 0, "complete": True}
    else:
        session = store.create(pid, design=design, participant_index=index, entropy=entropy)
    from study.questionnaire.administer import simulated_respondent

    respondent = simulated_respondent(design.answer_model, respondent_rng(entropy, index))

    def done(slot, summary) -> None:
        # Progress counts finished trials; an aborted attempt is repeated and counted then.
        if progress_queue is not None and summary.get("status") == "complete":
            progress_queue.put((pid, slot.index))

    backends = make_backends(design, human=human)
    if trials is not None:
        from study.cluster import remote_backends, upcoming_jobs

        trials.expect(upcoming_jobs(
            design, pid, index, session.entropy,
            attempts_made=lambda i: len(session.trial_entry(i)["attempts"]),
            done=session.trial_done))
        backends = remote_backends(backends, trials)
    try:
        outcome = run_session(design, session, backends=backends,
                              respondent=respondent, store=store, on_trial_done=done,
                              max_attempts=max_attempts,
                              console=None if stop is None else _StopConsole(stop))
    except SessionStopped as error:
        raise SessionStopped(f"participant {pid}: {error}") from None
    return {"participant": pid, "trials_run": outcome.trials_run, "complete": outcome.complete}


class _ProgressQueue:
    """The ``put`` of a queue, advancing the bar directly (single-process runs)."""

    def __init__(self, bar: Any, task: Any) -> None:
        self.bar, self.task = bar, task

    def put(self, item: object) -> None:
        self.bar.advance(self.task)


def _run_pool(design: StudyDesign, *, participants: int, out: Path, seed: int, jobs: int,
              human: str, max_attempts: int, bar: Any, task: Any) -> None:
    # Workers are spawned, not forked: the parent may hold threads (rich's live display).
    context = multiprocessing.get_context("spawn")
    with context.Manager() as manager:
        queue, stop = manager.Queue(), manager.Event()
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs,
                                                    mp_context=context) as pool:
            futures = [pool.submit(simulate_participant, design.source, str(out), index, seed,
                                   human=human, progress_queue=queue,
                                   max_attempts=max_attempts, sha256=design.sha256, stop=stop)
                       for index in range(participants)]
            try:
                pending = set(futures)
                while pending:
                    finished, pending = concurrent.futures.wait(pending, timeout=0.2)
                    while not queue.empty():
                        queue.get()
                        bar.advance(task)
                    for future in finished:
                        if future.exception() is not None:
                            raise future.exception()  # a worker's error, here
            except BaseException:
                # A worker's error, Ctrl-C or SIGTERM (``study.interrupts``): every worker
                # aborts its running trial at its next check (recorded as aborted, the
                # session resumable) and starts no other participant; leaving the pool
                # waits for them, so that none goes on writing into the study on its own.
                stop.set()
                for future in futures:
                    future.cancel()
                raise


class StudyStopped(Exception):
    """The simulated study was stopped while this participant's session ran (their last
    trial is recorded as aborted; the session can be resumed)."""


class _StopConsole(QuietConsole):
    """A worker's console: the trial loop aborts the running trial once ``stop`` (an Event
    of the parent's) is set, and the session ends once that attempt is recorded."""

    def __init__(self, stop: Any) -> None:
        self._stop = stop

    def should_abort(self) -> bool:  # polled at the update rate (10 Hz)
        return self._stop.is_set()

    def end_trial(self, status: str, *, counts_as_done: bool) -> None:
        if self._stop.is_set():
            raise StudyStopped("the study was stopped")


def _run_on_cluster(design: StudyDesign, *, participants: int, out: Path, seed: int,
                    human: str, max_attempts: int, scheduler: Any, queue: Any) -> None:
    """Every trial a task on the dask cluster of the Client ``scheduler``; this process
    writes every session, in the schedule's order."""
    from study.cluster import TrialTasks

    tasks = TrialTasks(scheduler, design, human=human)
    try:
        for index in range(participants):
            simulate_participant(design, str(out), index, seed, human=human,
                                 progress_queue=queue, max_attempts=max_attempts,
                                 sha256=design.sha256, trials=tasks)
    finally:
        tasks.cancel()


def simulate_study(design: StudyDesign, *, participants: int, out: str | Path, seed: int,
                   jobs: int = 1, progress: bool = True, human: str = "simulated:noisy",
                   max_attempts: int = 5, scheduler: Any = None) -> Path:
    """A whole synthetic study: ``participants`` simulated sessions (P01, P02, ...) recorded
    under ``out``: in this process (``jobs`` 1), ``jobs`` sessions at a time in local worker
    processes, or with every trial a task on the dask.distributed cluster ``scheduler``
    (its address, ``tcp://host:8786``, or a ``distributed.Client``; ``jobs`` is then
    ignored). The same protocol, seed and number of participants give the same recorded
    numbers whichever way it ran. A simulated trial stopped by a safety limit is recorded
    as aborted and repeated, at most ``max_attempts`` times in a row. Returns ``out``."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from study.schedule import trial_plan

    if participants < 1:
        raise ValueError(f"participants must be at least 1, got {participants}")
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    simulated_kind(human)
    if isinstance(scheduler, str):  # before anything is written: no cluster, no folder
        from study.cluster import connect

        with connect(scheduler) as client:
            return simulate_study(design, participants=participants, out=out, seed=seed,
                                  progress=progress, human=human, max_attempts=max_attempts,
                                  scheduler=client)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = sum(len(trial_plan(design, i)) for i in range(participants))
    columns = ("[progress.description]{task.description}", BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task(f"simulating {participants} participants", total=total)
        if scheduler is not None:
            bar.update(task, description=f"simulating {participants} participants on "
                       f"{scheduler.scheduler.address}")
            _run_on_cluster(design, participants=participants, out=out, seed=seed,
                            human=human, max_attempts=max_attempts, scheduler=scheduler,
                            queue=_ProgressQueue(bar, task))
        elif jobs == 1:  # in this process: no start-up cost, plain tracebacks
            queue = _ProgressQueue(bar, task)
            for index in range(participants):
                simulate_participant(design.source, str(out), index, seed, human=human,
                                     progress_queue=queue, max_attempts=max_attempts,
                                     sha256=design.sha256)
        else:
            _run_pool(design, participants=participants, out=out, seed=seed, jobs=jobs,
                      human=human, max_attempts=max_attempts, bar=bar, task=task)
        bar.update(task, completed=total)
    return out



