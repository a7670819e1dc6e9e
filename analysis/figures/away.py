"""Fig. 7: updates away from theta* (CupAway top left, TableAway bottom left) per strategy
and task, beside the questionnaire's undoing scale (right), each mean +- standard error.

Inputs: ``analysis.metrics.measures_frame`` rows, questionnaire scale scores (long:
participant, strategy, task, scale, score; or wide: one column per scale) and Tukey rows."""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from analysis.figures.style import FIGURE_WIDTH_IN, label, paper_style, strategy_legend
from analysis.figures.weights import plot_cell_bars

LIKERT_RANGE: tuple[float, float] = (1.0, 7.0)
SCALE_TITLES: dict[str, str] = {
    "success": "Success",
    "correct_update": "Correct update",
    "undoing": "Undoing",
    "undo_ease": "Undoing ease",
}


def scale_scores_long(scores: pd.DataFrame) -> pd.DataFrame:
    """Questionnaire scale scores as a long frame: participant, strategy, task, scale, score.

    Accepts that long form, or a wide one with a column per scale next to participant,
    strategy and task (numeric columns other than those are taken as scales).
    """
    keys = ["participant", "strategy", "task"]
    missing = [key for key in keys if key not in scores.columns]
    if missing:
        raise ValueError(f"scale scores lack column(s) {missing}; have {list(scores.columns)}")
    if {"scale", "score"} <= set(scores.columns):
        return scores[[*keys, "scale", "score"]].copy()
    scales = [
        column
        for column in scores.columns
        if column not in (*keys, "trial") and pd.api.types.is_numeric_dtype(scores[column])
    ]
    if not scales:
        raise ValueError("scale scores have neither scale/score columns nor numeric scales")
    return scores.melt(id_vars=keys, value_vars=scales, var_name="scale", value_name="score")


# Every scale of the protocol is scored so that high is favourable (protocol/hri2018.toml).
SCALE_NOTES: dict[str, str] = {"undoing": "\nhigh = little undoing needed"}


def plot_likert_scale(
    scores: pd.DataFrame,
    *,
    scale: str = "undoing",
    tukey: pd.DataFrame | None = None,
    ax: Axes | None = None,
    legend: bool = True,
) -> Axes:
    """Mean +- SE of one questionnaire scale (1-7) per task and strategy.

    The Tukey rows for the scale are looked up under the scale's name as measure (how
    ``analysis.stats`` names questionnaire measures).
    """
    long = scale_scores_long(scores)
    chosen = long[long["scale"] == scale]
    if chosen.empty:
        raise ValueError(
            f"no scores for scale {scale!r}; scales present: {sorted(long['scale'].unique())}"
        )
    frame = chosen.rename(columns={"score": scale})
    return plot_cell_bars(
        frame,
        scale,
        tukey=tukey,
        tukey_measure=scale,
        ax=ax,
        ylabel=f"{label(SCALE_TITLES, scale)} score (1-7)" + SCALE_NOTES.get(scale, ""),
        title=f"Questionnaire: {label(SCALE_TITLES, scale).lower()} scale",
        legend=legend,
        ylim=(0.0, LIKERT_RANGE[1]),
    )


def plot_away_figure(
    measures: pd.DataFrame,
    scores: pd.DataFrame | None,
    *,
    tukey: pd.DataFrame | None = None,
    scale: str = "undoing",
    axes: Mapping[str, Axes] | None = None,
) -> dict[str, Axes]:
    """Fig. 7: CupAway (top left), TableAway (bottom left) and the ``scale`` scores (right).

    axes: a mapping with keys "cup", "table" and "scale", or None for a new figure. With
    ``scores`` None the right panel is left out. Returns the mapping of Axes.
    """
    for column in ("CupAway", "TableAway"):
        if column not in measures.columns:
            raise ValueError(f"measures frame lacks {column!r} needed for Fig. 7")
    with paper_style():
        own_figure = axes is None
        if axes is None:
            figure = Figure(figsize=(FIGURE_WIDTH_IN, 4.4), layout="constrained")
            if scores is None:
                axes = dict(zip(("cup", "table"), figure.subplots(2, 1), strict=True))
            else:
                axes = figure.subplot_mosaic([["cup", "scale"], ["table", "scale"]])
        plot_cell_bars(measures, "CupAway", tukey=tukey, ax=axes["cup"], legend=False)
        plot_cell_bars(measures, "TableAway", tukey=tukey, ax=axes["table"], legend=False)
        if scores is not None:
            plot_likert_scale(scores, scale=scale, tukey=tukey, ax=axes["scale"], legend=False)
        strategy_legend(axes["cup"], figure_level=own_figure)
    return dict(axes)
