"""Fig. 6: theta(t) . theta* over the trial, one panel per task, both strategies, the mean
over trials with a +- one standard-error band.

Input is ``analysis.metrics.theta_series`` (long frame: participant, strategy, task, trial,
t, dot, theta_<feature>), where every trial is binned on the same time grid."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from analysis.figures.style import (
    FIGURE_WIDTH_IN,
    STRATEGIES,
    STRATEGY_COLORS,
    STRATEGY_LABELS,
    TASK_TITLES,
    TASKS,
    label,
    levels_present,
    new_axes,
    paper_style,
    standard_error,
)

SERIES_COLUMNS: tuple[str, ...] = ("strategy", "task", "t", "dot")


def dot_summary(series: pd.DataFrame, *, time_decimals: int = 6) -> pd.DataFrame:
    """Mean, SE and count of ``dot`` across trials per strategy, task and time bin.

    series: ``theta_series`` frame; ``t`` is rounded to ``time_decimals`` so bin centres
    that differ by floating-point noise fall together. Returns columns
    strategy, task, t, mean, se, n (sorted by strategy, task, t); the SE at a bin is over
    the trials that still ran at that time (NaN with fewer than two).
    """
    missing = [column for column in SERIES_COLUMNS if column not in series.columns]
    if missing:
        raise ValueError(f"theta series lacks column(s) {missing}; has {list(series.columns)}")
    frame = series.assign(t=series["t"].astype(float).round(time_decimals))
    frame = frame.dropna(subset=["dot"])
    grouped = frame.groupby(["strategy", "task", "t"], sort=True)["dot"]
    return grouped.agg(mean="mean", se=standard_error, n="count").reset_index()


def plot_dot_over_time(
    series: pd.DataFrame,
    *,
    task: str,
    ax: Axes | None = None,
    ideal: float | None = None,
    legend: bool = True,
    title: str | None = None,
) -> Axes:
    """theta(t) . theta* against time for one task: a mean line per strategy with a +- SE
    band (``fill_between``). ``ideal`` draws theta* . theta* as a dashed reference line.

    Each strategy's mean is a Line2D labelled with the strategy level and its band a
    PolyCollection labelled ``"<strategy> SE"``.
    """
    with paper_style():
        ax = new_axes(ax, figsize=(FIGURE_WIDTH_IN / 2, 2.4))
        summary = dot_summary(series[series["task"] == task])
        if summary.empty:
            raise ValueError(f"theta series has no rows for task {task!r}")
        for k, strategy in enumerate(levels_present(summary, "strategy", STRATEGIES)):
            cells = summary[summary["strategy"] == strategy]
            color = STRATEGY_COLORS.get(strategy, f"C{k}")
            t = cells["t"].to_numpy()
            mean = cells["mean"].to_numpy()
            se = cells["se"].to_numpy()
            ax.fill_between(
                t,
                mean - se,
                mean + se,
                color=color,
                alpha=0.25,
                linewidth=0,
                label=f"{strategy} SE",
            )
            ax.plot(t, mean, color=color, linewidth=1.4, label=strategy)
        if ideal is not None:
            ax.axhline(ideal, color="0.4", linestyle="--", linewidth=0.8, label="ideal")
        ax.set_xlabel("Time in trial (s)")
        ax.set_ylabel(r"$\theta(t) \cdot \theta^*$")
        ax.set_title(title if title is not None else label(TASK_TITLES, task))
        ax.set_xlim(float(summary["t"].min()), float(summary["t"].max()))
        if legend:
            ax.legend(*_legend_entries(ax), loc="best", title="mean ± SE over trials")
    return ax


def _legend_entries(ax: Axes) -> tuple[list[object], list[str]]:
    """Handles and readable labels of the strategies' lines and the ideal line."""
    handles, labels = ax.get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if not lab.endswith(" SE")]
    names = [
        r"$\theta^* \cdot \theta^*$ (ideal)" if lab == "ideal" else label(STRATEGY_LABELS, lab)
        for _, lab in keep
    ]
    return [h for h, _ in keep], names


def plot_dot_figure(
    series: pd.DataFrame,
    *,
    axes: Sequence[Axes] | None = None,
    ideal: dict[str, float] | None = None,
) -> list[Axes]:
    """Fig. 6: one ``plot_dot_over_time`` panel per task present, left to right, sharing y.

    ideal: optional theta* . theta* per task, drawn as a dashed line.
    """
    tasks = levels_present(series, "task", TASKS)
    with paper_style():
        own_figure = axes is None
        if axes is None:
            figure = Figure(figsize=(FIGURE_WIDTH_IN, 2.9), layout="constrained")
            axes = list(np.atleast_1d(figure.subplots(1, len(tasks), sharey=True)))
        if len(axes) != len(tasks):
            raise ValueError(f"Fig. 6 needs one Axes per task ({tasks}), got {len(axes)}")
        for k, (task, ax) in enumerate(zip(tasks, axes, strict=True)):
            plot_dot_over_time(
                series,
                task=task,
                ax=ax,
                ideal=None if ideal is None else ideal.get(task),
                legend=k == 0 and not own_figure,
            )
        if own_figure:
            handles, names = _legend_entries(axes[0])
            axes[0].figure.legend(
                handles,
                [f"{name} (mean ± SE)" if "ideal" not in name else name for name in names],
                loc="outside lower center",
                ncol=len(names),
            )
    return list(axes)
