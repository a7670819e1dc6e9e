"""Smoke test of the real viewer under Xvfb: xdotool double-clicks the cup and Ctrl+right-
drags it down; the arm behind the viewer measures the push (marker ``display``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

pytestmark = pytest.mark.display

HERE = Path(__file__).parent


def _free_display() -> int:
    for number in range(87, 120):
        if not Path(f"/tmp/.X11-unix/X{number}").exists() and not Path(
                f"/tmp/.X{number}-lock").exists():
            return number
    raise RuntimeError("no free X display number in :87..:119")


def _xdotool(*args: str, env: dict[str, str]) -> str:
    return subprocess.run(["xdotool", *args], env=env, check=True, capture_output=True,
                          text=True, timeout=10).stdout.strip()


@pytest.fixture
def xvfb():
    missing = [tool for tool in ("Xvfb", "xdotool") if shutil.which(tool) is None]
    if missing:
        message = f"display smoke test needs {missing} (Debian: apt-get install xvfb xdotool)"
        warnings.warn(message, stacklevel=2)
        pytest.skip(message)
    number = _free_display()
    server = subprocess.Popen(["Xvfb", f":{number}", "-screen", "0", "1024x768x24",
                               "+extension", "GLX", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 10
    while not Path(f"/tmp/.X11-unix/X{number}").exists():
        if server.poll() is not None or time.monotonic() > deadline:
            server.kill()
            pytest.fail(f"Xvfb :{number} did not start")
        time.sleep(0.05)
    env = dict(os.environ, DISPLAY=f":{number}", OPENBLAS_NUM_THREADS="1")
    env.pop("MUJOCO_GL", None)  # the viewer needs GLFW on the X display
    yield env
    server.terminate()
    server.wait(timeout=10)


def test_a_mouse_push_in_the_real_viewer_is_measured(xvfb):
    env = xvfb
    child = subprocess.Popen([sys.executable, str(HERE / "viewer_session.py"), "8"],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    try:
        assert child.stdout.readline().strip() == "READY", "the viewer did not open"
        window = ""
        deadline = time.monotonic() + 20
        while not window and time.monotonic() < deadline:
            try:
                window = _xdotool("search", "--name", "MuJoCo", env=env).split()[0]
            except (subprocess.CalledProcessError, IndexError):
                time.sleep(0.2)
        assert window, "no MuJoCo window appeared"
        time.sleep(1.0)  # the first frames
        geometry = dict(line.split("=") for line in _xdotool(
            "getwindowgeometry", "--shell", window, env=env).splitlines())
        cx = int(geometry["X"]) + int(geometry["WIDTH"]) // 2
        cy = int(geometry["Y"]) + int(geometry["HEIGHT"]) // 2
        # the camera looks at the hand: the cup is in the middle of the window
        _xdotool("mousemove", str(cx), str(cy), "click", "--repeat", "2", "--delay", "80",
                 "1", env=env)
        time.sleep(0.3)
        _xdotool("keydown", "ctrl", "mousedown", "3", env=env)
        for step in range(1, 11):
            _xdotool("mousemove", str(cx), str(cy + 5 * step), env=env)
            time.sleep(0.05)
        time.sleep(1.5)
        _xdotool("mouseup", "3", "keyup", "ctrl", env=env)
        try:
            output, _ = child.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            # The measurement is printed before the viewer closes; tearing down GLX under
            # Xvfb sometimes crashes or hangs (GLXBadDrawable), which is not what we test.
            child.kill()
            output, _ = child.communicate()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    lines = [line for line in output.splitlines() if line.startswith("{")]
    assert lines, f"the viewer session printed no measurement: {output}"
    result = json.loads(lines[-1])
    assert result["bodies"], f"the double-click selected nothing: {output}"
    assert result["max_push"] > 5.0, result
    # what the arm measured is the viewer's push (within the observer's lag and the lever)
    assert result["max_measured"] == pytest.approx(result["max_push"], rel=0.25)
    # paced to the wall clock for the person (slower only if the machine cannot keep up)
    assert result["realtime_factor"] < 1.1
