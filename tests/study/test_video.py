"""Offscreen trial video: frames of the replayed joint states, in a child process with
MUJOCO_GL=egl (the GL backend is chosen when mujoco is imported)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from PIL import Image
    from study.robot.scene import load_scene
    from study.robot.types import Trajectory
    from study.video import render_frames, write_animation
    scene = load_scene("panda")
    times = np.linspace(0.0, 1.0, 101)
    q = np.tile(scene.home, (101, 1))
    q[:, 0] += np.linspace(0.0, 0.8, 101)  # the arm swings about its base
    plan = Trajectory(waypoints=q[::50], times=times[::50])
    frames = render_frames(scene, times, q, fps=10, width=160, height=120, plan=plan)
    path = write_animation(frames, sys.argv[1], fps=10)
    np.save(sys.argv[2], frames)
    print(Image.open(path).n_frames)
""")


def test_a_trial_video_shows_the_motion_and_the_plan(tmp_path):
    gif, npy = tmp_path / "trial.gif", tmp_path / "frames.npy"
    env = dict(os.environ, MUJOCO_GL="egl", OPENBLAS_NUM_THREADS="1")
    run = subprocess.run([sys.executable, "-c", SCRIPT, str(gif), str(npy)], env=env,
                         capture_output=True, text=True, timeout=120)
    if run.returncode != 0 and "egl" in run.stderr.lower():
        warnings.warn(f"no EGL here, video not tested: {run.stderr[-300:]}", stacklevel=1)
        pytest.skip("MUJOCO_GL=egl is not available on this machine")
    assert run.returncode == 0, run.stderr
    assert int(run.stdout.strip().splitlines()[-1]) == 11  # 1 s at 10 fps, both ends
    frames = np.load(npy)
    assert frames.shape == (11, 120, 160, 3) and frames.dtype == np.uint8
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # it moved
    red, green, blue = (frames[..., c].astype(int) for c in range(3))
    assert ((green > 150) & (red < 90) & (blue < 120)).any()  # the plan's green path
