"""The watchdog every backend uses."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from study.arms.watchdog import Watchdog


def test_not_armed_until_first_kick():
    watchdog = Watchdog(0.1)
    assert not watchdog.check(100.0)
    watchdog.kick(1.0)
    assert not watchdog.check(1.1)
    assert watchdog.check(1.1001)
    watchdog.kick(2.0)  # stays tripped until reset
    assert watchdog.check(2.0)
    watchdog.reset()
    assert not watchdog.tripped and not watchdog.armed


@given(st.lists(st.floats(0.0, 0.2), min_size=1, max_size=50))
def test_trips_exactly_when_a_gap_exceeds_the_timeout(gaps):
    watchdog = Watchdog(0.1)
    now = 0.0
    watchdog.kick(now)
    tripped = False
    for gap in gaps:
        now += gap
        tripped = tripped or gap > 0.1
        assert watchdog.check(now) == tripped
        watchdog.kick(now)


def test_rejects_bad_timeout():
    with pytest.raises(ValueError, match="timeout"):
        Watchdog(0.0)
