"""The headless trial: it runs, learns, records, stops safely; and the paper's finding."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pytest

from analysis.metrics import compute_measures
from phri import main
from study.arms.base import StopReason
from study.assembly import simulated_trial
from study.design import load_design
from study.trial import run_trial

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"
DESIGN = load_design(PROTOCOL)


def build(task, strategy, human="optimal", seed=0, design=DESIGN):
    return simulated_trial(design, task=task, strategy=strategy, human=human, seed=seed)


@pytest.fixture(scope="module")
def optimal_two_feature():
    trial = build("two_feature", "one_at_a_time")
    sink = trial.memory_sink()
    return trial, sink, trial.run(sink)


def test_trial_runs_to_the_goal_and_learns(optimal_two_feature):
    trial, _sink, result = optimal_two_feature
    assert result.status == "complete" and result.stop_reason is None
    assert result.duration == pytest.approx(trial.spec.horizon, abs=2.5)
    assert result.control_steps == round(result.duration * 1000)
    theta_star = np.asarray(trial.spec.task.theta_star)
    assert len(result.updates) > 3
    # learning moved theta towards theta*: both weights grew, the dot product is large
    assert np.all(result.theta_final > 0.1)
    assert float(result.theta_final @ theta_star) > 0.6
    # and the final plan is closer to the ideal plan than the initial plan was
    initial = trial.planner.plan(np.asarray(trial.spec.task.theta0))
    assert (np.abs(result.phi_final_plan - result.phi_ideal).sum()
            < np.abs(initial.features - result.phi_ideal).sum())


def test_everything_reached_the_sink(optimal_two_feature):
    _trial, sink, result = optimal_two_feature
    assert len(sink.updates) == len(result.updates) == len(sink.thetas) - 1
    assert len(sink.plans) == len(result.updates) + 1
    assert len(sink.corrections) >= len(result.updates)
    assert sink.end is not None and sink.end.status == "complete"
    np.testing.assert_allclose(sink.end.phi_ideal, result.ideal_plan.features)
    # joint states at 100 Hz, in time order, the last one at the end
    times = np.array(sink.joint_times)
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-9)
    # every update followed a push above threshold recorded just before it
    pushed = {round(t, 3) for t, thr in zip(sink.interaction_times, sink.tau_thresholded,
                                            strict=True) if np.any(thr)}
    assert all(round(u.time, 3) in pushed for u in sink.updates)
    log = sink.to_trial_log({"strategy": "one_at_a_time", "task": "two_feature"})
    measures = compute_measures(log)
    assert measures["DotFinal"] == pytest.approx(float(result.theta_final @ log.theta_star))
    assert measures["InteractionTime"] == pytest.approx(result.interaction_time_s)
    assert result.peak_force_n <= 60.0


def test_abort_request_ends_the_trial_as_aborted():
    trial = build("one_feature", "all_at_once")
    sink = trial.memory_sink()
    calls = {"n": 0}

    def should_abort() -> bool:
        calls["n"] += 1
        return calls["n"] > 10  # about one second in

    result = trial.run(sink, should_abort=should_abort)
    assert result.status == "aborted" and sink.end.status == "aborted"
    assert trial.arm.read().stop_reason == StopReason.REQUESTED  # stopped, not left holding
    assert result.duration == pytest.approx(1.1, abs=0.01)
    assert any(kind == "abort" for _, kind, _ in sink.events)
    assert np.all(np.isfinite(sink.end.phi_executed))


def test_force_limit_stops_the_trial_and_records_why():
    design = dataclasses.replace(DESIGN, safety=dataclasses.replace(
        DESIGN.safety, max_interaction_force=15.0))
    trial = build("two_feature", "all_at_once", design=design)
    sink = trial.memory_sink()
    result = trial.run(sink)
    assert result.status == "aborted"
    assert result.stop_reason is StopReason.FORCE_LIMIT
    stops = [detail for _, kind, detail in sink.events if kind == "safety_stop"]
    assert len(stops) == 1 and stops[0].startswith("force_limit: hand force ")
    assert stops[0].endswith("N > 15 N")
    # the sample that tripped the limit is recorded: its force is above the limit
    assert np.linalg.norm(sink.wrenches[-1][:3]) > 15.0
    assert sink.interaction_times[-1] == pytest.approx(result.duration)
    assert result.peak_force_n > 15.0
    assert trial.arm.read().stopped


def test_a_pushing_human_needs_a_pushable_arm():
    trial = build("one_feature", "all_at_once")

    class Unpushable:  # the protocol without apply_hand_wrench
        def __init__(self, arm):
            self._arm = arm
            self.capabilities = arm.capabilities

        def __getattr__(self, name):
            if name == "apply_hand_wrench":
                raise AttributeError(name)
            return getattr(self._arm, name)

    class AlwaysPushing:
        def act(self, t, state, plan):
            return np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])

    with pytest.raises(ValueError, match="cannot be pushed"):
        run_trial(trial.spec, arm=Unpushable(trial.arm), human=AlwaysPushing(),
                  learner=trial.learner, planner=trial.planner, sink=trial.memory_sink())


def test_concurrent_learning_keeps_control_running_and_learns():
    """The hardware variant: learn + replan in a worker thread while the 1 kHz loop runs;
    pushes that arrive while it is busy are dropped, the rest is learned from."""
    trial = build("two_feature", "one_at_a_time")
    spec = dataclasses.replace(trial.spec, concurrent_learning=True)

    class PacedArm:  # about 4x real time, so a replan spans a few simulated cycles only
        def __init__(self, arm):
            self._arm = arm

        def wait_for_next_cycle(self):
            time.sleep(2.5e-4)
            return self._arm.wait_for_next_cycle()

        def __getattr__(self, name):
            return getattr(self._arm, name)

    sink = trial.memory_sink()
    result = run_trial(spec, arm=PacedArm(trial.arm), human=trial.human,
                       learner=trial.learner, planner=trial.planner, sink=sink)
    assert result.status == "complete", (result.stop_reason, result.theta_final)
    assert result.control_steps == round(result.duration * 1000)
    assert len(result.updates) >= 3 and float(result.theta_final @ trial.spec.task.theta_star) > 0.5
    assert len(sink.plans) == len(result.updates) + 1
    # every update is recorded after the correction it came from
    correction_times = [t for t, *_ in sink.corrections]
    assert all(any(c <= u.time for c in correction_times) for u in sink.updates)


def test_cli_prints_one_json_summary(capsys):
    code = main(["trial", "--protocol", str(PROTOCOL), "--task", "one_feature", "--strategy",
                 "one_at_a_time", "--human", "optimal", "--seed", "0", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("dot_final", "updates", "cup_away", "table_away", "interaction_time_s",
                "peak_force_n", "theta_final"):
        assert key in summary
    assert set(summary["theta_final"]) == {"cup", "table"}
    assert summary["dot_final"] == pytest.approx(summary["theta_final"]["table"])


def test_cli_rejects_an_existing_output(tmp_path, capsys):
    out = tmp_path / "trial.mcap"
    out.write_bytes(b"")
    assert main(["trial", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


@pytest.mark.slow
def test_one_at_a_time_makes_fewer_wrong_updates_with_noisy_people():
    """The paper's Fig. 7 finding on the simulated arm: noisy participants, two-feature task,
    20 seeds per strategy. One-at-a-time updates weights away from theta* less often than
    all-at-once, and both strategies move theta towards theta* (DotFinal > theta0 . theta*)."""
    away, dot = {}, {}
    for strategy in ("all_at_once", "one_at_a_time"):
        away[strategy], dot[strategy] = [], []
        for seed in range(20):
            trial = build("two_feature", strategy, "noisy", seed)
            sink = trial.memory_sink()
            trial.run(sink)
            measures = compute_measures(sink.to_trial_log({}))
            away[strategy].append(measures["CupAway"] + measures["TableAway"])
            dot[strategy].append(measures["DotFinal"])
    print({s: (float(np.mean(away[s])), float(np.mean(dot[s]))) for s in away})
    assert np.mean(away["one_at_a_time"]) < np.mean(away["all_at_once"])
    assert np.mean(dot["all_at_once"]) > 0.3 and np.mean(dot["one_at_a_time"]) > 0.3


GOLDEN = Path(__file__).parent / "golden" / "trial_two_feature_one_at_a_time_noisy_seed0.json"


def _golden_trial_numbers() -> dict[str, object]:
    """What a seeded trial recorded: a noisy person with the kind's preset traits (not the
    population's, so that refitting the population leaves this alone), Task 2,
    one-at-a-time, the protocol's everything else."""
    from study.humans.simulated import make_simulated_human, parameters_for_kind
    from study.robot.learner_factory import make_learner

    trial = build("two_feature", "one_at_a_time", "noisy")
    person = make_simulated_human("noisy", trial.world.scene, trial.world.ideal.trajectory,
                                  rng=np.random.default_rng(0),
                                  params=parameters_for_kind("noisy"))
    sink = trial.memory_sink()
    result = run_trial(trial.spec, arm=trial.arm, human=person,
                       learner=make_learner("one_at_a_time", trial.spec.learner_config),
                       planner=trial.planner, sink=sink, ideal_plan=trial.world.ideal)
    trial.arm.close()
    return {
        "status": result.status, "control_steps": result.control_steps,
        "n_corrections": result.n_corrections,
        "update_times": [u.time for u in result.updates],
        "thetas": [u.theta_after.tolist() for u in result.updates],
        "chosen": [u.chosen for u in result.updates],
        "phi_executed": result.phi_executed.tolist(),
        "phi_final_plan": result.phi_final_plan.tolist(),
        "peak_force_n": result.peak_force_n,
        "q_every_second": [q.tolist() for q in sink.joint_q[::100]],
        "tau_thresholded_sum": float(np.abs(np.array(sink.tau_thresholded)).sum()),
    }


def test_a_seeded_trial_records_the_numbers_it_always_recorded():
    """Behaviour is kept: the recorded numbers of one seeded trial equal the committed ones
    (1e-9). A change that moves them must say why; regenerate the file with
    ``python tests/study/test_trial.py`` and commit it with the explanation."""
    expected = json.loads(GOLDEN.read_text())
    got = _golden_trial_numbers()
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, str | int) and not isinstance(value, bool):
            assert got[key] == value, key
        else:
            np.testing.assert_allclose(np.array(got[key], dtype=float),
                                       np.array(value, dtype=float), rtol=1e-9, atol=1e-12,
                                       err_msg=key)


class _EveryCycle:
    """The person, hiding when they decide next: the trial loop then runs cycle by cycle."""

    def __init__(self, person) -> None:
        self._person = person

    def act(self, t, state, plan):
        return self._person.act(t, state, plan)


def test_batched_cycles_record_what_the_cycle_by_cycle_loop_records():
    """The loop batches the cycles between samples and the person's decisions into one
    compiled call of the arm; the recorded numbers are those of running every cycle from
    Python (up to the rounding of the set-point's evaluation order)."""
    from study.humans.simulated import make_simulated_human, parameters_for_kind
    from study.robot.learner_factory import make_learner

    runs = []
    for wrap in (False, True):
        trial = build("two_feature", "all_at_once", "noisy")
        person = make_simulated_human("noisy", trial.world.scene, trial.world.ideal.trajectory,
                                      rng=np.random.default_rng(3),
                                      params=parameters_for_kind("noisy"))
        sink = trial.memory_sink()
        result = run_trial(trial.spec, arm=trial.arm, human=_EveryCycle(person) if wrap
                           else person, learner=make_learner("all_at_once",
                                                             trial.spec.learner_config),
                           planner=trial.planner, sink=sink, ideal_plan=trial.world.ideal)
        trial.arm.close()
        runs.append((result, sink))
    (batched, batched_sink), (single, single_sink) = runs
    assert batched.control_steps == single.control_steps and len(batched.updates) > 3
    assert [u.time for u in batched.updates] == [u.time for u in single.updates]
    np.testing.assert_allclose(np.array(batched_sink.joint_q), np.array(single_sink.joint_q),
                               rtol=0, atol=1e-10)
    np.testing.assert_allclose([u.theta_after for u in batched.updates],
                               [u.theta_after for u in single.updates], rtol=0, atol=1e-10)
    assert batched.peak_force_n == pytest.approx(single.peak_force_n, rel=1e-10)


if __name__ == "__main__":  # regenerate the golden numbers (see the test's docstring)
    GOLDEN.write_text(json.dumps(_golden_trial_numbers(), indent=1) + "\n")
    print(f"wrote {GOLDEN}")


_COMPILES_DURING_A_TRIAL = """
import sys
import numba
from study.assembly import simulated_trial
from study.design import load_design
from study.robot import kernels

def signatures():
    return {name: len(value.signatures) for name, value in vars(kernels).items()
            if isinstance(value, numba.core.registry.CPUDispatcher)}

design = load_design(sys.argv[1])
trial = simulated_trial(design, task="two_feature", strategy="bayesian", human="noisy", seed=0)
before = signatures()
trial.run(trial.memory_sink())
after = signatures()
print({name: (before[name], after[name]) for name in after if after[name] != before[name]})
"""


def test_no_planner_kernel_is_compiled_inside_a_trial():
    """numba compiles (or loads from its cache) a kernel at its first call, holding the
    interpreter lock for up to a second: on hardware a stall like that inside the control
    loop trips the command watchdog (it did in the Franka adapter's test). Every planner
    kernel a trial calls is compiled when its parts are built. A fresh interpreter, since
    another test may have compiled them already in this one."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _COMPILES_DURING_A_TRIAL, str(PROTOCOL)],
                          capture_output=True, text=True,
                          check=True, cwd=PROTOCOL.parents[1])
    assert done.stdout.strip().splitlines()[-1] == "{}", done.stdout


def test_people_push_as_each_strategy_s_instructions_tell_them():
    # told that the robot learns one aspect per push (one-at-a-time, and the Bayesian and
    # filtered learners, alone or on agreement, of the learner-comparison protocol), the
    # same person on the same seed grips more and couples less; told all-at-once or
    # confidence, they do not
    design = load_design(PROTOCOL.parent / "hri2018-all-learners.toml")
    people = {s: build("one_feature", s, human="noisy", seed=3, design=design).human.params
              for s in ("all_at_once", "confidence", "one_at_a_time", "bayesian", "filtered",
                        "filtered_agreement")}
    assert people["confidence"] == people["all_at_once"]
    told = people["all_at_once"].told(True)
    assert told != people["all_at_once"]
    assert people["one_at_a_time"] == people["bayesian"] == people["filtered"] == told
    assert people["filtered_agreement"] == told
