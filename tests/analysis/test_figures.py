"""The paper's figures from synthetic frames: the values drawn are the frames' means and
standard errors, Tukey brackets sit where the Tukey rows say, axes are labelled, every plot
function draws into a given Axes and returns it, and files are written as PNG + PDF."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest
from figures_synthetic import ITEMS, measures, reliability, scale_scores, theta_series, tukey
from matplotlib.collections import PolyCollection
from matplotlib.container import BarContainer, ErrorbarContainer
from matplotlib.figure import Figure

from analysis.figures import away, dot_over_time, style, table1, weights
from analysis.figures.paper import StudyFrames, ideal_dot_by_task, write_paper_figures


@pytest.fixture
def frames() -> dict[str, pd.DataFrame]:
    rng = np.random.default_rng(7)
    return {
        "measures": measures(rng),
        "series": theta_series(rng),
        "scores": scale_scores(rng),
        "tukey": tukey(),
        "reliability": reliability(),
    }


def _bars(ax) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """strategy -> (bar x centres, heights, half error-bar lengths) read back from the Axes."""
    out = {}
    bars = {c.get_label(): c for c in ax.containers if isinstance(c, BarContainer)}
    errors = {c.get_label(): c for c in ax.containers if isinstance(c, ErrorbarContainer)}
    for strategy, container in bars.items():
        x = np.array([p.get_x() + p.get_width() / 2 for p in container.patches])
        heights = np.array([p.get_height() for p in container.patches])
        segments = errors[f"{strategy} SE"].lines[2][0].get_segments()
        half = np.array([(seg[1][1] - seg[0][1]) / 2 for seg in segments])
        centres = np.array([(seg[1][1] + seg[0][1]) / 2 for seg in segments])
        np.testing.assert_allclose(centres, heights)  # error bars sit on the bar tops
        np.testing.assert_allclose([seg[0][0] for seg in segments], x)
        out[strategy] = (x, heights, half)
    return out


def _expected(frame: pd.DataFrame, value: str, strategy: str) -> tuple[np.ndarray, np.ndarray]:
    """Hand-computed mean and SE = sample sd / sqrt(n) per task, tasks in protocol order."""
    means, ses = [], []
    for task in ("one_feature", "two_feature"):
        values = frame.loc[(frame.strategy == strategy) & (frame.task == task), value].to_numpy()
        means.append(values.sum() / values.size)
        ses.append(np.sqrt(((values - values.mean()) ** 2).sum() / (values.size - 1) / values.size))
    return np.array(means), np.array(ses)


def test_cell_summary_matches_hand_computed_mean_and_se():
    frame = pd.DataFrame(
        {"strategy": ["a", "a", "a", "b"], "task": ["t"] * 4, "v": [1.0, 2.0, 6.0, np.nan]}
    )
    summary = style.cell_summary(frame, "v", by=("strategy", "task"))
    row = summary.iloc[0]
    assert row["mean"] == pytest.approx(3.0)
    assert row["se"] == pytest.approx(np.sqrt(7.0) / np.sqrt(3.0))  # sd = sqrt(7)
    assert row["n"] == 3
    assert len(summary) == 1  # the all-missing cell has no mean to draw


def test_fig5_bars_equal_frame_means_and_standard_errors(frames):
    axes = weights.plot_final_weights(frames["measures"], tukey=frames["tukey"])
    assert len(axes) == 3
    for ax, measure in zip(axes, weights.FIG5_MEASURES, strict=True):
        drawn = _bars(ax)
        assert set(drawn) == {"all_at_once", "one_at_a_time"}
        for strategy, (_, heights, half) in drawn.items():
            mean, se = _expected(frames["measures"], measure, strategy)
            np.testing.assert_allclose(heights, mean, rtol=1e-12)
            np.testing.assert_allclose(half, se, rtol=1e-9)
        assert ax.get_ylabel() and ax.get_title()
        assert [t.get_text() for t in ax.get_xticklabels()] == [
            style.TASK_LABELS["one_feature"],
            style.TASK_LABELS["two_feature"],
        ]
    legend = axes[0].figure.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == ["All-at-once", "One-at-a-time"]


def test_tukey_brackets_follow_the_tukey_rows(frames):
    ax = weights.plot_cell_bars(frames["measures"], "DotFinal", tukey=frames["tukey"])
    markers = {t.get_gid().split(":")[1]: t.get_text() for t in ax.texts if t.get_gid()}
    # p = .2 on task 1, p = .0004 on task 2; the cross-task pair (p = 1e-6) is not drawn.
    assert markers == {"one_feature": "n.s.", "two_feature": "***"}
    brackets = [line for line in ax.lines if (line.get_gid() or "").startswith("tukey:")]
    assert len(brackets) == 2
    drawn = _bars(ax)
    for line in brackets:
        task = line.get_gid().split(":")[1]
        j = ("one_feature", "two_feature").index(task)
        xs, ys = line.get_data()
        # The bracket spans exactly the two bars of its task and clears both error bars.
        assert sorted({xs[0], xs[-1]}) == sorted(d[0][j] for d in drawn.values())
        assert min(ys) > max(d[1][j] + d[2][j] for d in drawn.values())
        assert max(ys) < ax.get_ylim()[1]


def test_no_tukey_frame_means_no_brackets(frames):
    ax = weights.plot_cell_bars(frames["measures"], "DotFinal")
    assert not [t for t in ax.texts if t.get_gid()]


@pytest.mark.parametrize(
    ("p", "stars"), [(0.0009, "***"), (0.009, "**"), (0.049, "*"), (0.05, "n.s."), (0.7, "n.s.")]
)
def test_significance_stars(p, stars):
    assert style.significance_stars(p) == stars


def test_plot_functions_draw_into_given_axes_and_return_them(frames):
    figure = Figure()
    given = list(figure.subplots(2, 4).ravel())
    assert weights.plot_cell_bars(frames["measures"], "CupAway", ax=given[0]) is given[0]
    returned = weights.plot_final_weights(frames["measures"], axes=given[1:4])
    assert all(a is b for a, b in zip(returned, given[1:4], strict=True))
    line_ax = dot_over_time.plot_dot_over_time(frames["series"], task="two_feature", ax=given[4])
    assert line_ax is given[4]
    assert away.plot_likert_scale(frames["scores"], ax=given[5]) is given[5]
    panels = away.plot_away_figure(
        frames["measures"],
        frames["scores"],
        axes={"cup": given[6], "table": given[7], "scale": given[0]},
    )
    assert panels["cup"] is given[6] and panels["table"] is given[7]
    table = table1.table1_frame(ITEMS, frames["reliability"])
    other = Figure().add_subplot()
    assert table1.plot_table1(table, ax=other) is other


def test_fig6_lines_and_bands_equal_per_bin_mean_and_se(frames):
    series = frames["series"]
    axes = dot_over_time.plot_dot_figure(series, ideal={"one_feature": 1.0, "two_feature": 2.0})
    assert len(axes) == 2
    for ax, task in zip(axes, ("one_feature", "two_feature"), strict=True):
        assert ax.get_xlabel() == "Time in trial (s)"
        assert "theta" in ax.get_ylabel()
        lines = {line.get_label(): line for line in ax.lines}
        bands = {c.get_label(): c for c in ax.collections if isinstance(c, PolyCollection)}
        for strategy in ("all_at_once", "one_at_a_time"):
            cell = series[(series.task == task) & (series.strategy == strategy)]
            grouped = cell.groupby("t")["dot"]
            mean = grouped.mean().to_numpy()
            se = (grouped.std(ddof=1) / np.sqrt(grouped.count())).to_numpy()
            np.testing.assert_allclose(lines[strategy].get_ydata(), mean, rtol=1e-12)
            np.testing.assert_allclose(lines[strategy].get_xdata(), grouped.mean().index)
            vertices = bands[f"{strategy} SE"].get_paths()[0].vertices
            top = np.interp(grouped.mean().index, *_upper_edge(vertices))
            np.testing.assert_allclose(top, mean + se, rtol=1e-9)
        ideal = [line for line in ax.lines if line.get_label() == "ideal"]
        assert ideal[0].get_ydata()[0] == (1.0 if task == "one_feature" else 2.0)
    legend = axes[0].figure.legends[0]
    assert [t.get_text() for t in legend.get_texts()][:2] == [
        "All-at-once (mean ± SE)",
        "One-at-a-time (mean ± SE)",
    ]


def _upper_edge(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of the upper boundary of a fill_between polygon."""
    x, y = vertices[:, 0], vertices[:, 1]
    order = np.argsort(x, kind="stable")
    frame = pd.DataFrame({"x": x[order], "y": y[order]}).groupby("x")["y"].max()
    return frame.index.to_numpy(), frame.to_numpy()


def test_dot_summary_pools_bins_that_differ_by_rounding_noise():
    frame = pd.DataFrame(
        {
            "strategy": ["a", "a"],
            "task": ["t", "t"],
            "t": [0.30000000000000004, 0.3],
            "dot": [1.0, 3.0],
        }
    )
    summary = dot_over_time.dot_summary(frame)
    assert len(summary) == 1
    assert summary["mean"].iloc[0] == 2.0
    assert summary["se"].iloc[0] == pytest.approx(1.0)  # sd sqrt(2) / sqrt(2)


def test_fig7_panels_values_and_likert_axis(frames):
    panels = away.plot_away_figure(frames["measures"], frames["scores"], tukey=frames["tukey"])
    assert set(panels) == {"cup", "table", "scale"}
    for key, measure in (("cup", "CupAway"), ("table", "TableAway")):
        for strategy, (_, heights, half) in _bars(panels[key]).items():
            mean, se = _expected(frames["measures"], measure, strategy)
            np.testing.assert_allclose(heights, mean)
            np.testing.assert_allclose(half, se)
    scores = frames["scores"]
    undoing = scores[scores.scale == "undoing"].rename(columns={"score": "undoing"})
    for strategy, (_, heights, half) in _bars(panels["scale"]).items():
        mean, se = _expected(undoing, "undoing", strategy)
        np.testing.assert_allclose(heights, mean)
        np.testing.assert_allclose(half, se)
    assert panels["scale"].get_ylim()[0] == 0.0
    assert panels["scale"].get_ylim()[1] >= 7.0
    assert "Undoing" in panels["scale"].get_ylabel()
    assert [t.get_text() for t in panels["cup"].figure.legends[0].get_texts()] == [
        "All-at-once",
        "One-at-a-time",
    ]


def test_wide_and_long_scale_scores_plot_the_same(frames):
    long = frames["scores"]
    wide = long.pivot_table(
        index=["participant", "strategy", "task"], columns="scale", values="score"
    ).reset_index()
    a = _bars(away.plot_likert_scale(long, scale="correct_update"))
    b = _bars(away.plot_likert_scale(wide, scale="correct_update"))
    for strategy in a:
        np.testing.assert_allclose(a[strategy][1], b[strategy][1])


def test_unknown_scale_and_missing_columns_are_named(frames):
    with pytest.raises(ValueError, match=r"'nope'.*correct_update"):
        away.plot_likert_scale(frames["scores"], scale="nope")
    with pytest.raises(ValueError, match="DotFinal"):
        weights.plot_final_weights(frames["measures"].drop(columns="DotFinal"))
    with pytest.raises(ValueError, match="dot"):
        dot_over_time.plot_dot_figure(frames["series"].drop(columns="dot"))


def test_table1_markdown_html_and_figure(frames):
    table = table1.table1_frame(ITEMS, frames["reliability"])
    assert list(table["scale"]) == [
        "success",
        "correct_update",
        "correct_update",
        "undoing",
        "undoing",
        "undo_ease",
    ]
    markdown = table1.table1_markdown(table)
    lines = markdown.splitlines()
    assert "| Correct update | Q2: " in lines[3] and lines[3].endswith("| .84 |")
    assert lines[4].startswith("|  | Q3: ") and "(reverse-coded)" in lines[4]
    assert "| Undoing | Q6: " in lines[5] and lines[5].endswith("| .93 |")
    assert lines[2].endswith("| - |")  # one-item scale: no alpha
    page = table1.table1_html(table)
    assert "&lt;because&gt;" in page and "<because>" not in page
    assert page.count('rowspan="2"') == 3 * 2  # scale, alpha and CI cells of both 2-item scales
    assert "[.85, .97]" in page
    ax = table1.plot_table1(table)
    texts = [cell.get_text().get_text() for cell in ax.tables[0].get_celld().values()]
    assert ".84" in texts and ".93" in texts and "Cronbach's α" in texts


def test_table1_reads_the_protocol_questionnaire():
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"
    items = table1.items_from_protocol(path)
    assert list(items["id"]) == [f"Q{k}" for k in range(1, 11)]
    assert set(items["scale"]) == {"success", "correct_update", "undoing", "undo_ease"}


def test_format_alpha():
    assert table1.format_alpha(0.8412) == ".84"
    assert table1.format_alpha(float("nan")) == "-"
    assert table1.format_alpha(-0.25) == "-.25"


def test_write_paper_figures_writes_png_and_pdf(frames, tmp_path):
    study = StudyFrames(
        measures=frames["measures"],
        theta_series=frames["series"],
        scale_scores=frames["scores"],
        tukey=frames["tukey"],
        reliability=frames["reliability"],
        items=ITEMS,
        ideal_dot=ideal_dot_by_task(
            {"one_feature": np.array([0.0, 1.0]), "two_feature": np.array([1.0, 1.0])}
        ),
    )
    written = write_paper_figures(study, tmp_path / "figs")
    assert set(written) == {
        "fig5_final_weights",
        "fig6_dot_over_time",
        "fig7_away_undoing",
        "table1_questionnaire",
    }
    for paths in written.values():
        suffixes = [p.suffix for p in paths]
        assert suffixes[:2] == [".png", ".pdf"]
        assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert paths[1].read_bytes()[:5] == b"%PDF-"
        assert paths[0].stat().st_size > 10_000
    # Same frames, same PDF bytes: no timestamps in the files (one figure is enough: they
    # share save_figure).
    axes = weights.plot_final_weights(study.measures, tukey=study.tukey)
    _, again = style.save_figure(axes[0].figure, tmp_path / "again", "fig5_final_weights")
    assert again.read_bytes() == written["fig5_final_weights"][1].read_bytes()


def test_figures_without_questionnaire_or_series_are_skipped_not_faked(frames, tmp_path):
    written = write_paper_figures(StudyFrames(measures=frames["measures"]), tmp_path)
    assert set(written) == {"fig5_final_weights", "fig7_away_undoing"}


def test_table1_accepts_the_protocols_questionnaire_object(frames):
    from study.questionnaire.items import Questionnaire, QuestionnaireItem

    questionnaire = Questionnaire(items=tuple(QuestionnaireItem(**item) for item in ITEMS))
    from_object = table1.table1_frame(questionnaire, frames["reliability"])
    from_dicts = table1.table1_frame(ITEMS, frames["reliability"])
    pd.testing.assert_frame_equal(from_object, from_dicts)


def _three_strategies(rng: np.random.Generator) -> pd.DataFrame:
    rows = []
    for p in range(6):
        for s, strategy in enumerate(("all_at_once", "one_at_a_time", "bayesian")):
            for t, task in enumerate(("one_feature", "two_feature")):
                for trial in (1, 2):
                    rows.append({"participant": f"P{p}", "strategy": strategy, "task": task,
                                 "trial": trial, "DotFinal": 0.5 + 0.4 * s + 0.3 * t
                                 + rng.normal(0, 0.1)})
    return pd.DataFrame(rows)


def test_three_strategies_share_each_task_and_every_pair_is_bracketed():
    from analysis.stats import tukey_hsd

    frame = _three_strategies(np.random.default_rng(11))
    table = tukey_hsd(frame, "DotFinal")
    ax = weights.plot_cell_bars(frame, "DotFinal", tukey=table)
    drawn = _bars(ax)
    assert list(drawn) == ["all_at_once", "one_at_a_time", "bayesian"]  # protocol order
    for strategy, (_x, heights, _) in drawn.items():
        mean, _ = _expected(frame, "DotFinal", strategy)
        np.testing.assert_allclose(heights, mean, rtol=1e-12)
    # The bars of one task stay inside its slot: no bar reaches the other task's.
    widths = [p.get_width() for c in ax.containers if isinstance(c, BarContainer)
              for p in c.patches]
    right_of_task1 = max(d[0][0] for d in drawn.values()) + max(widths) / 2
    left_of_task2 = min(d[0][1] for d in drawn.values()) - max(widths) / 2
    assert right_of_task1 < left_of_task2
    brackets = [line for line in ax.lines if (line.get_gid() or "").startswith("tukey:")]
    assert len(brackets) == 6  # 3 pairs in each of 2 tasks
    for line in brackets:
        _, task, a, b = line.get_gid().split(":")
        j = ("one_feature", "two_feature").index(task)
        xs, ys = line.get_data()
        assert sorted({xs[0], xs[-1]}) == sorted([drawn[a][0][j], drawn[b][0][j]])
        spanned = [s for s in drawn if drawn[a][0][j] <= drawn[s][0][j] <= drawn[b][0][j]]
        assert min(ys) > max(drawn[s][1][j] + drawn[s][2][j] for s in spanned)
    # Nested brackets do not cross: the wide pair sits above the two narrow ones.
    heights = {line.get_gid(): max(line.get_data()[1]) for line in brackets}
    for task in ("one_feature", "two_feature"):
        wide = heights[f"tukey:{task}:all_at_once:bayesian"]
        assert wide > heights[f"tukey:{task}:all_at_once:one_at_a_time"]
        assert wide > heights[f"tukey:{task}:one_at_a_time:bayesian"]
    assert ax.get_ylim()[1] > max(heights.values())


def test_many_strategies_draw_no_brackets_but_every_bar():
    rng = np.random.default_rng(12)
    frame = pd.concat([_three_strategies(rng),
                       _three_strategies(rng).replace({"all_at_once": "filtered",
                                                       "one_at_a_time": "confidence",
                                                       "bayesian": "one_at_a_time_exact"})])
    ax = weights.plot_cell_bars(frame, "DotFinal", tukey=pd.DataFrame(
        columns=["measure", "group1", "group2", "p_tukey"]))
    assert len(_bars(ax)) == 6
    assert not [line for line in ax.lines if (line.get_gid() or "").startswith("tukey:")]
