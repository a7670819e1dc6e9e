"""Table 1: the questionnaire's items grouped by scale with each scale's Cronbach's alpha,
as a tidy frame, Markdown, HTML, and a matplotlib figure.

Items come from the protocol (``[[questionnaire.items]]``: id, text, scale, reverse);
alphas from ``analysis.stats`` reliability rows (scale, items, n, alpha, ci_low, ci_high)."""

from __future__ import annotations

import html
import textwrap
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from analysis.figures.style import FIGURE_WIDTH_IN, label, paper_style

TABLE1_COLUMNS: tuple[str, ...] = ("scale", "id", "text", "reverse", "alpha", "ci_low", "ci_high")
SCALE_NAMES: dict[str, str] = {
    "success": "Success",
    "correct_update": "Correct update",
    "undoing": "Undoing",
    "undo_ease": "Undo ease",
}


def items_frame(items: pd.DataFrame | Iterable[object]) -> pd.DataFrame:
    """Questionnaire items as a frame with columns id, text, scale, reverse (input order).

    items: a frame with those columns, a ``Questionnaire``, or mappings / objects with those
    keys or attributes (e.g. the protocol's parsed items).
    """
    if isinstance(items, pd.DataFrame):
        frame = items.copy()
    else:
        # A ``study.questionnaire.items.Questionnaire`` holds its items in ``.items``.
        inner = getattr(items, "items", None)
        if isinstance(inner, (tuple, list)):
            items = inner
        rows = []
        for item in items:
            if isinstance(item, Mapping):
                rows.append({key: item.get(key) for key in ("id", "text", "scale", "reverse")})
            else:
                rows.append(
                    {key: getattr(item, key, None) for key in ("id", "text", "scale", "reverse")}
                )
        frame = pd.DataFrame(rows, columns=["id", "text", "scale", "reverse"])
    missing = [
        c for c in ("id", "text", "scale") if c not in frame.columns or frame[c].isna().any()
    ]
    if missing:
        raise ValueError(f"questionnaire items need id, text and scale; missing {missing}")
    if "reverse" not in frame.columns:
        frame["reverse"] = False
    frame["reverse"] = frame["reverse"].fillna(False).astype(bool)
    return frame[["id", "text", "scale", "reverse"]].reset_index(drop=True)


def items_from_protocol(path: Path | str) -> pd.DataFrame:
    """The ``[[questionnaire.items]]`` of a protocol TOML file as an ``items_frame``."""
    path = Path(path)
    with path.open("rb") as stream:
        data = tomllib.load(stream)
    try:
        items = data["questionnaire"]["items"]
    except KeyError as error:
        raise ValueError(f"{path}: no [[questionnaire.items]] table") from error
    return items_frame(items)


def table1_frame(
    items: pd.DataFrame | Iterable[object], reliability: pd.DataFrame | None
) -> pd.DataFrame:
    """One row per item in scale order (first appearance), with its scale's alpha and CI.

    Returns columns ``TABLE1_COLUMNS``; alpha is NaN for scales without one (one-item scales
    or no reliability row).
    """
    frame = items_frame(items)
    order = list(dict.fromkeys(frame["scale"]))
    frame["scale_rank"] = frame["scale"].map({scale: k for k, scale in enumerate(order)})
    frame = frame.sort_values("scale_rank", kind="stable").drop(columns="scale_rank")
    stats = pd.DataFrame(columns=["scale", "alpha", "ci_low", "ci_high"])
    if reliability is not None and not reliability.empty:
        if "scale" not in reliability.columns or "alpha" not in reliability.columns:
            raise ValueError("reliability frame needs columns scale and alpha")
        stats = reliability.reindex(columns=["scale", "alpha", "ci_low", "ci_high"])
    merged = frame.merge(stats, on="scale", how="left")
    for column in ("alpha", "ci_low", "ci_high"):
        merged[column] = pd.to_numeric(merged[column], errors="coerce")
    return merged[list(TABLE1_COLUMNS)].reset_index(drop=True)


def format_alpha(alpha: float) -> str:
    """Alpha in APA form (no leading zero, two decimals), "-" when there is none."""
    if alpha is None or not np.isfinite(alpha):
        return "-"
    text = f"{alpha:.2f}"
    return text.replace("0.", ".", 1) if text.startswith(("0.", "-0.")) else text


def _groups(table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    return [(scale, table[table["scale"] == scale]) for scale in dict.fromkeys(table["scale"])]


def _item_text(row: pd.Series) -> str:
    suffix = " (reverse-coded)" if row["reverse"] else ""
    return f"{row['id']}: {row['text']}{suffix}"


def table1_markdown(table: pd.DataFrame) -> str:
    """GitHub-flavoured Markdown of a ``table1_frame``; scale and alpha on each group's first
    row."""
    lines = ["| Scale | Likert question | Cronbach's α |", "| --- | --- | --- |"]
    for scale, rows in _groups(table):
        for k, (_, row) in enumerate(rows.iterrows()):
            first = k == 0
            lines.append(
                f"| {label(SCALE_NAMES, scale) if first else ''} | "
                f"{_item_text(row).replace('|', '/')} | "
                f"{format_alpha(row['alpha']) if first else ''} |"
            )
    return "\n".join(lines) + "\n"


def table1_html(table: pd.DataFrame) -> str:
    """An HTML ``<table class="table1">`` of a ``table1_frame``; scale and alpha cells span
    each group's rows."""
    out = [
        '<table class="table1">',
        "<thead><tr><th>Scale</th><th>Likert question</th><th>Cronbach's α</th>"
        "<th>95% CI</th></tr></thead>",
        "<tbody>",
    ]
    for scale, rows in _groups(table):
        span = len(rows)
        for k, (_, row) in enumerate(rows.iterrows()):
            cells = []
            if k == 0:
                alpha = row["alpha"]
                ci = (
                    f"[{format_alpha(row['ci_low'])}, {format_alpha(row['ci_high'])}]"
                    if np.isfinite(alpha)
                    else "-"
                )
                cells.append(
                    f'<th rowspan="{span}" scope="rowgroup">'
                    f"{html.escape(label(SCALE_NAMES, scale))}</th>"
                )
                cells.append(f"<td>{html.escape(_item_text(row))}</td>")
                cells.append(f'<td rowspan="{span}" class="num">{format_alpha(alpha)}</td>')
                cells.append(f'<td rowspan="{span}" class="num">{html.escape(ci)}</td>')
            else:
                cells.append(f"<td>{html.escape(_item_text(row))}</td>")
            out.append("<tr>" + "".join(cells) + "</tr>")
    out += ["</tbody>", "</table>"]
    return "\n".join(out) + "\n"


def plot_table1(table: pd.DataFrame, *, ax: Axes | None = None, wrap: int = 70) -> Axes:
    """Table 1 drawn as a matplotlib table (axis hidden); returns the Axes.

    Item texts are wrapped at ``wrap`` characters; scale and alpha appear on each group's
    first row, and a rule separates the groups.
    """
    with paper_style():
        wrapped = [textwrap.fill(_item_text(row), wrap) for _, row in table.iterrows()]
        heights = [text.count("\n") + 1 for text in wrapped]
        if ax is None:
            figure = Figure(
                figsize=(FIGURE_WIDTH_IN, 0.4 + 0.17 * (sum(heights) + 0.6 * len(heights))),
                layout="constrained",
            )
            ax = figure.add_subplot()
        ax.set_axis_off()
        cells = []
        first_rows = []
        row_index = 0
        for scale, rows in _groups(table):
            for k, (_, row) in enumerate(rows.iterrows()):
                cells.append(
                    [
                        label(SCALE_NAMES, scale) if k == 0 else "",
                        wrapped[row_index],
                        format_alpha(row["alpha"]) if k == 0 else "",
                    ]
                )
                if k == 0:
                    first_rows.append(row_index + 1)  # +1: the header row
                row_index += 1
        drawn = ax.table(
            cellText=cells,
            colLabels=["Scale", "Likert question", "Cronbach's α"],
            colWidths=[0.16, 0.70, 0.14],
            cellLoc="left",
            colLoc="left",
            loc="upper center",
            edges="",
        )
        drawn.auto_set_font_size(False)
        drawn.set_fontsize(8)
        unit = 1.0 / (sum(heights) + 0.6 * len(heights) + 1.5)
        for (r, c), cell in drawn.get_celld().items():
            lines = 1.5 if r == 0 else heights[r - 1] + 0.6
            cell.set_height(unit * lines)
            if r == 0:
                cell.visible_edges = "B"
                cell.set_text_props(fontweight="bold")
            elif r in first_rows and r != 1:
                cell.visible_edges = "T"
            if c == 2:
                cell.get_text().set_horizontalalignment("center")
            cell.set_edgecolor("black")
            cell.set_linewidth(0.6)
    return ax
