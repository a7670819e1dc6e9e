"""Speed of a whole simulated trial as a multiple of real time (goal: >= 30x), measured with
control (1 kHz MuJoCo + observer + impedance), learning + replanning and MCAP recording;
and, from the same run, the momentum observer's error against the true pushed torque.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_trial.py [--trials N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from study.memory_sink import TeeSink
from study.recorder import McapRecorder, TrialInfo
from study.trial import build_simulated_trial


class _NobodyPushes:
    def act(self, t, state, plan):
        return None


def _info(trial, seed: int) -> TrialInfo:
    spec = trial.spec
    return TrialInfo(participant="bench", task=spec.task.name, strategy=spec.strategy,
                     trial=seed, seed=seed, protocol_sha256="",
                     feature_names=spec.task.feature_names, joint_names=trial.scene.joint_names,
                     theta0=np.asarray(spec.task.theta0),
                     theta_star=np.asarray(spec.task.theta_star),
                     sample_period=1.0 / spec.recording_rate)


def _timed(trial, sink) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), time.process_time()
    result = trial.run(sink)
    return time.perf_counter() - wall, time.process_time() - cpu, result


def bench_trials(n: int, folder: Path) -> None:
    print(f"whole trials (two_feature, noisy person, recorded to MCAP), {n} per strategy")
    for strategy in ("all_at_once", "one_at_a_time"):
        factors, cpu_factors, updates, aborted = [], [], [], 0
        for seed in range(n):
            trial = build_simulated_trial("panda", "two_feature", strategy, "noisy", seed)
            memory = trial.memory_sink()
            path = folder / f"{strategy}-{seed}.mcap"
            with McapRecorder(path, _info(trial, seed)) as recorder:
                wall, cpu, result = _timed(trial, TeeSink(recorder, memory))
            factors.append(result.duration / wall)
            cpu_factors.append(result.duration / cpu)
            updates.append(len(result.updates))
            aborted += result.status != "complete"
        print(f"  {strategy:14s} real-time factor median {statistics.median(factors):5.1f}x "
              f"(min {min(factors):.1f}x, by CPU time {statistics.median(cpu_factors):.1f}x), "
              f"{statistics.mean(updates):.0f} learn+replan steps per trial, {aborted} of {n} "
              "stopped early by a safety limit (short trials: fixed costs weigh more)")
    trial = build_simulated_trial("panda", "two_feature", "all_at_once", "noisy", 0)
    trial = type(trial)(**{**trial.__dict__, "human": _NobodyPushes()})
    wall, cpu, result = _timed(trial, trial.memory_sink())
    print(f"  control only (nobody pushes, memory sink): {result.duration / wall:5.1f}x "
          f"real time, {wall / result.control_steps * 1e6:.0f} us per 1 kHz cycle")


def bench_observer() -> None:
    """Track the plan of one_feature while a constant hand wrench pushes from 2 s to 6 s."""
    trial = build_simulated_trial("panda", "one_feature", "all_at_once", "optimal", 0)
    arm, scene = trial.arm, trial.scene
    plan = trial.planner.plan(np.asarray(trial.spec.task.theta0))
    from study.robot.control import PlanTracker, TrackingGains

    tracker = PlanTracker(plan.trajectory, TrackingGains.for_robot("panda", 7,
                                                                    scene.torque_limits))
    data = scene.pin_model.createData()
    wrench = np.array([6.0, -4.0, -20.0, 0.5, -0.3, 0.2])
    free, pushed, step_settle = [], [], []
    for k in range(8000):
        t = k * 1e-3
        on = 2.0 <= t < 6.0
        arm.apply_hand_wrench(wrench if on else np.zeros(6))
        arm.command_impedance(tracker.command(t))
        state = arm.wait_for_next_cycle()
        jacobian = pin.computeFrameJacobian(scene.pin_model, data, state.q, scene.hand_frame,
                                            pin.LOCAL_WORLD_ALIGNED)
        truth = jacobian.T @ (wrench if on else np.zeros(6))
        error = np.abs(state.tau_ext - truth).max()
        if t > 0.1 and not on and not 6.0 <= t < 6.1:
            free.append(error)
        elif on and t >= 2.1:
            pushed.append(error)
        if on and t < 2.1:
            step_settle.append((t, error / np.abs(truth).max()))
    settle = next(t for t, e in step_settle if e < 0.05) - 2.0
    print("momentum observer vs true J^T w (gain 100/s, tracking a 20 s plan)")
    print(f"  no contact: max |error| {max(free):.4f} N m, "
          f"RMS {np.sqrt(np.mean(np.square(free))):.4f} N m")
    print(f"  pushed (20.9 N, 0.6 N m): max |error| {max(pushed):.4f} N m, "
          f"RMS {np.sqrt(np.mean(np.square(pushed))):.4f} N m after 0.1 s; "
          f"within 5 % of the step after {settle * 1e3:.0f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=3)
    args = parser.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    bench_observer()
    with tempfile.TemporaryDirectory() as folder:
        bench_trials(args.trials, Path(folder))


if __name__ == "__main__":
    main()
