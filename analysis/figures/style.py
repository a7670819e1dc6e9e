"""The paper's look for every figure: one colour per strategy, fonts, sizes, labels.

Also the small helpers every figure module shares: a new or given Axes, cell means with
standard errors, and saving one figure as PNG + PDF."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

# The paper's two first, then the principled variant and the learners beyond the paper
# (study.robot.learners.STRATEGIES): the order of bars, lines and legends.
STRATEGIES: tuple[str, ...] = ("all_at_once", "one_at_a_time", "one_at_a_time_exact",
                               "bayesian", "filtered", "filtered_agreement", "confidence")
TASKS: tuple[str, ...] = ("one_feature", "two_feature")

# Okabe-Ito colours and a mid grey (its black would be the figures' desired trajectory):
# distinguishable with every common colour-vision deficiency and in greyscale print (orange
# is lighter than blue); hatches and line styles tell the strategies apart without colour
# too.
STRATEGY_COLORS: dict[str, str] = {
    "all_at_once": "#E69F00", "one_at_a_time": "#0072B2", "one_at_a_time_exact": "#009E73",
    "bayesian": "#D55E00", "filtered": "#CC79A7", "filtered_agreement": "#888888",
    "confidence": "#56B4E9",
}
STRATEGY_HATCHES: dict[str, str] = {
    "all_at_once": "", "one_at_a_time": "//", "one_at_a_time_exact": "..",
    "bayesian": "xx", "filtered": "\\\\", "filtered_agreement": "++", "confidence": "--",
}
STRATEGY_LINESTYLES: dict[str, object] = {
    "all_at_once": "-", "one_at_a_time": "--", "one_at_a_time_exact": ":",
    "bayesian": "-.", "filtered": (0, (5, 1, 1, 1, 1, 1)),
    "filtered_agreement": (0, (3, 1, 1, 1)), "confidence": (0, (1, 1)),
}
STRATEGY_LABELS: dict[str, str] = {
    "all_at_once": "All-at-once", "one_at_a_time": "One-at-a-time",
    "one_at_a_time_exact": "One-at-a-time (exact J)", "bayesian": "Bayesian intent",
    "filtered": "Filtered one-at-a-time", "filtered_agreement": "Filtered, on agreement",
    "confidence": "Confidence (Bobu et al.)",
}
TASK_LABELS: dict[str, str] = {
    "one_feature": "Task 1\n(1 feature)",
    "two_feature": "Task 2\n(2 features)",
}
TASK_TITLES: dict[str, str] = {
    "one_feature": "Task 1: one feature wrong (table)",
    "two_feature": "Task 2: two features wrong (table + cup)",
}
MEASURE_LABELS: dict[str, str] = {
    "DotFinal": r"$\theta^T \cdot \theta^*$",
    "CupDiffFinal": r"$|\Phi_C(\xi_{\theta^*}) - \Phi_C(\xi_{\theta^T})|$",
    "TableDiffFinal": r"$|\Phi_{Tb}(\xi_{\theta^*}) - \Phi_{Tb}(\xi_{\theta^T})|$",
    "CupAway": "Updates away (0.1 s bins)",
    "TableAway": "Updates away (0.1 s bins)",
    "DotAvg": r"mean $\theta(t) \cdot \theta^*$",
}
MEASURE_TITLES: dict[str, str] = {
    "DotFinal": "Final dot product",
    "CupDiffFinal": "Final cup feature difference",
    "TableDiffFinal": "Final table feature difference",
    "CupAway": r"Cup weight updated away from $\theta^*$",
    "TableAway": r"Table weight updated away from $\theta^*$",
}

FIGURE_WIDTH_IN = 7.0  # two-column ACM width, inches
PNG_DPI = 200

PAPER_RC: dict[str, object] = {
    "font.family": "sans-serif",
    "font.sans-serif": ["DejaVu Sans"],  # ships with matplotlib: same look on every machine
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.linewidth": 0.8,
    "errorbar.capsize": 3,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.03,
    # Type 42 embeds TrueType fonts in PDFs, which conference submission checkers require.
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "svg.hashsalt": "phri-study",
}


def label(mapping: Mapping[str, str], level: str) -> str:
    """Human-readable label of a factor level; unknown levels read as their own name."""
    return mapping.get(level, str(level).replace("_", " "))


@contextmanager
def paper_style() -> Iterator[None]:
    """Apply the paper's rc settings for the duration of a ``with`` block."""
    with mpl.rc_context(PAPER_RC):
        yield


def new_axes(ax: Axes | None, *, figsize: tuple[float, float]) -> Axes:
    """``ax`` itself, or the single Axes of a new Figure (no pyplot: no global state)."""
    if ax is not None:
        return ax
    figure = Figure(figsize=figsize, layout="constrained")
    return figure.add_subplot()


def standard_error(values: pd.Series | np.ndarray) -> float:
    """Standard error of the mean, std (ddof=1) / sqrt(n); NaN for fewer than 2 values."""
    array = np.asarray(values, dtype=float)
    array = array[np.isfinite(array)]
    if array.size < 2:
        return float("nan")
    return float(array.std(ddof=1) / np.sqrt(array.size))


def cell_summary(frame: pd.DataFrame, value: str, *, by: tuple[str, ...]) -> pd.DataFrame:
    """Mean, standard error and count of ``value`` per group of ``by``.

    frame: long frame with columns ``by`` and ``value``; rows with a missing value are left
    out of that cell (and counted out of n). Returns columns ``*by, mean, se, n``.
    """
    missing = [column for column in (*by, value) if column not in frame.columns]
    if missing:
        raise ValueError(f"frame lacks column(s) {missing}; it has {list(frame.columns)}")
    grouped = frame.dropna(subset=[value]).groupby(list(by), sort=True)[value]
    summary = grouped.agg(mean="mean", se=standard_error, n="count").reset_index()
    return summary


def levels_present(frame: pd.DataFrame, column: str, preferred: tuple[str, ...]) -> list[str]:
    """The levels of ``column`` in the frame, in the protocol's order, then any others."""
    present = list(pd.unique(frame[column]))
    ordered = [level for level in preferred if level in present]
    return ordered + sorted(str(level) for level in present if level not in preferred)


def strategy_legend(ax: Axes, *, figure_level: bool = False, **options: object) -> None:
    """A legend of the strategies drawn on ``ax`` (SE bars/bands and reference lines left
    out), on the Axes or, with ``figure_level``, below all of the figure's panels."""
    handles, labels = ax.get_legend_handles_labels()
    keep = [
        (h, lab)
        for h, lab in zip(handles, labels, strict=True)
        if not lab.endswith(" SE") and lab != "ideal" and not lab.startswith("_")
    ]
    entries = ([h for h, _ in keep], [label(STRATEGY_LABELS, lab) for _, lab in keep])
    if figure_level:
        ax.figure.legend(*entries, loc="outside lower center", ncol=len(keep), **options)
    else:
        ax.legend(*entries, **options)


def save_figure(figure: Figure, out_dir: Path | str, name: str) -> tuple[Path, Path]:
    """Write ``figure`` as ``out_dir/name.png`` and ``out_dir/name.pdf``; return both paths.

    PDF creation dates are left out so the same data gives the same bytes.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    png = out / f"{name}.png"
    pdf = out / f"{name}.pdf"
    with paper_style():
        figure.savefig(png, dpi=PNG_DPI, metadata={"Software": None})
        figure.savefig(pdf, metadata={"CreationDate": None, "Creator": None, "Producer": None})
    return png, pdf


def significance_stars(p: float) -> str:
    """Stars for a p value: *** < .001, ** < .01, * < .05, otherwise "n.s."."""
    if not np.isfinite(p):
        return "n.a."
    if p < 0.001:
        return "***"
    if p < 0.01:
        return "**"
    if p < 0.05:
        return "*"
    return "n.s."
