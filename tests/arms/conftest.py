"""Fixtures for the arm tests: franky-sim on 127.0.0.1 for the ``franka`` marker.

Missing franky-sim / pylibfranka never passes silently: under CI=true or
PHRI_REQUIRE_FRANKA=1 the tests fail, elsewhere they skip with the reason and the fix.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the harness lives next to the tests

INSTALL_HINT = "pip install 'phri-study[franka]' (pylibfranka>=0.21.3, franky-sim>=1.0.4)"


def franka_required() -> bool:
    return os.environ.get("CI", "").lower() == "true" or os.environ.get(
        "PHRI_REQUIRE_FRANKA") == "1"


def require_franka_stack() -> None:
    """Fail (CI) or skip loudly (elsewhere) when the Franka test stack is not installed."""
    missing = [name for name in ("pylibfranka", "franky_sim")
               if importlib.util.find_spec(name) is None]
    if not missing:
        return
    message = f"Franka tests need {', '.join(missing)}: {INSTALL_HINT}"
    if franka_required():
        pytest.fail(message + " [required: CI=true or PHRI_REQUIRE_FRANKA=1]", pytrace=False)
    warnings.warn(message, stacklevel=2)
    pytest.skip(message)


@pytest.fixture(scope="module")
def franky_sim_at_home():
    """franky-sim (a child process) with its FR3 at the Panda scene's home pose."""
    require_franka_stack()
    from franky_sim_harness import franky_sim_process

    from study.robot.scene import load_scene

    with franky_sim_process(load_scene("panda").home) as sim:
        yield sim
