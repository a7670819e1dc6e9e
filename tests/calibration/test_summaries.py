"""Summary statistics of how people teach, on hand-built trial logs with hand-computed
values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.calibration.summaries import (
    bout_count,
    cell_summaries,
    cup_snap,
    push_crosstalk,
    push_split,
    pushes,
    theta_at,
    torque_per_sample,
    trial_summary,
    undo_share,
    wrist_share,
)
from study.recording.trial_log import TrialLog


def _log(times, thetas, *, strategy="all_at_once", task="one_feature", star=(0.0, 1.0),
         torques=None, period=0.1):
    thetas = np.asarray(thetas, dtype=float).reshape(-1, 2)
    torques = np.zeros((0, 7)) if torques is None else np.asarray(torques, dtype=float)
    return TrialLog(feature_names=("cup", "table"), theta_star=np.array(star),
                    theta0=np.zeros(2), update_times=np.asarray(times, dtype=float),
                    thetas=thetas, interaction_times=np.arange(len(torques)) * period,
                    interaction_torques=torques, sample_period=period,
                    phi_executed=np.zeros(2), phi_final_plan=np.zeros(2),
                    phi_ideal=np.zeros(2), duration=20.0,
                    meta={"participant": "P1", "strategy": strategy, "task": task,
                          "trial": 1})


# updates at 4.0, 4.1, 4.2 (one push), 9.0, 9.1 (another), 16.0 (a single crossing, not a
# push)
TIMES = [4.0, 4.1, 4.2, 9.0, 9.1, 16.0]
THETAS = [[-0.2, 0.3], [-0.4, 0.6], [-0.4, 1.0], [-0.1, 1.0], [0.0, 1.0], [0.0, 0.9]]


def test_timing_counts_and_path_of_a_hand_built_trial():
    torques = np.zeros((10, 7))
    torques[[2, 3, 7], 0] = 9.0  # three samples pushed
    torques[3, 5] = -2.0  # one of them also on the wrist
    log = _log(TIMES, THETAS, torques=torques)
    summary = trial_summary(log, ranges=(2.0, 1.0))
    assert summary["onset"] == 4.0 and summary["last"] == 9.1
    assert summary["updates"] == 6 and summary["bouts"] == 2
    # pushes 4.0-4.2 and 9.0-9.1: lengths 0.2 and 0.1 s, one rest of 4.8 s between them
    assert summary["push_length"] == pytest.approx(0.15)
    assert summary["pause"] == pytest.approx(4.8)
    assert pushes(log.update_times) == [(0, 2), (3, 4)]
    assert summary["interaction"] == pytest.approx(0.3)
    # |dtheta|_1 per update: .5 .5 .4 .3 .1 .1 -> median (.3 + .4) / 2
    assert summary["step"] == pytest.approx(0.35)
    # per pushed sample: arm 9, 9, 9 N m; wrist 0, 2, 0 N m
    assert summary["arm_torque"] == pytest.approx(9.0)
    assert summary["wrist_torque"] == pytest.approx(2.0 / 3)
    assert torque_per_sample(log, arm_joints=7) == pytest.approx((29.0 / 3, 0.0))
    np.testing.assert_array_equal(theta_at(log, 5.0), [-0.4, 1.0])
    assert summary["theta_cup@10"] == 0.0 and summary["theta_table@10"] == 1.0
    assert summary["theta_table@15"] == 1.0 and summary["theta_cup@5"] == -0.4
    np.testing.assert_array_equal(theta_at(log, 3.9), [0.0, 0.0])


def test_all_at_once_split_is_relative_to_the_ranges_and_skips_clipped_updates():
    log = _log(TIMES, THETAS)
    # steps: (-.2,.3) (-.2,.3) (0,.4)* (.3,0)* (.1,0)* (0,-.1)*  (* at the bound table=1)
    # kept: the first two, each |dc|/2 / (|dc|/2 + |dt|/1) = 0.1 / 0.4 = 0.25
    assert push_split(log, (2.0, 1.0), strategy="all_at_once") == pytest.approx(0.25)
    # with equal ranges the share is 0.2 / 0.5 = 0.4
    assert push_split(log, (1.0, 1.0), strategy="all_at_once") == pytest.approx(0.4)


def test_one_at_a_time_split_is_the_share_of_updates_on_the_first_feature():
    thetas = [[0.0, 0.3], [0.2, 0.3], [0.2, 0.3], [0.2, 0.6]]  # table, cup, none, table
    log = _log([1.0, 2.0, 3.0, 4.0], thetas, strategy="one_at_a_time")
    assert push_split(log, (1.0, 1.0), strategy="one_at_a_time") == pytest.approx(1 / 3)


def test_undo_share_and_empty_trials():
    # theta* = (0, 1): the cup moves away at the first update; later updates:
    # 2 (cup further away but table towards), 3 (table towards), 4 (cup back), 5 (cup
    # back), 6 (table down: away only) -> 4 of 5 move some weight back
    assert undo_share(_log(TIMES, THETAS)) == pytest.approx(4 / 5)
    empty = _log([], np.zeros((0, 2)))
    summary = trial_summary(empty, ranges=(1.0, 1.0))
    assert math.isnan(summary["onset"]) and summary["updates"] == 0
    assert summary["bouts"] == 0 and math.isnan(summary["cup_share"])
    assert math.isnan(summary["push_length"]) and math.isnan(summary["pause"])
    one_push = trial_summary(_log([1.0, 1.1], [[0.0, 0.1], [0.0, 0.2]]), ranges=(1.0, 1.0))
    assert one_push["push_length"] == pytest.approx(0.1) and math.isnan(one_push["pause"])
    assert math.isnan(summary["step"]) and math.isnan(summary["arm_torque"])
    assert bout_count(np.array([1.0, 1.5, 2.1])) == 2  # 0.5 s apart joins, 0.6 s splits
    assert pushes(np.array([1.0, 1.5, 2.1])) == [(0, 1)]  # the lone 2.1 is no push


def test_cell_summaries_group_by_task_and_strategy():
    logs = [_log(TIMES, THETAS), _log([5.0, 5.1], [[0.0, 0.5], [0.0, 0.6]]),
            _log([2.0], [[0.5, 0.5]], strategy="one_at_a_time", task="two_feature",
                 star=(1.0, 1.0))]
    cells = cell_summaries(logs, ranges=(1.0, 1.0))
    assert set(cells) == {("one_feature", "all_at_once"), ("two_feature", "one_at_a_time")}
    np.testing.assert_array_equal(cells[("one_feature", "all_at_once")]["onset"], [4.0, 5.0])
    assert math.isnan(cells[("two_feature", "one_at_a_time")]["onset"][0])  # no push


def test_push_crosstalk_is_the_other_features_change_over_each_led_push():
    # push 1 (4.0-4.2): cup -0.1 and table +0.3 per update, table-led, totals (-0.3, +0.9);
    # push 2 (9.0-9.1): cup +0.4 and table -0.05 per update, cup-led, totals (+0.8, -0.1);
    # the lone update at 16.0 is no push, so its table change of -0.8 does not count
    thetas = [[-0.1, 0.3], [-0.2, 0.6], [-0.3, 0.9], [0.1, 0.85], [0.5, 0.8], [0.5, 0.0]]
    cup, table = push_crosstalk(_log(TIMES, thetas))
    assert cup == pytest.approx(-0.3)
    assert table == pytest.approx(-0.1)
    only_table = push_crosstalk(_log(TIMES[:3], thetas[:3]))
    assert only_table[0] == pytest.approx(-0.3) and math.isnan(only_table[1])
    assert all(math.isnan(v) for v in push_crosstalk(_log([], [])))
    # a push that moves both weights equally leads neither
    tied = push_crosstalk(_log([4.0, 4.1], [[0.2, 0.2], [0.4, 0.4]]))
    assert all(math.isnan(v) for v in tied)


def test_updates_at_the_clip_and_the_size_of_those_that_moved_a_weight():
    # one-at-a-time on task 1: the table weight reaches its clip at the third update, and
    # the person goes on pushing: two updates that change nothing, then one that lowers it
    thetas = [[0.0, 0.4], [0.0, 0.8], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.9]]
    log = _log(TIMES, thetas, strategy="one_at_a_time")
    summary = trial_summary(log, (1.0, 1.0))
    # made with a weight at 1 before them: the 4th, 5th and 6th of 6
    assert summary["at_clip"] == pytest.approx(3 / 6)
    # |dtheta|_1 = 0.4, 0.4, 0.2, 0, 0, 0.1: the median is 0.15, of the four that moved 0.3
    assert summary["step"] == pytest.approx(0.15)
    assert summary["moving_step"] == pytest.approx(0.3)
    # the lower clip counts too; an update that moves a weight off the clip was made at it
    low = _log([1.0, 1.1, 1.2], [[-1.0, 0.0], [-0.8, 0.0], [-0.8, 0.2]])
    assert trial_summary(low, (1.0, 1.0))["at_clip"] == pytest.approx(1 / 3)
    empty = _log([], np.zeros((0, 2)))
    assert math.isnan(trial_summary(empty, (1.0, 1.0))["at_clip"])
    assert math.isnan(trial_summary(empty, (1.0, 1.0))["moving_step"])


def test_cup_snap_reads_a_cup_drop_right_after_the_first_large_table_step():
    # the first table step above 0.3 is at 4.1 (+0.5); the cup drops by 0.6 at 4.3, 0.2 s
    # later: a snap
    snap = [[0.0, 0.1], [0.0, 0.6], [0.0, 0.7], [-0.6, 0.7], [-0.6, 0.8]]
    times = [4.0, 4.1, 4.2, 4.3, 9.0]
    assert cup_snap(_log(times, snap)) == 1.0
    # the same drop 0.6 s after the step is outside the window; a drop of 0.4 is too small;
    # a drop before the step does not count
    assert cup_snap(_log([4.0, 4.1, 4.2, 4.7, 9.0], snap)) == 0.0
    small = [[0.0, 0.1], [0.0, 0.6], [0.0, 0.7], [-0.4, 0.7], [-0.4, 0.8]]
    assert cup_snap(_log(times, small)) == 0.0
    before = [[-0.6, 0.1], [-0.6, 0.6], [-0.6, 0.7], [-0.6, 0.7], [-0.6, 0.8]]
    assert cup_snap(_log(times, before)) == 0.0
    # only the first large table step opens the window: a later one is not looked at
    late = [[0.0, 0.4], [0.0, 0.4], [0.0, 0.4], [0.0, 0.8], [-0.7, 0.8]]
    assert cup_snap(_log([4.0, 4.1, 4.2, 9.0, 9.1], late)) == 0.0
    # no table step above 0.3 (exactly 0.3 is not above), or no update: undefined
    assert math.isnan(cup_snap(_log([4.0, 4.1], [[0.0, 0.3], [-0.8, 0.6]])))
    assert math.isnan(cup_snap(_log([], [])))


def test_wrist_share_counts_the_arm_samples_that_reach_a_wrist_joint():
    torques = np.zeros((6, 7))
    torques[0, 1] = 9.0                     # shoulder only
    torques[1, [1, 4]] = (9.0, -1.2)        # shoulder and a wrist joint
    torques[2, [3, 6]] = (-3.0, 1.1)        # elbow and a wrist joint
    torques[3, 5] = 1.5                     # wrist only: not an arm sample
    # rows 4-5: nothing above threshold
    log = _log([4.0], [[0.0, 0.1]], torques=torques)
    assert wrist_share(log) == pytest.approx(2 / 3)
    only_wrist = np.zeros((2, 7))
    only_wrist[0, 4] = 1.2
    assert math.isnan(wrist_share(_log([4.0], [[0.0, 0.1]], torques=only_wrist)))
