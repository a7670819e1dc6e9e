"""``phri stats`` end to end on the R reference data, and its input errors."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from phri import main

R_DIR = Path(__file__).resolve().parents[1] / "analysis" / "r"
OBJECTIVE = R_DIR / "objective.csv"
LIKERT = R_DIR / "likert.csv"
QUESTIONNAIRE = R_DIR / "questionnaire.toml"


def run(*args: object) -> int:
    return main(["stats", *map(str, args)])


def test_writes_tables_that_match_r(tmp_path, capsys):
    out = tmp_path / "out"
    assert (
        run(
            "--trials",
            OBJECTIVE,
            "--likert",
            LIKERT,
            "--questionnaire",
            QUESTIONNAIRE,
            "--out",
            out,
        )
        == 0
    )
    for name in ("anova", "tukey", "reliability"):
        for ext in ("csv", "md", "tex"):
            assert (out / f"{name}.{ext}").is_file()
    anova = pd.read_csv(out / "anova.csv")
    assert list(anova.columns) == ["measure", "effect", "df1", "df2", "F", "p", "np2", "test"]
    # Objective measures then the questionnaire scales (the one-item scale too).
    assert list(dict.fromkeys(anova["measure"])) == [
        "DotFinal",
        "PathLength",
        "CupAway",
        "success",
        "correct_update",
        "undoing",
        "undo_ease",
    ]
    ref = pd.read_csv(R_DIR / "anova_ref.csv")
    ref = ref[(ref.method == "block") & ref.dataset.isin(["objective", "likert"])]
    merged = anova.merge(ref, on=["measure", "effect"], suffixes=("", "_r"))
    assert len(merged) == 21
    np.testing.assert_allclose(merged["F"], merged["F_r"], rtol=1e-6)
    np.testing.assert_allclose(merged["df2"], merged["df2_r"], rtol=1e-6)
    np.testing.assert_allclose(merged["p"], merged["p_r"], atol=1e-6)
    tukey = pd.read_csv(out / "tukey.csv")
    assert list(tukey.columns[:8]) == [
        "measure",
        "group1",
        "group2",
        "estimate",
        "se",
        "df",
        "t",
        "p_tukey",
    ]
    assert len(tukey) == 7 * 6
    rel = pd.read_csv(out / "reliability.csv")
    assert list(rel["scale"]) == ["success", "correct_update", "undoing", "undo_ease"]
    stats_md = (out / "stats.md").read_text()
    row = anova[(anova.measure == "DotFinal") & (anova.effect == "strategy")].iloc[0]
    assert f"DotFinal, strategy: F(1, 81) = {row.F:.2f}, p < .001, partial eta squared = ." in (
        stats_md
    )
    assert "F(1, 33) = " in stats_md
    assert "one item, no alpha" in stats_md
    assert "\\toprule" in (out / "anova.tex").read_text()
    assert "wrote" in capsys.readouterr().out


def test_unbalanced_trials_warn_and_run_the_mixed_model(tmp_path, capsys):
    out = tmp_path / "out"
    assert run("--trials", R_DIR / "objective_unbalanced.csv", "--out", out) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "unbalanced" in err
    anova = pd.read_csv(out / "anova.csv")
    assert set(anova["test"]) == {"lmer_satterthwaite"}
    assert "unbalanced" in (out / "warnings.txt").read_text()


def write(path: Path, frame: pd.DataFrame) -> Path:
    frame.to_csv(path, index=False)
    return path


@pytest.fixture
def objective():
    return pd.read_csv(OBJECTIVE)


@pytest.fixture
def likert():
    return pd.read_csv(LIKERT)


def error_of(capsys, *args) -> str:
    assert run(*args) == 2
    return capsys.readouterr().err


def test_missing_column(tmp_path, capsys, objective):
    path = write(tmp_path / "o.csv", objective.drop(columns="task"))
    err = error_of(capsys, "--trials", path, "--out", tmp_path / "x")
    assert f"{path}: missing column(s) ['task']" in err


def test_non_numeric_measure_names_line_and_column(tmp_path, capsys, objective):
    frame = objective.astype({"PathLength": object})
    frame.loc[6, "PathLength"] = "1,5"
    path = write(tmp_path / "o.csv", frame)
    err = error_of(capsys, "--trials", path, "--out", tmp_path / "x")
    assert f"{path}: line 8, column PathLength: non-numeric value '1,5'" in err


@pytest.mark.parametrize("line", [2, 9])
def test_a_row_longer_than_the_header_is_refused_with_its_line(tmp_path, capsys, objective,
                                                                line):
    # on the first data row pandas would read the extra field as an index column (every
    # value shifted one column left); on a later one it stops with the line
    path = write(tmp_path / "o.csv", objective)
    rows = path.read_text().splitlines()
    rows[line - 1] += ",12"
    path.write_text("\n".join(rows) + "\n")
    err = error_of(capsys, "--trials", path, "--out", tmp_path / "x")
    assert f"{path}: " in err and (f"line {line} has more fields than the header" in err
                                    or f"fields in line {line}, saw 8" in err)
    assert not (tmp_path / "x").exists()


def test_text_column_is_skipped_with_warning(tmp_path, capsys, objective):
    path = write(tmp_path / "o.csv", objective.assign(notes="fine"))
    assert run("--trials", path, "--out", tmp_path / "x") == 0
    assert "column notes is not numeric; not analysed" in capsys.readouterr().err


def test_unknown_level(tmp_path, capsys, objective):
    objective.loc[10, "strategy"] = "one_at_a_tme"
    path = write(tmp_path / "o.csv", objective)
    err = error_of(capsys, "--trials", path, "--out", tmp_path / "x")
    assert f"{path}: line 12, column strategy: unknown level 'one_at_a_tme'" in err


def test_level_spelling_variant(tmp_path, capsys, objective):
    objective.loc[objective.participant == "P03", "task"] = objective.loc[
        objective.participant == "P03", "task"
    ].str.replace("_", "-")
    path = write(tmp_path / "o.csv", objective)
    err = error_of(capsys, "--trials", path, "--out", tmp_path / "x")
    assert "column task: unknown level 'one-feature'" in err or "'two-feature'" in err


def test_duplicate_trial(tmp_path, capsys, objective):
    frame = pd.concat([objective, objective.iloc[[4]]], ignore_index=True)
    path = write(tmp_path / "o.csv", frame)
    err = error_of(capsys, "--trials", path, "--out", tmp_path / "x")
    assert "lines 6, 98: the same participant/strategy/task/trial" in err


def test_likert_out_of_range(tmp_path, capsys, likert):
    likert.loc[3, "Q4"] = 8
    path = write(tmp_path / "l.csv", likert)
    err = error_of(
        capsys, "--likert", path, "--questionnaire", QUESTIONNAIRE, "--out", tmp_path / "x"
    )
    assert f"{path}: line 5, column Q4: '8' is not an integer answer on the 1-7 scale" in err


def test_likert_non_numeric_and_missing_item(tmp_path, capsys, likert):
    frame = likert.astype({"Q2": object})
    frame.loc[0, "Q2"] = "agree"
    path = write(tmp_path / "l.csv", frame)
    err = error_of(
        capsys, "--likert", path, "--questionnaire", QUESTIONNAIRE, "--out", tmp_path / "x"
    )
    assert "line 2, column Q2: non-numeric value 'agree'" in err
    path = write(tmp_path / "l2.csv", likert.drop(columns="Q7"))
    err = error_of(
        capsys, "--likert", path, "--questionnaire", QUESTIONNAIRE, "--out", tmp_path / "x"
    )
    assert "missing column(s) ['Q7']" in err


def test_likert_missing_answer_warns(tmp_path, capsys, likert):
    frame = likert.astype({"Q6": object})
    frame.loc[9, "Q6"] = ""
    path = write(tmp_path / "l.csv", frame)
    assert run("--likert", path, "--questionnaire", QUESTIONNAIRE, "--out", tmp_path / "x") == 0
    assert "column Q6: 1 missing value(s) (line 11) left out" in capsys.readouterr().err
    rel = pd.read_csv(tmp_path / "x" / "reliability.csv").set_index("scale")
    assert rel.loc["undoing", "n"] == 47


def test_likert_level_not_in_trials(tmp_path, capsys, likert):
    likert["task"] = likert["task"].replace({"two_feature": "both_features"})
    path = write(tmp_path / "l.csv", likert)
    err = error_of(
        capsys,
        "--trials",
        OBJECTIVE,
        "--likert",
        path,
        "--questionnaire",
        QUESTIONNAIRE,
        "--out",
        tmp_path / "x",
    )
    assert f"{path}: line 3, column task: unknown level 'both_features'" in err


def test_usage_errors(tmp_path, capsys):
    assert "--trials and/or --likert" in error_of(capsys, "--out", tmp_path)
    assert "needs --questionnaire" in error_of(capsys, "--likert", LIKERT, "--out", tmp_path)
    assert "no such file" in error_of(capsys, "--trials", tmp_path / "nope.csv", "--out", tmp_path)
