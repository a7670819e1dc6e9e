"""Fit the free parameters of the learners beyond the paper on pilot data, never on the
simulated arm study they are compared in; print the values and the protocol keys.

Two sources:
  --planar          the paper's 2-D world (noisy person, development seeds 10000-10199,
                    disjoint from any reported sim2d run): the values in
                    study.planar.experiment.SimulationSettings.
  --authors ROOT    the authors' recorded HRI 2018 study (ROOT holds src/data/experimental/
                    of abajcsy/iact_control, branch icra2017): the values in the
                    [learner.bayesian] / [learner.filtered] tables of protocol/hri2018*.toml.

What is fitted (study.robot.intent_learners):
  rationality     maximum likelihood beta of the Boltzmann model of a push given its
                  intended feature (``fit_rationality``), on pushes whose intended feature
                  is known: the 2-D person's (all meant for the table) and the recorded
                  study's task-1 pushes (only the table weight was wrong);
  time_constant   the filter constant that best predicts each push's normalised scores from
                  the pushes before it (``fit_time_constant``); for the authors' study also
                  how well a filter that restarts at each correction would predict them;
  correction_gap  (authors' study only) the trough of the histogram of intervals between
                  consecutive updates: pushes closer than it belong to one correction.
The recorded study's feature changes come from its all-at-once trials, where every update
is theta - alpha dPhi and so reveals dPhi (rows where a weight sat on its clip bound are
left out); normalised with the authors' ranges and alpha (protocol/hri2018-jaco.toml), and
read through the importer (study.importers.iact_control: inventory, restricted unpickler).

Run: .venv/bin/python scripts/fit_learner_parameters.py --planar
     .venv/bin/python scripts/fit_learner_parameters.py --authors ROOT
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from study.design import load_design
from study.robot.intent_learners import fit_rationality, fit_time_constant, prediction_error

# The study as the authors ran it: their alpha, clip, ranges and file codes.
PROTOCOL = Path(__file__).resolve().parent.parent / "protocol" / "hri2018-jaco.toml"
PLANAR_SEEDS = range(10_000, 10_200)
GAP_BINS = np.arange(0.0, 1.55, 0.05)


def planar_pushes() -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Normalised feature changes of every push of the 2-D noisy person (N, 2), and per run
    the push times and normalised scores, with the paper's two learners."""
    from study.planar.experiment import SimulationSettings, simulate_run
    from study.planar.humans import NoisyHuman
    from study.planar.world import FEATURE_NAMES, PlanarPlanner
    from study.robot.calibration import calibrate_ranges, product_grid
    from study.robot.learner_factory import make_learner

    planner = PlanarPlanner()
    settings = SimulationSettings()
    ranges = calibrate_ranges(planner, weight_grid=product_grid(len(FEATURE_NAMES)))
    desired = planner.plan(settings.theta_star).trajectory
    changes, times, scores = [], [], []
    for strategy in ("all_at_once", "one_at_a_time"):
        for seed in PLANAR_SEEDS:
            run = simulate_run(planner, make_learner(strategy, settings.learner_config(ranges)),
                               NoisyHuman(), desired=desired, settings=settings,
                               rng=np.random.default_rng([seed, 0]))
            d = np.array([u.delta_phi / ranges for u in run.updates]).reshape(-1, 2)
            changes.append(d)
            times.append(np.array([u.time for u in run.updates]))
            scores.append(np.abs(d))
    return np.vstack(changes), times, scores


def authors_updates(root: Path, design) -> list[tuple[str, str, np.ndarray]]:
    """(task, strategy, weights rows (t, theta_cup, theta_table)) of every recorded trial,
    read with the importer's inventory and restricted unpickler
    (``study.importers.iact_control``) and the protocol's [recorded_study] codes."""
    from study.importers.iact_control.files import take_inventory
    from study.importers.iact_control.unpickle import load_pickle

    recorded = design.recorded_study
    inventory = take_inventory(root, method_codes=recorded.method_codes,
                               task_codes=recorded.task_codes,
                               trials_per_condition=design.trials_per_condition)
    trials = []
    for key, files in sorted(inventory.trials.items()):
        if "weights" not in files:
            continue
        rows = np.asarray(load_pickle(files["weights"]), dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 3:
            raise ValueError(f"{files['weights']}: expected (K, 3) rows, got {rows.shape}")
        trials.append((recorded.task_codes[key.task], recorded.method_codes[key.method], rows))
    if not trials:
        raise ValueError(f"{inventory.folder}: no weights files")
    return trials


def authors_changes(trials, *, alpha: np.ndarray, ranges: np.ndarray, clip: float):
    """Per all-at-once trial: update times and normalised dPhi = -(delta theta) / alpha /
    ranges (K, 2), without the updates where a weight sat on its bound."""
    out = []
    for task, strategy, rows in trials:
        if strategy != "all_at_once":
            continue
        theta = np.vstack([np.zeros((1, 2)), rows[:, 1:]])
        free = np.all(np.abs(theta) < clip - 1e-9, axis=1)
        keep = free[1:] & free[:-1]
        d = -np.diff(theta, axis=0) / alpha / ranges
        out.append((task, rows[keep, 0], d[keep]))
    return out


def correction_gap(trials) -> float:
    """Lower edge of the emptiest histogram bin (0.05 s) between 0.4 and 1.0 s."""
    gaps = np.concatenate([np.diff(rows[:, 0]) for _, _, rows in trials])
    counts, edges = np.histogram(gaps, bins=GAP_BINS)
    window = (edges[:-1] >= 0.4) & (edges[:-1] < 1.0)
    best = int(np.flatnonzero(window)[np.argmin(counts[window])])
    print("intervals between updates (s), counts per 0.05 s bin from 0:")
    print("  " + " ".join(str(c) for c in counts))
    return float(edges[best])


def restart_comparison(per_trial, gap: float, tau: float) -> None:
    """Print how well the filter predicts the scores within a correction (updates at most
    ``gap`` s apart) when it carries its state across corrections (time constant ``tau``)
    and when it restarts at each one (its own fitted time constant): the mean squared
    one-step-ahead error over the same updates (every update of a correction but its
    first, ``prediction_error``)."""
    times = [t for _, t, _ in per_trial]
    scores = [np.abs(d) for *_, d in per_trial]
    restart_tau = fit_time_constant(times, scores, correction_gap=gap, restart=True)
    carried = prediction_error(times, scores, tau, correction_gap=gap)
    restarted = prediction_error(times, scores, restart_tau, correction_gap=gap, restart=True)
    print(f"within-correction one-step error: carried over, tau = {tau:.3g}: "
          f"{carried[0] / carried[1]:.4f}; restarted at each correction, tau = "
          f"{restart_tau:.3g}: {restarted[0] / restarted[1]:.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--planar", action="store_true", help="the 2-D world")
    source.add_argument("--authors", type=Path, metavar="ROOT", help="the authors' study")
    args = parser.parse_args()
    if args.planar:
        changes, times, scores = planar_pushes()
        intended = np.zeros(len(changes), dtype=int)  # every push is meant for the table
        print(f"2-D world: {len(changes)} pushes of the noisy person")
        print(f"rationality = {fit_rationality(changes, intended):.4g}")
        print(f"time_constant = {fit_time_constant(times, scores):.4g}")
        return
    design = load_design(PROTOCOL)
    trials = authors_updates(args.authors, design)
    per_trial = authors_changes(trials, alpha=design.learner.alpha,
                                ranges=np.asarray(design.learner.ranges),
                                clip=design.learner.clip[1])
    table = design.learned_features.index("table")
    task1 = np.vstack([d for task, _, d in per_trial if task == "one_feature"])
    print(f"authors' study: {len(trials)} trials, {sum(len(d) for *_, d in per_trial)} "
          f"all-at-once updates off the bounds, {len(task1)} of them in task 1")
    gap = correction_gap(trials)
    print(f"correction_gap = {gap:.2f}")
    print(f"rationality = {fit_rationality(task1, np.full(len(task1), table)):.4g}")
    tau = fit_time_constant([t for _, t, _ in per_trial], [np.abs(d) for *_, d in per_trial])
    print(f"time_constant = {tau:.4g}")
    restart_comparison(per_trial, gap, tau)


if __name__ == "__main__":
    main()
