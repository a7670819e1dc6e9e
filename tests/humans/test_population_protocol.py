"""A protocol names its simulated participants' population file; the fitted one is
committed, loads, and is the one the default protocol's simulated studies use."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from study.design import load_design
from study.humans.population import PopulationModel, load_population
from study.questionnaire.administer import FittedRespondent

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocol" / "hri2018.toml"


def _protocol_with(tmp_path: Path, population_line: str) -> Path:
    text = PROTOCOL.read_text(encoding="utf-8")
    if "[simulated_participants]" in text:
        start = text.index("[simulated_participants]")
        end = text.index("\n\n", start) if "\n\n" in text[start:] else len(text)
        text = text[:start] + text[end:]
    path = tmp_path / "study.toml"
    path.write_text(text + f"\n[simulated_participants]\n{population_line}\n",
                    encoding="utf-8")
    return path


def test_the_default_protocol_simulates_the_fitted_people():
    design = load_design(PROTOCOL)
    assert isinstance(design.population, PopulationModel)
    assert design.population != PopulationModel()  # not the uncalibrated defaults
    fitted = ROOT / "study" / "humans" / "populations" / "hri2018-fitted-budget-steady-grip.toml"
    assert design.population == load_population(fitted)
    assert "phri calibrate" in fitted.read_text(encoding="utf-8")  # says how it was fitted
    assert design.answer_model is not None
    assert isinstance(FittedRespondent.draw(design.answer_model, __import__("numpy").random
                                            .default_rng(0)), FittedRespondent)


def test_every_shipped_population_loads_and_says_how_it_was_fitted():
    from study.humans.population import BUNDLED

    files = sorted(BUNDLED.glob("*.toml"))
    assert {f.stem for f in files} >= {"hri2018-fitted", "hri2018-fitted-budget",
                                       "hri2018-fitted-round3"}
    for path in files:
        text = path.read_text(encoding="utf-8")
        assert "phri calibrate" in text and "Rerun:" in text, path
        load_population(path)
    # the budget fit has a finite budget, with the spreads measured on participants 0-5
    budget = load_population(BUNDLED / "hri2018-fitted-budget.toml")
    assert 0.5 <= budget.budget_median <= 10.0
    assert (budget.budget_log_sd, budget.budget_trial_log_sd) == pytest.approx((0.449, 0.430),
                                                                               abs=1e-3)
    assert load_population(BUNDLED / "hri2018-fitted.toml").budget_median == float("inf")
    # the third round kept its start, hri2018-fitted, with the budget at the search's edge
    third, first = (load_population(BUNDLED / f"{name}.toml")
                    for name in ("hri2018-fitted-round3", "hri2018-fitted"))
    assert third.budget_median == 10.0 and third.overshoot == 0.0
    assert third.onset_median == pytest.approx(first.onset_median, rel=1e-3)
    assert "--recipe clip" in (BUNDLED / "hri2018-fitted-round3.toml").read_text("utf-8")
    # the sixth round's default is the budget fit with one mechanism changed, nothing
    # refitted: told one-at-a-time, its people no longer tighten their grip
    steady = load_population(BUNDLED / "hri2018-fitted-budget-steady-grip.toml")
    assert steady.isolation_grip == 0.0
    assert replace(steady, isolation_grip=1.0) == budget
    # the earlier fits keep the grip they were fitted with (missing key: 1)
    assert all(load_population(path).isolation_grip == 1.0 for path in files
               if path.stem != "hri2018-fitted-budget-steady-grip")


def test_a_copied_protocol_still_finds_the_shipped_population(tmp_path):
    copy = tmp_path / "copy.toml"
    copy.write_text(PROTOCOL.read_text(encoding="utf-8"), encoding="utf-8")
    assert load_design(copy).population == load_design(PROTOCOL).population


def test_population_path_is_relative_to_the_protocol_and_errors_name_the_key(tmp_path):
    (tmp_path / "people.toml").write_text("[population]\nonset_median = 3.0\n",
                                          encoding="utf-8")
    design = load_design(_protocol_with(tmp_path, 'population = "people.toml"'))
    assert design.population == PopulationModel(onset_median=3.0)
    assert design.answer_model is None
    with pytest.raises(ValueError, match=r"simulated_participants\.population.*no such file"):
        load_design(_protocol_with(tmp_path, 'population = "missing.toml"'))
    (tmp_path / "bad.toml").write_text("[population]\nsequential_share = -1\n",
                                       encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad\.toml: population\.sequential_share = -1"):
        load_design(_protocol_with(tmp_path, 'population = "bad.toml"'))


def test_phri_calibrate_has_help_with_an_example():
    result = subprocess.run([sys.executable, "-m", "phri", "calibrate", "--help"],
                            capture_output=True, text=True, check=True)
    assert "--sessions" in result.stdout and "examples:" in result.stdout
    assert "phri calibrate --sessions" in result.stdout
