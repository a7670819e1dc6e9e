"""Missing franky-sim / pylibfranka never passes silently: CI fails, elsewhere a loud skip."""

from __future__ import annotations

import importlib.util

import franky_sim_harness
import pytest


@pytest.fixture
def stack_missing(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "franky_sim" else real(name, *a))


@pytest.mark.parametrize("variable", [("CI", "true"), ("PHRI_REQUIRE_FRANKA", "1")])
def test_missing_stack_fails_where_required(stack_missing, monkeypatch, variable):
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("PHRI_REQUIRE_FRANKA", raising=False)
    monkeypatch.setenv(*variable)
    with pytest.raises(pytest.fail.Exception, match=r"franky_sim.*phri-study\[franka\]"):
        franky_sim_harness.require_franka_stack()


def test_missing_stack_skips_loudly_elsewhere(stack_missing, monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("PHRI_REQUIRE_FRANKA", raising=False)
    with pytest.warns(UserWarning, match="franky_sim"), \
            pytest.raises(pytest.skip.Exception, match="pip install"):
        franky_sim_harness.require_franka_stack()


def test_installed_stack_passes(monkeypatch):
    if importlib.util.find_spec("franky_sim") is None:
        pytest.skip("franky-sim not installed here (covered by the tests above)")
    monkeypatch.setenv("CI", "true")
    franky_sim_harness.require_franka_stack()  # no exception
