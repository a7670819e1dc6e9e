"""The pushing budget's spreads measured on recorded trials (``budget_spreads``): on a
balanced design the method-of-moments estimates equal statsmodels' REML variance
components, and a condition's effect is not taken for a person's."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf

from study.calibration.fit import budget_spreads
from study.recording.trial_log import TrialLog

CELLS = (("one_feature", "all_at_once"), ("one_feature", "one_at_a_time"),
         ("two_feature", "all_at_once"), ("two_feature", "one_at_a_time"))


def _log(person: str, cell: tuple[str, str], seconds: float) -> TrialLog:
    """A trial whose interaction time is ``seconds`` (samples of 0.1 s above threshold)."""
    samples = round(seconds / 0.1)
    torques = np.zeros((samples + 3, 7))
    torques[:samples, 3] = 2.0
    return TrialLog(
        feature_names=("cup", "table"), theta_star=np.array([0.0, 1.0]), theta0=np.zeros(2),
        update_times=np.zeros(0), thetas=np.zeros((0, 2)),
        interaction_times=0.1 * np.arange(samples + 3), interaction_torques=torques,
        sample_period=0.1, phi_executed=np.zeros(2), phi_final_plan=np.zeros(2),
        phi_ideal=np.zeros(2), duration=20.0,
        meta={"participant": person, "task": cell[0], "strategy": cell[1], "trial": 0})


def _study(rng, *, people=12, per_cell=2, person_sd=0.45, trial_sd=0.4, cell_effect=0.0):
    logs, rows = [], []
    for p in range(people):
        level = person_sd * rng.standard_normal()
        for c, cell in enumerate(CELLS):
            for _ in range(per_cell):
                seconds = round(2.0 * math.exp(level + trial_sd * rng.standard_normal()
                                               + cell_effect * c), 1)
                logs.append(_log(f"P{p}", cell, seconds))
                rows.append({"person": f"P{p}", "cell": c, "log_time": math.log(seconds)})
    return logs, pd.DataFrame(rows)


def test_spreads_equal_reml_variance_components_on_a_balanced_study():
    logs, frame = _study(np.random.default_rng(7))
    spreads = budget_spreads(logs)
    fit = smf.mixedlm("log_time ~ C(cell)", frame, groups=frame["person"]).fit(reml=True)
    assert spreads["budget_log_sd"] == pytest.approx(math.sqrt(fit.cov_re.iloc[0, 0]),
                                                     rel=1e-3)
    assert spreads["budget_trial_log_sd"] == pytest.approx(math.sqrt(fit.scale), rel=1e-3)


def test_a_condition_effect_is_not_a_person_spread():
    plain, _ = _study(np.random.default_rng(8), people=40, person_sd=0.0, trial_sd=0.2)
    shifted, _ = _study(np.random.default_rng(8), people=40, person_sd=0.0, trial_sd=0.2,
                        cell_effect=0.5)
    assert budget_spreads(shifted) == pytest.approx(budget_spreads(plain), abs=0.01)
    assert budget_spreads(plain)["budget_log_sd"] < 0.05
    assert budget_spreads(plain)["budget_trial_log_sd"] == pytest.approx(0.2, abs=0.02)


def test_what_cannot_be_measured_is_zero_and_empty_trials_are_left_out():
    one_person = [_log("P0", CELLS[0], 2.0), _log("P0", CELLS[0], 3.0),
                  _log("P0", CELLS[0], 0.0)]
    spreads = budget_spreads(one_person)
    assert spreads["budget_log_sd"] == 0.0
    assert spreads["budget_trial_log_sd"] == pytest.approx(
        np.std(np.log([2.0, 3.0]), ddof=1))
    assert budget_spreads([]) == {"budget_log_sd": 0.0, "budget_trial_log_sd": 0.0}
