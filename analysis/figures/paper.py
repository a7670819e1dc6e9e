"""Every figure of the paper's user study (Fig. 5, 6, 7 and Table 1) written from one
study's frames. ``phri report`` and ``phri figures`` call ``write_paper_figures``; the 2-D
simulation's Fig. 2 and 3 come from ``analysis.figures.sim2d``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.figures.away import plot_away_figure
from analysis.figures.dot_over_time import plot_dot_figure
from analysis.figures.style import save_figure
from analysis.figures.table1 import plot_table1, table1_frame, table1_html, table1_markdown
from analysis.figures.weights import plot_final_weights

# In the paper's order (the report shows figures in this order).
FIGURE_NAMES: dict[str, str] = {
    "fig2_sim2d_optimal": "Fig. 2: 2-D simulation, optimal human",
    "fig3_sim2d_noisy": "Fig. 3: 2-D simulation, noisy human",
    "fig5_final_weights": "Fig. 5: final learned weights",
    "fig6_dot_over_time": "Fig. 6: theta(t) . theta* over the trial",
    "fig7_away_undoing": "Fig. 7: updates away from theta* and the undoing scale",
    "table1_questionnaire": "Table 1: questionnaire items and Cronbach's alpha",
}


@dataclass(frozen=True)
class StudyFrames:
    """What the study figures are drawn from (all tidy frames, documented columns).

    measures: ``analysis.metrics.measures_frame`` (one row per trial);
    theta_series: ``analysis.metrics.theta_series`` (long, per 0.1 s bin) or None;
    scale_scores: questionnaire scale scores (``analysis.stats.score_scales``: participant,
    strategy, task, one column per scale; or long scale/score) or None;
    tukey, reliability: ``analysis.stats`` rows or None; items: the questionnaire (a
    ``Questionnaire``, its items, or an items frame) or None;
    ideal_dot: theta* . theta* per task (dashed line of Fig. 6) or None.
    """

    measures: pd.DataFrame
    theta_series: pd.DataFrame | None = None
    scale_scores: pd.DataFrame | None = None
    tukey: pd.DataFrame | None = None
    reliability: pd.DataFrame | None = None
    items: object | None = None
    ideal_dot: Mapping[str, float] | None = None


def ideal_dot_by_task(theta_star: Mapping[str, np.ndarray]) -> dict[str, float]:
    """theta* . theta* per task: the largest dot product theta . theta* at theta = theta*."""
    return {task: float(np.dot(v, v)) for task, v in theta_star.items()}


def write_paper_figures(frames: StudyFrames, out_dir: Path | str) -> dict[str, tuple[Path, ...]]:
    """Write Fig. 5, 6, 7 and Table 1 (PNG + PDF; Table 1 also .md and .html) to ``out_dir``.

    A figure whose input is missing (no theta series, no questionnaire) is skipped, not
    faked. Returns {figure name: paths}, names from ``FIGURE_NAMES``.
    """
    out = Path(out_dir)
    written: dict[str, tuple[Path, ...]] = {}
    axes = plot_final_weights(frames.measures, tukey=frames.tukey)
    written["fig5_final_weights"] = save_figure(axes[0].figure, out, "fig5_final_weights")
    if frames.theta_series is not None and not frames.theta_series.empty:
        axes = plot_dot_figure(frames.theta_series, ideal=_dict_or_none(frames.ideal_dot))
        written["fig6_dot_over_time"] = save_figure(axes[0].figure, out, "fig6_dot_over_time")
    panels = plot_away_figure(frames.measures, frames.scale_scores, tukey=frames.tukey)
    written["fig7_away_undoing"] = save_figure(panels["cup"].figure, out, "fig7_away_undoing")
    if frames.items is not None:
        table = table1_frame(frames.items, frames.reliability)
        ax = plot_table1(table)
        png, pdf = save_figure(ax.figure, out, "table1_questionnaire")
        markdown = out / "table1_questionnaire.md"
        markdown.write_text(table1_markdown(table), encoding="utf-8")
        html_path = out / "table1_questionnaire.html"
        html_path.write_text(table1_html(table), encoding="utf-8")
        written["table1_questionnaire"] = (png, pdf, markdown, html_path)
    return written


def _dict_or_none(mapping: Mapping[str, float] | None) -> dict[str, float] | None:
    return None if mapping is None else dict(mapping)
