"""`phri scorecard --real` (``phri.scorecard.write_comparison``) on the authors' recorded
study: the comparison table carries the push crosstalk per cell, the per-trial means of
``push_crosstalk``; one participant's table-led pushes of task 2 under all-at-once, by hand
from the weights files, agree with it; so do the lowest weights, the cup snap and the wrist
share (from the weights and force files); several simulated folders are pooled trial by
trial."""

import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from iact_data import EXPERIMENTAL, needs_data

from analysis.load import load_sessions
from analysis.metrics import compute_measures
from phri.scorecard import write_comparison
from study.calibration.summaries import (
    BOUT_GAP,
    MIN_PUSH_UPDATES,
    cup_snap,
    push_crosstalk,
    wrist_share,
)
from study.importers.iact_control import import_iact_control, load_pickle

pytestmark = needs_data
PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


def _by_hand(weights: np.ndarray) -> float:
    """Mean cup change over the table-led pushes of one weights file (t, cup, table)."""
    times, thetas = weights[:, 0], weights[:, 1:3]
    steps = np.diff(np.vstack([[0.0, 0.0], thetas]), axis=0)
    runs, start = [], 0
    for k in range(1, len(times) + 1):
        if k == len(times) or times[k] - times[k - 1] > BOUT_GAP + 1e-12:
            if k - start >= MIN_PUSH_UPDATES:
                runs.append(steps[start:k].sum(axis=0))
            start = k
    led = [cup for cup, table in runs if table > abs(cup)]
    return float(np.mean(led)) if led else math.nan


@pytest.fixture(scope="module")
def comparison(iact_root, tmp_path_factory):
    """Participants 3 and 4 imported into two folders, compared as simulated (pooled)
    against participant 3 as real: (people_means table, real logs, pooled logs)."""
    root = tmp_path_factory.mktemp("comparison")
    folders = [root / "p3", root / "p4"]
    for participant, folder in zip((3, 4), folders, strict=True):
        import_iact_control(iact_root, folder, participants=(participant,))
    out = root / "out"
    out.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write_comparison(folders, folders[0], PROTOCOL, out)
        real = load_sessions(folders[0]).trial_logs
        pooled = [log for folder in folders for log in load_sessions(folder).trial_logs]
    table = pd.read_csv(out / "people_means.csv", index_col=0, header=[0, 1, 2])
    return table, real, pooled


def _cell(logs, task, strategy):
    return [log for log in logs if log.meta["task"] == task and log.meta["strategy"] == strategy]


def test_the_comparison_table_carries_the_push_crosstalk(comparison):
    table, real, pooled = comparison
    for row, index in (("cup_per_table_push", 0), ("table_per_cup_push", 1)):
        for task, strategy in (("one_feature", "all_at_once"), ("two_feature", "all_at_once"),
                               ("two_feature", "one_at_a_time")):
            for source, logs in (("real", real), ("simulated", pooled)):
                values = [push_crosstalk(log)[index] for log in _cell(logs, task, strategy)]
                expected = (np.nanmean(values) if not np.all(np.isnan(values))
                            else math.nan)
                got = table.loc[row, (task, strategy, source)]
                assert (math.isnan(expected) and math.isnan(got)) or math.isclose(
                    got, expected, rel_tol=1e-12), (row, task, strategy, source)
    # from the authors' weights files of participant 3, task 2, all-at-once, trials 1 and 2
    by_hand = [_by_hand(load_pickle(EXPERIMENTAL / "weights" / f"weights32A{k}.p"))
               for k in (1, 2)]
    recorded = {int(log.meta["extra"]["k"]): push_crosstalk(log)[0]
                for log in _cell(real, "two_feature", "all_at_once")}
    np.testing.assert_allclose([recorded[1], recorded[2]], by_hand, rtol=1e-12)
    assert by_hand[0] > 0.3 and by_hand[1] < -0.3  # one push gave cup weight, one took it


def test_several_simulated_folders_are_pooled_trial_by_trial(comparison):
    table, real, pooled = comparison
    for task, strategy in (("one_feature", "all_at_once"), ("two_feature", "one_at_a_time")):
        cell = _cell(pooled, task, strategy)
        assert len(cell) == 4  # two trials of each of the two participants
        dot = [compute_measures(log)["DotFinal"] for log in cell]
        assert math.isclose(table.loc["DotFinal", (task, strategy, "simulated")],
                            np.mean(dot), rel_tol=1e-12)
        alone = [compute_measures(log)["DotFinal"] for log in _cell(real, task, strategy)]
        assert math.isclose(table.loc["DotFinal", (task, strategy, "real")],
                            np.mean(alone), rel_tol=1e-12)
        assert not math.isclose(np.mean(dot), np.mean(alone), rel_tol=1e-6)


def test_the_lowest_weight_of_each_trial_is_in_the_table(comparison):
    table, real, _ = comparison
    lowest = {}
    for log in _cell(real, "two_feature", "all_at_once"):
        cup = log.feature_names.index("cup")
        lowest[int(log.meta["extra"]["k"])] = min(log.theta0[cup], log.thetas[:, cup].min())
    # by hand from the authors' weights files of participant 3, task 2, all-at-once
    by_hand = [min(0.0, load_pickle(EXPERIMENTAL / "weights" / f"weights32A{k}.p")[:, 1].min())
               for k in (1, 2)]
    np.testing.assert_allclose([lowest[1], lowest[2]], by_hand, rtol=1e-12)
    assert math.isclose(table.loc["lowest_theta_cup", ("two_feature", "all_at_once", "real")],
                        np.mean(by_hand), rel_tol=1e-12)


def _snap_by_hand(weights: np.ndarray) -> float:
    """cup_snap of one weights file (t, cup, table): a cup step of -0.5 or less within 0.5 s
    after the first table step above 0.3."""
    steps = np.diff(np.vstack([[0.0, 0.0], weights[:, 1:3]]), axis=0)
    large = np.flatnonzero(steps[:, 1] > 0.3)
    start = weights[large[0], 0]
    after = (weights[:, 0] > start) & (weights[:, 0] <= start + 0.5)
    return float(np.any(steps[after, 0] <= -0.5))


def test_the_cup_snap_and_the_wrist_share_are_in_the_table(comparison):
    table, real, _ = comparison
    for strategy, method in (("one_at_a_time", "B"), ("all_at_once", "A")):
        logs = {int(log.meta["extra"]["k"]): log for log in _cell(real, "one_feature", strategy)}
        snaps, shares = [], []
        for k in (1, 2):
            weights = load_pickle(EXPERIMENTAL / "weights" / f"weights31{method}{k}.p")
            # participants 0-7 were recorded with every force row written twice
            torques = load_pickle(EXPERIMENTAL / "force" / f"force31{method}{k}.p")[::2, 1:]
            arm = np.any(torques[:, :4] != 0, axis=1)
            snaps.append(_snap_by_hand(weights))
            shares.append(float(np.mean(np.any(torques[arm, 4:] != 0, axis=1))))
        assert [cup_snap(logs[k]) for k in (1, 2)] == snaps
        np.testing.assert_allclose([wrist_share(logs[k]) for k in (1, 2)], shares, rtol=1e-12)
        cell = table.loc[:, ("one_feature", strategy, "real")]
        assert math.isclose(cell["cup_snap"], np.mean(snaps), rel_tol=1e-12)
        assert math.isclose(cell["wrist_share"], np.mean(shares), rel_tol=1e-12)
    # by hand: neither one-at-a-time trial snapped; all-at-once trial 2 did (cup -1.38,
    # 0.1 s after the table step)
    assert table.loc["cup_snap", ("one_feature", "one_at_a_time", "real")] == 0.0
    assert table.loc["cup_snap", ("one_feature", "all_at_once", "real")] == 0.5
