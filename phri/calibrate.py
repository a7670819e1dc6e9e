"""``phri calibrate``: fit the simulated participants' population to recorded sessions and
write it as a population TOML file that a protocol can name.

The fit (``study.calibration.fit``) compares summary statistics of how people teach
(update timing and counts, pushes, interaction time, the split of each push between the
features, the weights' path over time), never the paper's outcome measures or statistics.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from phri import with_examples
from study.calibration.fit import (
    DEFAULT_RECIPE,
    FIXED,
    RECIPES,
    CalibrationResult,
    Target,
    calibrate,
    make_target,
)
from study.humans.population import load_population, population_to_toml
from study.recording.trial_log import TrialLog

COST = ("Costs about (candidates x screen-participants + finalists x "
        "confirm-participants) x 4 simulated trials of about 1.5 s of CPU each: 20-30 minutes "
        "with the defaults on 2 cores. Progress is stored in OUT.optuna.db; running the same "
        "command again resumes.")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calibrate", help="fit the simulated participants to recorded sessions",
        description="Fit the population of simulated participants (and how they answer the "
        "questionnaire) to recorded sessions, on summary statistics of how people teach. "
        + COST,
        **with_examples("phri calibrate --sessions sessions/hri2018 --protocol "
                        "protocol/hri2018.toml --out study/humans/populations/hri2018-fitted.toml "
                        "--jobs 2"))
    parser.add_argument("--sessions", required=True, help="recorded sessions folder")
    parser.add_argument("--protocol", required=True,
                        help="protocol TOML whose study is simulated")
    parser.add_argument("--out", required=True, help="population TOML file to write")
    parser.add_argument("--storage", default=None,
                        help="optuna SQLite file (default OUT.optuna.db); resumes if present")
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    parser.add_argument("--candidates", type=int, default=60,
                        help="candidate populations scored in the search (default 60)")
    parser.add_argument("--screen-participants", type=int, default=3,
                        help="simulated people per candidate, one trial per cell (default 3)")
    parser.add_argument("--finalists", type=int, default=4,
                        help="best candidates scored again (default 4)")
    parser.add_argument("--confirm-participants", type=int, default=6,
                        help="other simulated people for the finalists (default 6)")
    parser.add_argument("--recorded-ranges", type=float, nargs="+", default=None,
                        help="feature ranges the recorded robot normalised with (default: "
                             "the protocol's [interaction] reference_ranges)")
    parser.add_argument("--start", default=None,
                        help="population TOML whose searched values are scored first (e.g. "
                             "the current fit); default: none")
    parser.add_argument("--recipe", choices=sorted(RECIPES), default=DEFAULT_RECIPE,
                        help="what is fitted and searched (default %(default)s, the shipped "
                             "fits': the median update size; clip: the share of updates at "
                             "a weight's clip and the size of those that moved one, with the "
                             "person's overshoot searched)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def recorded_study(sessions: str | Path):
    """The sessions folder as ``analysis.load.LoadedStudy`` (familiarisation and aborted
    trials left out)."""
    from analysis.load import load_sessions

    study = load_sessions(sessions)
    if not study.trial_logs:
        raise ValueError(f"{sessions}: no complete trials to calibrate on")
    return study


def answer_model(logs: Sequence[TrialLog], answers, questionnaire):
    """The ``ResponseModel`` fitted to the recorded answers (a frame: participant, strategy,
    task, item ids), each response's experience from that participant's trials of the
    condition; None when no response has trials."""
    from study.design import Condition
    from study.questionnaire.administer import (
        Experience,
        experience_of_log,
        fit_response_model,
    )

    by_condition: dict[tuple[str, str, str], list] = {}
    for log in logs:
        key = (str(log.meta["participant"]), str(log.meta["strategy"]), str(log.meta["task"]))
        by_condition.setdefault(key, []).append(experience_of_log(log))
    experiences, responses, persons = [], [], []
    for row in answers.to_dict("records"):
        key = (str(row["participant"]), str(row["strategy"]), str(row["task"]))
        if key not in by_condition:
            continue
        experiences.append(Experience(condition=Condition(strategy=key[1], task=key[2]),
                                      trials=tuple(by_condition[key])))
        responses.append({item: int(row[item]) for item in questionnaire.item_ids})
        persons.append(key[0])
    if not experiences:
        return None
    return fit_response_model(experiences, responses, persons, questionnaire)


def provenance(result: CalibrationResult, *, sessions: str, target: Target,
               recorded_ranges: Sequence[float], seconds: float, args: argparse.Namespace
               ) -> str:
    """The comments at the top of a fitted population file: how it was fitted."""
    trials = sum(target.counts.values())
    recipe = RECIPES[args.recipe]
    searched = ", ".join(f"{k} = {v:.4g}" for k, v in result.values.items())
    return "\n".join([
        "Simulated participants fitted by `phri calibrate` (study.calibration.fit).",
        f"Recorded sessions: {sessions} ({trials} trials in {len(target.cells)} cells); "
        f"their feature ranges {[float(r) for r in recorded_ranges]}.",
        f"Fitted (recipe {recipe.name}): per cell, the means of the first and last push "
        "time, the number of",
        "updates and of pushes, the length of a push and of a rest, the interaction time,",
        f"the split of each push between the features, {recipe.fitted_text} and the",
        "weights at 5, 10 and 15 s. Not fitted:",
        "the joint torques (they depend on the arm), the outcome measures (DotFinal, Away",
        "counts, ...) and the paper's statistics (held out).",
        f"Search: optuna TPE, seed {args.seed}, {result.candidates} candidates on "
        f"{args.screen_participants} simulated people x each cell (common random numbers);",
        f"confirm: the best {args.finalists}" + (" and the start" if args.start else "")
        + f" on {args.confirm_participants} other people; candidate: search, confirmed: "
        + "; ".join(f"{n}: {s:.3f}, {c:.3f}" for n, s, c in result.finalists) + ".",
        f"Searched: {', '.join(recipe.search)}.",
        f"Set, not fitted: {', '.join(f'{k} = {v:g}' for k, v in FIXED.items())}.",
        "Measured on the recorded interaction times (study.calibration.fit.budget_spreads): "
        + ", ".join(f"{k} = {v:.3g}" for k, v in target.spreads.items()) + ".",
        f"Fit: {searched}.",
        f"Discrepancy (mean squared standardised difference): {result.discrepancy:.3f} "
        f"confirmed, {result.screen_discrepancy:.3f} in the search.",
        f"Cost: {result.total_trials} simulated trials, {result.total_seconds / 60:.1f} min "
        f"with {args.jobs} worker(s) on 2 shared cores (this run: {result.trials_simulated} "
        f"trials, {seconds / 60:.1f} min).",
        f"Rerun: phri calibrate --sessions {sessions} --protocol {args.protocol} "
        f"--out {args.out} --seed {args.seed} --candidates {args.candidates} "
        f"--screen-participants {args.screen_participants} --finalists {args.finalists} "
        f"--confirm-participants {args.confirm_participants} --jobs {args.jobs}"
        + (f" --start {args.start}" if args.start else "")
        + (f" --recipe {args.recipe}" if args.recipe != DEFAULT_RECIPE else ""),
    ])


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def fit(logs: Sequence[TrialLog], args: argparse.Namespace, *, sessions: str) -> str:
    """Calibrate on ``logs`` with the options of ``args``; returns the population TOML."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from phri._calibration_runs import TrialPool, feature_ranges
    from study.design import load_design

    design = load_design(args.protocol)
    recorded = (args.recorded_ranges if args.recorded_ranges is not None
                else design.interaction.reference_ranges)
    if recorded is None:
        raise ValueError("--recorded-ranges: the protocol has no [interaction] "
                         "reference_ranges; give the recorded robot's feature ranges")
    recipe = RECIPES[args.recipe]
    target = make_target(logs, np.asarray(recorded, dtype=float), recipe=recipe)
    unknown = [task for task, _ in target.cells if task not in design.tasks]
    if unknown:
        raise ValueError(f"{args.protocol}: the sessions have task(s) {sorted(set(unknown))}"
                         f" the protocol does not define")
    storage = Path(args.storage or f"{args.out}.optuna.db")
    storage.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    columns = ("[progress.description]{task.description}", BarColumn(),
               MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, disable=args.no_progress) as bar, \
            TrialPool(args.protocol, jobs=args.jobs) as pool:
        tasks = {"search": bar.add_task("search (candidates)", total=args.candidates),
                 "confirm": bar.add_task("confirm (finalists)", total=args.finalists)}
        ranges = {task: feature_ranges(args.protocol, task) for task, _ in target.cells}
        start_table = (None if args.start is None
                       else load_population(args.start).to_table())
        result = calibrate(
            target, pool, ranges, storage=f"sqlite:///{storage}", study_name="population",
            seed=args.seed, candidates=args.candidates, start=start_table,
            search=recipe.search,
            screen_participants=args.screen_participants, finalists=args.finalists,
            confirm_participants=args.confirm_participants,
            progress=lambda stage, done, total: bar.update(tasks[stage], completed=done,
                                                           total=total))
    seconds = time.perf_counter() - start
    comments = provenance(result, sessions=sessions, target=target, recorded_ranges=recorded,
                          seconds=seconds, args=args)
    return population_to_toml(result.population, comments=comments)


def _exit_on_sigterm() -> None:
    """A terminated calibration stops like an interrupted one: the worker pool is shut
    down (no orphaned workers) and the stored candidates are kept for a resume."""
    import signal

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))


def run(args: argparse.Namespace) -> int:
    _exit_on_sigterm()
    for name in ("candidates", "screen_participants", "finalists", "confirm_participants",
                 "jobs"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be at least 1, got "
                             f"{getattr(args, name)}")
    study = recorded_study(args.sessions)
    text = fit(study.trial_logs, args, sessions=args.sessions)
    if len(study.answers) and study.questionnaire is not None:
        model = answer_model(study.trial_logs, study.answers, study.questionnaire)
        if model is not None:
            text += "\n# How they answer: fitted by least squares on the recorded answers " \
                    "and each\n# participant's own trials of the condition.\n" + model.to_toml()
    write_atomically(Path(args.out), text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
