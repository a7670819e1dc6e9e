"""Counterbalancing: Williams squares for 2-8 conditions and the HRI 2018 schedule."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from study.design import load_design
from study.schedule import (
    balance_summary,
    schedule_for,
    schedule_row,
    study_balance,
    trial_plan,
    williams_square,
)

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


@pytest.fixture(scope="module")
def design():
    return load_design(PROTOCOL)


@given(st.integers(min_value=2, max_value=8))
def test_williams_square_is_balanced(n):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))  # every condition once per participant
    positions = Counter((c, k) for row in rows for k, c in enumerate(row))
    assert len(positions) == n * n
    assert set(positions.values()) == {len(rows) // n}
    pairs = Counter(pair for row in rows for pair in itertools.pairwise(row))
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert set(pairs.values()) == {1 if n % 2 == 0 else 2}


@given(st.integers(min_value=3, max_value=7).filter(lambda n: n % 2 == 1))
def test_one_square_is_not_enough_for_odd_n(n):
    # Why odd n needs the mirrored square: the first n rows alone miss some ordered pairs.
    pairs = Counter(pair for row in williams_square(n)[:n] for pair in itertools.pairwise(row))
    counts = [pairs[pair] for pair in itertools.permutations(range(n), 2)]
    assert min(counts) == 0 and max(counts) == 2


def test_hri2018_orders_for_twelve_participants(design):
    orders = [schedule_for(design, p) for p in range(12)]
    assert orders[0] == orders[4] == orders[8]  # 4 rows, each used by 3 participants
    assert len(set(orders[:4])) == 4
    summary = study_balance(design, 12)
    np.testing.assert_array_equal(summary.position_counts, np.full((4, 4), 3))
    expected = np.full((4, 4), 3) - 3 * np.eye(4, dtype=int)
    np.testing.assert_array_equal(summary.carryover_counts, expected)
    assert summary.complete_squares and summary.positions_balanced
    assert summary.carryover_balanced
    # Hand-checked first row of the 4-condition Williams square: 0, 1, 3, 2.
    c = design.conditions
    assert orders[0] == (c[0], c[1], c[3], c[2])


@given(st.integers(min_value=0, max_value=10_000))
def test_schedule_is_a_pure_function(index):
    design = load_design(PROTOCOL)
    assert schedule_for(design, index) == schedule_for(design, index)
    assert schedule_row(design, index) == index % 4
    assert sorted(map(str, schedule_for(design, index))) == sorted(map(str, design.conditions))


def test_incomplete_squares_are_reported(design):
    summary = study_balance(design, 6)
    assert not summary.complete_squares
    assert not summary.positions_balanced


def test_balance_summary_detects_an_unbalanced_order(design):
    c = design.conditions
    summary = balance_summary([c, c, c, c], c)
    assert not summary.positions_balanced and not summary.carryover_balanced


def test_trial_plan_walks_familiarisation_then_conditions(design):
    plan = trial_plan(design, 1)
    assert [s.index for s in plan] == list(range(9))
    assert plan[0].kind == "familiarisation" and plan[0].condition.task == "familiarisation"
    order = schedule_for(design, 1)
    assert [s.condition for s in plan[1:]] == [c for c in order for _ in range(2)]
    assert [s.k for s in plan[1:]] == [1, 2] * 4
    assert [s.position for s in plan[1:]] == [1, 1, 2, 2, 3, 3, 4, 4]
    assert plan[1].file_name() == f"trial-01_{order[0].strategy}_{order[0].task}_1.mcap"
    assert plan[2].file_name(3).endswith("_2_a3.mcap")
    assert plan[0].file_name() == "trial-00_all_at_once_familiarisation_1.mcap"
