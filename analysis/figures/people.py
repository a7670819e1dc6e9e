"""Simulated against real people: per (task, strategy) cell, the distributions over trials
of the statistics calibration fits (``study.calibration.summaries``) and of the held-out
outcomes DotFinal, CupAway and TableAway, real beside simulated.

Inputs: ``people_frame`` rows (one per trial: source, task, strategy, statistics)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from analysis.figures.style import paper_style
from analysis.metrics import compute_measures
from study.calibration.summaries import cup_snap, push_crosstalk, trial_summary, wrist_share
from study.recording.trial_log import TrialLog

FITTED = ("onset", "last", "updates", "bouts", "push_length", "pause", "interaction",
          "cup_share", "step", "theta_cup@10", "theta_table@10")
HELD_OUT = ("DotFinal", "CupAway", "TableAway")
# per trial, not fitted: how much a push meant for one feature moved the other
# (``push_crosstalk``); in the comparison table, not in the figure
CROSSTALK = ("cup_per_table_push", "table_per_cup_push")
# per trial, not fitted: the cup snap after the first large table update and how often a
# push reaches the wrist joints (``cup_snap``, ``wrist_share``); in the table only
CHECKS = ("cup_snap", "wrist_share")
# per trial, not fitted: updates at the weights' clip, and the size of those that moved one
CLIPPING = ("at_clip", "moving_step")
# per trial, not fitted: the lowest each learned weight went (theta0 included), which shows
# the trials whose weight ran to its lower clip, e.g. a cup weight taught away by table pushes
LOWEST = "lowest_theta_{}"
TITLES = {"onset": "first update (s)", "last": "last update (s)", "updates": "updates",
          "bouts": "pushes", "push_length": "push length (s)",
          "pause": "rest between pushes (s)", "interaction": "interaction (s)",
          "cup_share": "push split: cup share", "step": r"update size $|\Delta\theta|_1$",
          "theta_cup@10": r"$\theta_{cup}$ at 10 s",
          "theta_table@10": r"$\theta_{table}$ at 10 s", "DotFinal": "DotFinal (held out)",
          "CupAway": "CupAway (held out)", "TableAway": "TableAway (held out)"}
SOURCE_COLORS = {"real": "#777777", "simulated": "#0072B2"}
CELL_LABELS = {("one_feature", "all_at_once"): "T1 AAO", ("one_feature", "one_at_a_time"):
               "T1 OAT", ("two_feature", "all_at_once"): "T2 AAO",
               ("two_feature", "one_at_a_time"): "T2 OAT"}


def people_frame(logs: Sequence[TrialLog], ranges: Mapping[str, Sequence[float]], *,
                 source: str) -> pd.DataFrame:
    """One row per trial: source, participant, task, strategy, the summaries (with the
    task's feature ranges ``ranges[task]``), the push crosstalk, the cup snap and the
    wrist share (``CHECKS``), the lowest value of each learned weight and the paper's
    measures of the trial."""
    rows = []
    for log in logs:
        task, strategy = str(log.meta["task"]), str(log.meta["strategy"])
        row = {"source": source, "participant": log.meta.get("participant"), "task": task,
               "strategy": strategy}
        row.update(trial_summary(log, ranges[task], strategy=strategy))
        row.update(zip(CROSSTALK, push_crosstalk(log), strict=True))
        row.update(zip(CHECKS, (cup_snap(log), wrist_share(log)), strict=True))
        path = np.vstack([log.theta0, log.thetas])
        row.update({LOWEST.format(name): float(path[:, i].min())
                    for i, name in enumerate(log.feature_names)})
        row.update(compute_measures(log))
        rows.append(row)
    return pd.DataFrame(rows)


def people_figure(frame: pd.DataFrame, *,
                  statistics: Sequence[str] = (*FITTED, *HELD_OUT)) -> Figure:
    """A grid of panels, one per statistic, each with the four cells on the x axis and the
    real (grey) and simulated (blue) trials as box plots with the trials as dots."""
    cells = list(CELL_LABELS)  # the paper's four cells (STRATEGIES also lists newer learners)
    columns = 4
    rows = int(np.ceil(len(statistics) / columns))
    with paper_style():
        figure = Figure(figsize=(3.0 * columns, 2.4 * rows), layout="constrained")
        axes = figure.subplots(rows, columns, squeeze=False).ravel()
        for ax, name in zip(axes, statistics, strict=False):
            for offset, source in ((-0.18, "real"), (0.18, "simulated")):
                data = [frame[(frame.source == source) & (frame.task == t)
                              & (frame.strategy == s)][name].dropna().to_numpy()
                        for t, s in cells]
                positions = np.arange(len(cells)) + offset
                color = SOURCE_COLORS[source]
                ax.boxplot([d if len(d) else [np.nan] for d in data], positions=positions,
                           widths=0.3, showfliers=False, patch_artist=True,
                           boxprops={"facecolor": color, "alpha": 0.35, "color": color},
                           medianprops={"color": color}, whiskerprops={"color": color},
                           capprops={"color": color})
                for x, d in zip(positions, data, strict=True):
                    jitter = np.linspace(-0.08, 0.08, len(d)) if len(d) > 1 else np.zeros(len(d))
                    ax.plot(x + jitter, d, ".", color=color, markersize=3, alpha=0.7)
            ax.set_xticks(range(len(cells)), [CELL_LABELS[c] for c in cells], fontsize=7)
            ax.set_title(TITLES.get(name, name), fontsize=9)
        for ax in axes[len(statistics):]:
            ax.set_visible(False)
        handles = [axes[0].plot([], [], "s", color=c, alpha=0.6)[0]
                   for c in SOURCE_COLORS.values()]
        figure.legend(handles, list(SOURCE_COLORS), loc="outside lower center", ncols=2)
    return figure


def comparison_table(frame: pd.DataFrame, measures: Sequence[str]) -> pd.DataFrame:
    """Mean per cell and source of each measure: rows measure, columns
    (task, strategy, source)."""
    means = frame.groupby(["task", "strategy", "source"])[list(measures)].mean()
    return means.T
