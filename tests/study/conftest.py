"""Fixtures shared by the recording tests: one session recorded by ``phri session run``."""

from __future__ import annotations

from pathlib import Path

import pytest

from phri import main

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


def quick_protocol(folder: Path) -> Path:
    """The study made quick: one trial per condition, 6 s, no familiarisation (the protocol's
    feature ranges are given, so nothing is calibrated)."""
    text = PROTOCOL.read_text()
    for old, new in (("trials_per_condition = 2", "trials_per_condition = 1"),
                     ("horizon = 20.0", "horizon = 6.0"), ("trials = 1", "trials = 0"),
                     # the toolkit's default people: the calibrated ones push a few-second
                     # trial hard enough to trip the arm's speed limit now and then
                     ('[simulated_participants]\n'
                      'population = "hri2018-fitted-budget-steady-grip"\n', "")):
        assert old in text, old
        text = text.replace(old, new)
    path = folder / "quick.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def session_run(tmp_path_factory) -> Path:
    """A sessions folder recorded by ``phri session run`` (4 trials of 6 s)."""
    root = tmp_path_factory.mktemp("session")
    sessions = root / "sessions"
    code = main(["session", "run", "--protocol", str(quick_protocol(root)), "--participant",
                 "P01", "--sessions", str(sessions), "--human", "simulated:noisy",
                 "--no-console"])
    assert code == 0
    return sessions
