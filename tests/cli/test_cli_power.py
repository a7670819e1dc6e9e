"""``phri power`` end to end: a generated pilot CSV against the closed-form power, the
output folder (exact columns, figure, atomic writes, --force), reproducibility, input
errors; and the physics-based power on a shortened protocol (tiny N and K)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis import power
from analysis.stats import factorial_anova
from phri import build_parser, main
from phri import power as power_cli

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocol" / "hri2018.toml"
COLUMNS = ["measure", "effect", "participants", "simulations", "power", "ci_low", "ci_high"]


def write_pilot(path: Path, *, participants: int = 12, beta: float = 0.12, sigma: float = 0.5,
                seed: int = 0) -> Path:
    """A per-trial CSV as ``phri stats --trials`` reads it: y = 1 + beta s + 0.2 t + u + e,
    s, t = +-1 (sum-coded strategy, task), u ~ N(0, 0.3^2), e ~ N(0, sigma^2)."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(participants):
        u = rng.normal(0, 0.3)
        for s, strategy in ((1, "all_at_once"), (-1, "one_at_a_time")):
            for t, task in ((1, "one_feature"), (-1, "two_feature")):
                for trial in (1, 2):
                    rows.append({"participant": f"P{p + 1:02d}", "strategy": strategy,
                                 "task": task, "trial": trial,
                                 "DotFinal": 1 + beta * s + 0.2 * t + u + rng.normal(0, sigma),
                                 "CupAway": rng.poisson(10)})
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def pilot(tmp_path_factory) -> Path:
    return write_pilot(tmp_path_factory.mktemp("pilot") / "pilot.csv")


def phri_power(*args: object) -> int:
    return main(["power", *map(str, args)])


def test_power_csv_agrees_with_the_closed_form(pilot, tmp_path, capsys):
    out = tmp_path / "power"
    assert phri_power("--trials", pilot, "--measure", "DotFinal", "--effect", "strategy",
                      "--participants", "4,6,8,12", "--out", out) == 0
    table = pd.read_csv(out / "power.csv")
    assert list(table.columns) == COLUMNS
    assert list(table.participants) == [4, 6, 8, 12]
    assert (table.simulations == 2000).all()  # the default
    # lambda = 8 N beta^2 / sigma^2 with the pilot's estimates (the model simulated).
    data = pd.read_csv(pilot)
    fitted = power.fit_pilot(data, "DotFinal")
    beta = fitted.beta[fitted.effect_columns["strategy"]][0]
    for row in table.itertuples():
        lam = 8 * row.participants * beta**2 / fitted.sigma2
        df2 = 7 * row.participants - 3
        exact = stats.ncf.sf(stats.f.ppf(0.95, 1, df2), 1, df2, lam)
        assert abs(row.power - exact) <= 4.5 * np.sqrt(exact * (1 - exact) / 2000) + 1e-3
        assert row.ci_low <= row.power <= row.ci_high
    assert 0.15 < table.power.iloc[0] < table.power.iloc[-1]
    printed = capsys.readouterr().out
    n80 = power.closed_form_participants(fitted, effect="strategy")
    reached = int(table.participants[table.power >= 0.8].min())
    assert (f"DotFinal strategy: 80% power at N = {reached} (simulated); closed form "
            f"N = {n80}") in printed
    assert sorted(p.name for p in out.iterdir()) == ["power.csv", "power_curve.pdf",
                                                     "power_curve.png", "summary.txt"]
    assert printed.splitlines()[0] in (out / "summary.txt").read_text()
    assert (out / "power_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "power_curve.pdf").read_bytes()[:5] == b"%PDF-"


def test_defaults_take_the_only_measure_and_the_strategy_effect(tmp_path):
    data = pd.read_csv(write_pilot(tmp_path / "p.csv")).drop(columns="CupAway")
    data.to_csv(tmp_path / "one.csv", index=False)
    assert phri_power("--trials", tmp_path / "one.csv", "--participants", "6",
                      "--simulations", "300", "--out", tmp_path / "o") == 0
    table = pd.read_csv(tmp_path / "o" / "power.csv")
    assert list(table[["measure", "effect"]].iloc[0]) == ["DotFinal", "strategy"]


def test_same_seed_same_csv_whatever_the_order_of_n(pilot, tmp_path):
    common = ["--trials", pilot, "--measure", "DotFinal,CupAway", "--effect",
              "strategy,strategy:task", "--simulations", "500", "--seed", "9"]
    assert phri_power(*common, "--participants", "4,10,6", "--out", tmp_path / "a") == 0
    assert phri_power(*common, "--participants", "10,6,4", "--out", tmp_path / "b") == 0
    first = (tmp_path / "a" / "power.csv").read_bytes()
    assert first == (tmp_path / "b" / "power.csv").read_bytes()
    assert phri_power(*common[:-1], "10", "--participants", "4,6,10", "--out",
                      tmp_path / "c") == 0
    assert first != (tmp_path / "c" / "power.csv").read_bytes()
    table = pd.read_csv(tmp_path / "a" / "power.csv")
    assert len(table) == 12 and list(table.participants[:3]) == [4, 6, 10]


def test_interaction_may_be_written_as_in_r_formulas():
    assert power_cli.canonical_effects(["task*strategy", "strategy x task", "strategy:task",
                                        " task "], ("strategy", "task")) == [
        "strategy:task", "strategy:task", "strategy:task", "task"]


def test_effect_scale_and_trials_per_cell_change_the_model_simulated(pilot, tmp_path):
    base = ["--trials", pilot, "--measure", "DotFinal", "--participants", "8",
            "--simulations", "4000"]
    assert phri_power(*base, "--out", tmp_path / "x1") == 0
    assert phri_power(*base, "--effect-scale", "0", "--out", tmp_path / "x0") == 0
    assert phri_power(*base, "--trials-per-cell", "4", "--out", tmp_path / "t4") == 0
    one = pd.read_csv(tmp_path / "x1" / "power.csv").power.iloc[0]
    zero = pd.read_csv(tmp_path / "x0" / "power.csv").power.iloc[0]
    four = pd.read_csv(tmp_path / "t4" / "power.csv").power.iloc[0]
    assert abs(zero - 0.05) < 4.5 * np.sqrt(0.05 * 0.95 / 4000)
    fitted = power.fit_pilot(pd.read_csv(pilot), "DotFinal")
    exact = power.closed_form_power(fitted, effect="strategy", participants=8,
                                    trials_per_cell=4)
    assert abs(four - exact) < 4.5 * np.sqrt(exact * (1 - exact) / 4000)
    assert four > one


@pytest.mark.parametrize(("args", "message"), [
    (["--measure", "Nope"], r"pilot.csv: no measure column 'Nope'; the measures are "
                            r"\['DotFinal', 'CupAway'\]"),
    (["--measure", "DotFinal", "--effect", "strategy:trial"],
     r"--effect: unknown effect 'strategy:trial'; the effects are \['strategy', 'task', "
     r"'strategy:task'\]"),
    (["--measure", "DotFinal", "--effect", "strategy,"], r"--effect: empty name"),
    (["--measure", "DotFinal", "--participants", "1,4"], r"--participants: 1 is below 2"),
    (["--measure", "DotFinal", "--participants", "4,x"], r"--participants: 'x' is not a whole"),
    (["--measure", "DotFinal", "--participants", "4,4"], r"--participants: 4 is given twice"),
    (["--measure", "DotFinal", "--simulations", "0"], r"--simulations must be at least 1"),
    (["--measure", "DotFinal", "--studies", "3"], r"--studies applies to --protocol"),
    (["--effect", "strategy"], r"pilot.csv: give --measure, one or more of"),
])
def test_bad_input_is_one_clear_line_and_writes_nothing(pilot, tmp_path, capsys, args,
                                                         message):
    out = tmp_path / "out"
    assert phri_power("--trials", pilot, *args, "--out", out) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("phri power: error: ") and "\n" not in error
    assert re.search(message, error), error
    assert list(tmp_path.iterdir()) == []  # no output, no staging folder


def test_missing_file_and_bad_csv_name_the_file(tmp_path, capsys):
    assert phri_power("--trials", tmp_path / "none.csv", "--out", tmp_path / "o") == 2
    assert "none.csv: no such file" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("participant,strategy,task,trial,y\nP1,a,t,1,zz\n"
                                      "P1,a,t,2,1.0\n")
    assert phri_power("--trials", tmp_path / "bad.csv", "--out", tmp_path / "o") == 2
    assert "bad.csv: line 2, column y: non-numeric value 'zz'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_output_folder_is_never_overwritten_without_force(pilot, tmp_path, capsys):
    out = tmp_path / "out"
    common = ["--trials", pilot, "--measure", "DotFinal", "--participants", "4",
              "--simulations", "200", "--out", out]
    out.mkdir()  # an empty folder is fine
    assert phri_power(*common) == 0
    before = (out / "power.csv").read_bytes()
    assert phri_power(*common, "--seed", "1") == 2
    assert "not empty" in capsys.readouterr().err
    assert (out / "power.csv").read_bytes() == before
    assert phri_power(*common, "--seed", "1", "--force") == 0
    assert (out / "power.csv").read_bytes() != before
    (out / "notes.txt").write_text("mine")
    assert phri_power(*common, "--force") == 2
    assert "did not write (notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_run_failing_while_writing_leaves_nothing(pilot, tmp_path, monkeypatch):
    def fail_after_the_csv(folder, result):
        result.power.to_csv(folder / "power.csv", index=False)
        raise OSError("disk full")

    monkeypatch.setattr(power_cli, "write_outputs", fail_after_the_csv)
    with pytest.raises(OSError, match="disk full"):
        phri_power("--trials", pilot, "--measure", "DotFinal", "--participants", "4",
                   "--simulations", "50", "--out", tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_staged_output_keeps_an_existing_folder_on_failure(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "power.csv").write_text("old")
    with pytest.raises(RuntimeError), power_cli.staged_output(out, force=True) as staging:
        (staging / "power.csv").write_text("new")
        raise RuntimeError
    assert (out / "power.csv").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_staged_output_puts_the_old_folder_back_when_the_swap_fails(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "power.csv").write_text("old")
    import study.outputs  # where the folder swap lives (every command's staging)

    real_rename, calls = study.outputs.os.rename, []

    def rename(source, target):
        calls.append(target)
        if len(calls) == 2:  # the staging folder onto --out
            raise OSError("rename failed")
        real_rename(source, target)

    monkeypatch.setattr(study.outputs.os, "rename", rename)
    with pytest.raises(OSError, match="rename failed"), \
            power_cli.staged_output(out, force=True) as staging:
        (staging / "power.csv").write_text("new")
    assert (out / "power.csv").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_help_has_an_example():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["power"]
    assert "phri power --trials" in sub.epilog and "--protocol" in sub.epilog
    assert sub.description


# -- physics-based power ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_protocol(tmp_path_factory) -> Path:
    """The study shortened for a test: one trial per condition, a 4 s horizon, no
    familiarisation trial (about 3 s per simulated participant)."""
    text = PROTOCOL.read_text()
    for old, new in (("trials_per_condition = 2", "trials_per_condition = 1"),
                     ("horizon = 20.0", "horizon = 4.0"), ("trials = 1", "trials = 0"),
                     # the toolkit's default people: the calibrated ones push a few-second
                     # trial hard enough to trip the arm's speed limit now and then
                     ('[simulated_participants]\n'
                      'population = "hri2018-fitted-budget-steady-grip"\n', "")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path_factory.mktemp("protocol") / "short.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def two_person_study(short_protocol, tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    folder = tmp_path_factory.mktemp("study") / "sessions"
    seed = power_cli.study_seed(0, 0)
    table = power_cli.run_simulated_study(str(short_protocol), 2, seed, str(folder))
    return folder, table


def test_one_study_is_measured_like_a_recorded_one(two_person_study, short_protocol):
    folder, table = two_person_study
    assert len(table) == 2 * 4
    assert len(list(folder.glob("sub-*/*.mcap"))) == 8  # kept: --out was given
    assert sorted(set(table.participant)) == ["P01", "P02"]
    assert (table.groupby("participant").size() == 4).all()
    # The first participant of a study is the 1-person study with the same seed: so the
    # first N participants of one study of max(N) stand for the study of N.
    alone = power_cli.run_simulated_study(str(short_protocol), 1, power_cli.study_seed(0, 0))
    pd.testing.assert_frame_equal(alone, table[table.participant == "P01"].reset_index(drop=True))


def test_protocol_power_counts_the_same_test(two_person_study, short_protocol, tmp_path,
                                             capsys):
    _, table = two_person_study
    out = tmp_path / "physics"
    assert phri_power("--protocol", short_protocol, "--measure", "CupAway,DotFinal",
                      "--effect", "strategy,task", "--participants", "2", "--studies", "1",
                      "--no-progress", "--out", out) == 0
    studies = pd.read_csv(out / "studies.csv")
    assert list(studies.study_seed.unique()) == [power_cli.study_seed(0, 0)]
    recorded = studies.drop(columns=["study", "study_seed"])
    pd.testing.assert_frame_equal(recorded, table, check_dtype=False)
    result = pd.read_csv(out / "power.csv")
    assert list(result.columns) == COLUMNS and len(result) == 4
    for row in result.itertuples():
        anova = factorial_anova(table, row.measure, method="auto").set_index("effect")
        assert row.power == float(anova.loc[row.effect, "p"] < 0.05)
        assert row.simulations == 1
    assert "whole simulated studies per N" in capsys.readouterr().out


def test_power_from_a_sessions_folder(two_person_study, tmp_path):
    # The trials' measures and the questionnaire's scales (one answer per condition).
    from analysis.load import load_sessions
    from analysis.stats import score_scales

    folder, table = two_person_study
    assert phri_power("--sessions", folder, "--measure", "DotFinal,correct_update",
                      "--participants", "3", "--simulations", "200", "--out",
                      tmp_path / "o") == 0
    study = load_sessions(folder)
    scores = score_scales(study.answers, study.questionnaire)
    result = pd.read_csv(tmp_path / "o" / "power.csv").set_index("measure")
    for measure, pilot in (("DotFinal", table), ("correct_update", scores)):
        fitted = power.fit_pilot(pilot, measure)
        assert fitted.trials_per_cell == 1 and fitted.pilot_trials == 8
        expected = power.simulated_power(fitted, effect="strategy", participants=[3],
                                         simulations=200, seed=0)
        assert result.loc[measure, "power"] == expected.power.iloc[0]


def test_protocol_mode_rejects_pilot_options(short_protocol, tmp_path, capsys):
    for extra in (["--simulations", "10"], ["--effect-scale", "2"]):
        assert phri_power("--protocol", short_protocol, "--participants", "2", *extra,
                          "--out", tmp_path / "o") == 2
        assert "applies to a pilot" in capsys.readouterr().err
    assert phri_power("--protocol", short_protocol, "--measure", "Nope", "--participants", "2",
                      "--out", tmp_path / "o") == 2
    assert "no measure column 'Nope'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_protocol_power_is_the_same_with_two_worker_processes(short_protocol, tmp_path):
    common = ["--protocol", short_protocol, "--measure", "CupAway", "--participants", "2,3",
              "--studies", "2", "--no-progress"]
    assert phri_power(*common, "--jobs", "2", "--out", tmp_path / "j2") == 0
    assert phri_power(*common, "--jobs", "1", "--out", tmp_path / "j1") == 0
    for name in ("power.csv", "studies.csv"):
        assert (tmp_path / "j2" / name).read_bytes() == (tmp_path / "j1" / name).read_bytes()
