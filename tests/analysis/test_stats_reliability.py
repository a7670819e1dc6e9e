"""Questionnaire scoring and Cronbach's alpha against psych::alpha / psych::alpha.ci."""

import numpy as np
import pandas as pd
import pingouin
import pytest
from _r_reference import R_DIR, questionnaire, reference

from analysis.stats import cronbach_alpha, reverse_code, scale_reliability, score_scales


def test_alpha_matches_psych():
    answers = pd.read_csv(R_DIR / "likert.csv")
    ours = scale_reliability(answers, questionnaire()).set_index("scale")
    ref = reference("reliability")
    for row in ref.itertuples():
        got = ours.loc[row.scale]
        assert got["n"] == row.n == 48
        assert got["alpha"] == pytest.approx(row.alpha, abs=1e-9)
        assert got["ci_low"] == pytest.approx(row.ci_low, abs=1e-9)
        assert got["ci_high"] == pytest.approx(row.ci_high, abs=1e-9)
    # The one-item scale is reported as such, without alpha.
    assert ours.loc["success", "items"] == "Q1"
    assert np.isnan(ours.loc["success", "alpha"])
    assert "success" not in set(ref["scale"])


def test_alpha_hand_computed_and_pingouin():
    x = np.array([[1, 2, 2], [2, 3, 3], [4, 4, 5], [5, 6, 5]], dtype=float)
    # item variances 3.333.., 2.916.., 2.25; total scores 5, 8, 13, 16 -> variance 73/3.
    item_var = 10 / 3 + 35 / 12 + 9 / 4
    expected = 1.5 * (1 - item_var / (73 / 3))  # = 0.97603
    alpha, low, high = cronbach_alpha(x)
    assert alpha == pytest.approx(expected, abs=1e-12)
    assert low < alpha < high
    assert alpha == pytest.approx(pingouin.cronbach_alpha(pd.DataFrame(x))[0], abs=1e-12)


def test_reverse_coding_and_scale_means():
    q = questionnaire()
    answers = pd.DataFrame(
        [["P01", "all_at_once", "one_feature", 5, 6, 2, 4, 1, 3, 3, 6, 7, 2]],
        columns=["participant", "strategy", "task", *q.item_ids],
    )
    coded = reverse_code(answers, q)
    assert coded.loc[0, "Q3"] == 6 and coded.loc[0, "Q5"] == 7 and coded.loc[0, "Q9"] == 1
    assert coded.loc[0, "Q2"] == 6  # not reversed
    scores = score_scales(answers, q)
    assert list(scores.columns) == [
        "participant",
        "strategy",
        "task",
        "success",
        "correct_update",
        "undoing",
        "undo_ease",
    ]
    assert scores.loc[0, "success"] == 5
    assert scores.loc[0, "correct_update"] == pytest.approx((6 + 6 + 4 + 7) / 4)
    assert scores.loc[0, "undoing"] == pytest.approx(4.0)
    assert scores.loc[0, "undo_ease"] == pytest.approx((1 + 2) / 2)


def test_alpha_needs_two_items():
    with pytest.raises(ValueError, match="k >= 2"):
        cronbach_alpha(np.ones((5, 1)))
