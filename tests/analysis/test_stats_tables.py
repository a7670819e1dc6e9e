"""Rendering of the statistics tables: APA sentences, Markdown, LaTeX, full-precision CSV."""

import numpy as np
import pandas as pd
import pytest
from _r_reference import R_DIR, dataset, questionnaire

from analysis.tables import (
    apa_sentence,
    format_df,
    format_p,
    measure_columns,
    rendered,
    stats_markdown,
    study_tables,
    to_latex,
    to_markdown,
    write_tables,
)


def test_apa_sentence_of_the_papers_dot_final_result():
    f = 29.86
    row = {
        "measure": "DotFinal",
        "effect": "strategy",
        "df1": 1.0,
        "df2": 81.0,
        "F": f,
        "p": 2.3e-7,
        "np2": f / (f + 81),
    }
    assert apa_sentence(row) == (
        "DotFinal, strategy: F(1, 81) = 29.86, p < .001, partial eta squared = .27"
    )
    row.update(F=5.09, df2=33.0, p=0.0309, np2=5.09 / 38.09)
    assert apa_sentence(row).endswith("F(1, 33) = 5.09, p = .031, partial eta squared = .13")


@pytest.mark.parametrize(
    ("p", "text"),
    [
        (0.0, "< .001"),
        (0.000999, "< .001"),
        (0.001, ".001"),
        (0.0495, ".050"),
        (0.5, ".500"),
        (1.0, "1.000"),
    ],
)
def test_format_p(p, text):
    assert format_p(p) == text


def test_format_df():
    assert format_df(81.0) == "81"
    assert format_df(74.5312) == "74.53"


def test_markdown_and_latex():
    frame = pd.DataFrame(
        {
            "measure": ["Cup_Diff"],
            "effect": ["strategy:task"],
            "df1": [1.0],
            "df2": [80.25],
            "F": [3.14159],
            "p": [0.04321],
            "np2": [0.0377],
        }
    )
    md = to_markdown(frame)
    assert md.splitlines()[0] == "| measure | effect | df1 | df2 | F | p | np2 |"
    assert md.splitlines()[2] == "| Cup_Diff | strategy:task | 1 | 80.25 | 3.14 | .043 | .04 |"
    tex = to_latex(frame)
    assert "\\begin{tabular}{llrrrrr}" in tex
    assert "Cup\\_Diff & strategy:task & 1 & 80.25 & 3.14 & .043 & .04 \\\\" in tex
    assert rendered(pd.DataFrame({"alpha": [np.nan]}))["alpha"][0] == "--"


def test_measure_columns_skip_keys():
    frame = pd.DataFrame(
        {
            "participant": [1],
            "strategy": ["a"],
            "task": ["b"],
            "trial": [1],
            "DotFinal": [0.5],
            "note": ["x"],
            "CupAway": [3],
        }
    )
    assert measure_columns(frame) == ["DotFinal", "CupAway"]


def test_write_tables_round_trip(tmp_path):
    answers = pd.read_csv(R_DIR / "likert.csv")
    trials = dataset("objective").assign(Constant=1.0)
    with pytest.warns(UserWarning, match="Constant has no variance"):
        tables = study_tables(trials, answers, questionnaire())
    write_tables(tables, tmp_path)
    back = pd.read_csv(tmp_path / "anova.csv")
    pd.testing.assert_frame_equal(back, tables.anova, check_exact=True, check_dtype=False)
    text = stats_markdown(tables)
    assert text == (tmp_path / "stats.md").read_text()
    sentences = [line for line in text.splitlines() if ": F(" in line]
    assert len(sentences) == len(tables.anova) == 7 * 3
    assert "Constant" not in set(tables.anova["measure"])
    assert (tmp_path / "scale_scores.csv").is_file()
