"""Calibration of the population: the discrepancy, reproducibility with a seed, resuming
from the stored study, and the TOML it writes. A cheap stand-in simulator (trial logs whose
timing follows the candidate's parameters) replaces the arm; the real one is slow."""

from __future__ import annotations

import numpy as np
import optuna
import pytest

from study.calibration.fit import (
    SEARCH_SPACE,
    calibrate,
    candidate_table,
    discrepancy,
    make_target,
    trial_jobs,
)
from study.humans.population import PopulationModel, load_population, population_to_toml
from study.recording.trial_log import TrialLog

CELLS = [("one_feature", "all_at_once"), ("one_feature", "one_at_a_time"),
         ("two_feature", "all_at_once"), ("two_feature", "one_at_a_time")]
RANGES = {"one_feature": (1.0, 1.0), "two_feature": (1.0, 1.0)}


def _fake_simulate(table, jobs):
    """Logs whose onset, update count and weights follow the table: one update every 0.1 s
    from onset_median for teaching_median / 4 s, the table weight rising to max_force/40;
    a job-dependent jitter stands in for people and noise (common to every candidate)."""
    logs = []
    for job in jobs:
        jitter = np.random.default_rng([job.participant, job.trial, job.stream]).normal(0, .2)
        onset = table["onset_median"] + jitter
        n = max(1, round(table["teaching_median"] / 4 / 0.1))
        times = onset + 0.1 * np.arange(n)
        table_weight = np.linspace(0, min(1.0, table["max_force_median"] / 40), n + 1)[1:]
        thetas = np.column_stack([np.full(n, 0.1 * table["sequential_share"]), table_weight])
        star = (0.0, 1.0) if job.task == "one_feature" else (1.0, 1.0)
        logs.append(TrialLog(
            feature_names=("cup", "table"), theta_star=np.array(star), theta0=np.zeros(2),
            update_times=times, thetas=thetas, interaction_times=np.zeros(0),
            interaction_torques=np.zeros((0, 7)), sample_period=0.1,
            phi_executed=np.zeros(2), phi_final_plan=np.zeros(2), phi_ideal=np.zeros(2),
            duration=20.0, meta={"participant": f"C{job.participant}", "task": job.task,
                                 "strategy": job.strategy, "trial": job.trial}))
    return logs


TRUE = {"onset_median": 4.0, "teaching_median": 10.0, "max_force_median": 20.0,
        "sequential_share": 0.5}


def _target():
    values = {name: (p.lower + p.upper) / 2 for name, p in SEARCH_SPACE.items()} | TRUE
    return make_target(_fake_simulate(candidate_table(values), trial_jobs(CELLS, 6)),
                       (1.0, 1.0))


def _run(tmp_path, name, candidates, seed=0):
    return calibrate(_target(), _fake_simulate, RANGES, storage=f"sqlite:///{tmp_path}/{name}",
                     study_name="population", seed=seed, candidates=candidates,
                     screen_participants=2, finalists=2, confirm_participants=3)


def test_discrepancy_is_zero_on_the_target_itself_and_grows_with_distance():
    logs = _fake_simulate(candidate_table(TRUE), trial_jobs(CELLS, 6))
    target = make_target(logs, (1.0, 1.0))
    assert discrepancy(target, logs, RANGES) == pytest.approx(0.0, abs=1e-20)
    later = _fake_simulate(candidate_table(TRUE | {"onset_median": 5.0}), trial_jobs(CELLS, 6))
    much_later = _fake_simulate(candidate_table(TRUE | {"onset_median": 7.0}),
                                trial_jobs(CELLS, 6))
    assert 0 < discrepancy(target, later, RANGES) < discrepancy(target, much_later, RANGES)


def test_same_seed_same_fit_and_a_resumed_run_continues_where_it_stopped(tmp_path):
    fresh = _run(tmp_path, "a.db", 16)
    again = _run(tmp_path, "b.db", 16)
    assert fresh.values == again.values and fresh.discrepancy == again.discrepancy
    first_half = _run(tmp_path, "c.db", 9)
    assert first_half.candidates == 9
    resumed = _run(tmp_path, "c.db", 16)
    assert resumed.candidates == 16
    assert resumed.trials_simulated < fresh.trials_simulated  # the stored 9 were not rerun
    assert resumed.values == fresh.values
    stored = optuna.load_study(study_name="population", storage=f"sqlite:///{tmp_path}/c.db")
    reference = optuna.load_study(study_name="population",
                                  storage=f"sqlite:///{tmp_path}/a.db")
    assert [t.params for t in stored.trials] == [t.params for t in reference.trials]
    other = _run(tmp_path, "d.db", 16, seed=1)
    assert other.values != fresh.values


def test_fit_moves_towards_the_truth_and_writes_a_loadable_population(tmp_path):
    result = _run(tmp_path, "e.db", 40)
    start = _run(tmp_path, "f.db", 1)
    assert result.discrepancy < start.discrepancy
    assert abs(result.values["onset_median"] - TRUE["onset_median"]) < 1.5
    path = tmp_path / "fitted.toml"
    path.write_text(population_to_toml(result.population, comments="test fit"),
                    encoding="utf-8")
    assert load_population(path) == result.population
    assert isinstance(result.population, PopulationModel)


def test_the_start_is_confirmed_beside_the_finalists(tmp_path):
    def run(name, start, candidates=6):
        return calibrate(_target(), _fake_simulate, RANGES,
                         storage=f"sqlite:///{tmp_path}/{name}", study_name="population",
                         seed=3, candidates=candidates, screen_participants=2, finalists=2,
                         confirm_participants=3, start=start)

    # a start far from the truth is confirmed too, and loses
    far = {name: p.lower for name, p in SEARCH_SPACE.items()}
    result = run("far.db", far)
    numbers = [n for n, _, _ in result.finalists]
    assert len(numbers) == 3 and 0 in numbers  # two finalists and the start
    start_confirmed = next(c for n, _, c in result.finalists if n == 0)
    assert result.discrepancy < start_confirmed
    # the fit is the best confirmed, the start included
    assert result.discrepancy == min(c for _, _, c in result.finalists)
    # without a start: the finalists only
    assert len(run("none.db", None, candidates=3).finalists) == 2


def test_the_clip_recipe_fits_the_clip_statistics_and_searches_the_overshoot(tmp_path):
    from study.calibration.fit import DEFAULT_RECIPE, RECIPES

    clip, step = RECIPES["clip"], RECIPES[DEFAULT_RECIPE]
    logs = _fake_simulate(candidate_table(TRUE), trial_jobs(CELLS, 6))
    target = make_target(logs, (1.0, 1.0), recipe=clip)
    cell = target.means[("one_feature", "all_at_once")]
    assert "step" not in cell and {"at_clip", "moving_step"} <= cell.keys()
    assert "step" in make_target(logs, (1.0, 1.0)).means[("one_feature", "all_at_once")]
    # the fake's table weight rises to 0.5 in 25 equal steps, never at its clip
    assert cell["at_clip"] == 0.0 and cell["moving_step"] == pytest.approx(0.02)
    assert set(clip.search) - set(step.search) == {"overshoot"}
    result = calibrate(target, _fake_simulate, RANGES, storage=f"sqlite:///{tmp_path}/r.db",
                       study_name="population", seed=0, candidates=3, screen_participants=2,
                       finalists=1, confirm_participants=2, search=clip.search)
    assert set(result.values) == set(clip.search)
    assert result.population.overshoot == result.values["overshoot"]
