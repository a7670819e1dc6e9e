"""The paper's statistics from the authors' own data, by analysis.stats, against R
(tests/importers/r/iact_reference.R and the numbers it printed): the block model and Tukey
HSD on the authors' 72-row measures table and on our import of the same trials, and the
questionnaire statistics on all 12 participants' answers."""

import warnings
from pathlib import Path

import pandas as pd
import pytest
from iact_data import EXPERIMENTAL, needs_data

from analysis.iact_measures import analysed_measures, iact_measures_frame
from analysis.load import load_sessions
from analysis.stats import factorial_anova, scale_reliability, score_scales, tukey_hsd

pytestmark = needs_data
R_DIR = Path(__file__).parent / "r"
STRATEGY = {"A": "all_at_once", "B": "one_at_a_time"}
TASK = {"T1": "one_feature", "T2": "two_feature", 1: "one_feature", 2: "two_feature"}


def r_table(name: str) -> pd.DataFrame:
    return pd.read_csv(R_DIR / f"iact_{name}_ref.csv")


def authors_objective() -> pd.DataFrame:
    table = pd.read_csv(EXPERIMENTAL / "metrics_obj.csv")
    return table.assign(strategy=table["method"].map(STRATEGY), task=table["task"].map(TASK))


def check_anova(frame: pd.DataFrame, measures, *, rtol: float) -> None:
    reference = r_table("anova").set_index(["measure", "effect"])
    for measure in measures:
        ours = factorial_anova(frame, measure, method="block").set_index("effect")
        for effect, row in ours.iterrows():
            expected = reference.loc[(measure, effect)]
            assert row["df2"] == expected["df2"]
            assert row["F"] == pytest.approx(expected["F"], rel=rtol), (measure, effect)
            assert row["p"] == pytest.approx(expected["p"], rel=1e-6, abs=1e-14)


def test_block_model_on_the_authors_table_equals_r():
    frame = authors_objective()
    measures = analysed_measures(frame)
    assert len(measures) == 24
    check_anova(frame, measures, rtol=1e-9)


def test_tukey_on_the_authors_dotfinal_equals_r():
    ours = tukey_hsd(authors_objective(), "DotFinal", method="block")
    reference = r_table("tukey").query("measure == 'DotFinal'")
    assert len(ours) == len(reference) == 6
    for _, row in ours.iterrows():
        # emmeans may name a pair the other way round: then the difference changes sign.
        same = reference[(reference["group1"] == row["group1"])
                         & (reference["group2"] == row["group2"])]
        flipped = reference[(reference["group1"] == row["group2"])
                            & (reference["group2"] == row["group1"])]
        expected, sign = (same, 1.0) if len(same) else (flipped, -1.0)
        assert len(expected) == 1
        assert row["estimate"] == pytest.approx(sign * expected["estimate"].iloc[0], rel=1e-9)
        # R's ptukey (emmeans) is accurate to about 1e-10 absolute in the far tail.
        assert row["p_tukey"] == pytest.approx(expected["p_tukey"].iloc[0], rel=1e-5,
                                               abs=1e-9)


def test_our_import_gives_the_same_statistics(whole_study):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = load_sessions(whole_study[1])
    frame = iact_measures_frame(study.trial_logs)
    exact = [m for m in analysed_measures(frame)
             if m not in ("CupDiffFinal", "TableDiffFinal", "RegretFinal")]
    check_anova(frame, exact, rtol=1e-7)
    check_anova(frame, ["CupDiffFinal", "TableDiffFinal", "RegretFinal"], rtol=1e-6)
    # The questionnaire: all 12 participants' answers, F(1, 33) and alpha as the paper's.
    scores = score_scales(study.answers, study.questionnaire)
    reference = r_table("anova").set_index(["measure", "effect"])
    for scale in ("correct_update", "undoing", "undo_ease"):
        row = factorial_anova(scores, scale, method="block").set_index("effect")
        assert row.loc["strategy", "df2"] == 33
        assert row.loc["strategy", "F"] == pytest.approx(
            reference.loc[(scale, "strategy"), "F"], rel=1e-9)
    reliability = scale_reliability(study.answers, study.questionnaire).set_index("scale")
    expected = r_table("reliability").set_index("scale")["alpha"]
    for scale in ("correct_update", "undoing", "undo_ease"):
        assert reliability.loc[scale, "alpha"] == pytest.approx(expected[scale], rel=1e-9)
    # The paper's printed numbers (some cut, some rounded to two decimals), to that precision.
    f = {s: factorial_anova(scores, s, method="block").set_index("effect").loc["strategy", "F"]
         for s in ("correct_update", "undoing")}
    assert abs(f["correct_update"] - 5.09) < 0.01 and abs(f["undoing"] - 10.35) < 0.01
    assert abs(reliability.loc["correct_update", "alpha"] - 0.84) < 0.01
    assert abs(reliability.loc["undoing", "alpha"] - 0.93) < 0.01
    # Table 1 prints .66 for undo ease; these answers give .797.
    assert reliability.loc["undo_ease", "alpha"] == pytest.approx(0.797, abs=5e-4)
