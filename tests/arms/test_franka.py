"""The Franka adapter end to end without hardware: franky-sim (libfranka's protocol, a MuJoCo
FR3) on 127.0.0.1, a whole study trial through the adapter recorded to MCAP and read back by
the analysis, a pulled cable, and the FR3-vs-Panda model checks.
"""

from __future__ import annotations

import dataclasses
import re
import threading
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from franky_sim_harness import require_franka_stack

from analysis.metrics import compute_measures
from study.arms.base import ImpedanceCommand, StopReason
from study.arms.control import PANDA_DAMPING, PANDA_STIFFNESS
from study.assembly import task_world, trial_spec
from study.design import load_design
from study.humans.simulated import make_simulated_human
from study.recording.format import TrialInfo
from study.recording.reader import read_recording
from study.recording.writer import McapRecorder
from study.robot.learner_factory import make_learner
from study.robot.scene import load_scene, robots_dir
from study.trial import run_trial

pytestmark = pytest.mark.franka

STIFFNESS = np.array(PANDA_STIFFNESS)
DAMPING = np.array(PANDA_DAMPING)
# A study trial at the study's pace would take 20 s of robot time (and about twice that of
# wall time here); 8 s keeps the same plans, only faster (peak joint speed about 0.3 rad/s).
HORIZON = 8.0
PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


@pytest.fixture(scope="module")
def scene():
    return load_scene("panda")


@pytest.fixture(scope="module")
def franka():
    require_franka_stack()
    import franky_sim_harness

    from study.arms import franka

    return franka, franky_sim_harness


def _at(franka_module, sim, **options):
    """The adapter's configuration for the franky-sim child ``sim`` (its loopback address)."""
    return franka_module.FrankaConfig(robot_ip=sim.host, **options)


def _pushed_arm_class(franka_module):
    class PushedFranka(franka_module.FrankaArm):
        """The adapter plus the simulated person's hand: pushes go into franky-sim's
        data.xfrc_applied (test only: on hardware the person pushes the arm)."""

        sim = None

        def __init__(self, *args, sim, **kwargs) -> None:
            self.sim = sim
            self.pushes: list[tuple[float, np.ndarray]] = []
            super().__init__(*args, **kwargs)

        def apply_hand_wrench(self, wrench: np.ndarray) -> None:
            self.sim.push(wrench)
            self.pushes.append((self.read().time, np.array(wrench, dtype=float)))

    return PushedFranka


def _trial_parts(scene, *, strategy: str):
    design = load_design(PROTOCOL)
    # The study's ranges for the normalisation: they favour the table feature 2.7:1, which
    # keeps this adapter test from hinging on how the simulator's joint friction (up to
    # 1.1 N m, above the wrist thresholds) splits between cup and table.
    design = dataclasses.replace(
        design, planner=dataclasses.replace(design.planner, horizon=HORIZON),
        learner=dataclasses.replace(design.learner, range_source="given",
                                    ranges=np.array([1.876, 0.692])))
    world = task_world(design, "one_feature")
    task, planner = world.task, world.make_planner()
    human = make_simulated_human("optimal", scene, world.ideal.trajectory,
                                 rng=np.random.default_rng(7))
    spec = trial_spec(design, world, strategy, 7, concurrent_learning=True)
    info = TrialInfo(participant="sub-franky", task=task.name, strategy=strategy, trial=1,
                     seed=7, protocol_sha256="0" * 64, feature_names=design.learned_features,
                     joint_names=scene.joint_names, theta0=task.theta0,
                     theta_star=task.theta_star, sample_period=1.0 / spec.recording_rate,
                     extra={"arm": "franka (franky-sim)"})
    return task, planner, human, make_learner(strategy, spec.learner_config), spec, info


def _franky_trial(franka, scene, path: Path):
    """One study trial through the adapter against a fresh franky-sim, recorded to ``path``:
    (task, result, the pushes the simulated person applied)."""
    franka_module, harness = franka
    task, planner, human, learner, spec, info = _trial_parts(scene, strategy="one_at_a_time")
    with harness.franky_sim_process(scene.home) as sim:
        arm = _pushed_arm_class(franka_module)(scene, sim=sim, config=_at(franka_module, sim))
        try:
            # as on hardware: the arm goes to the task's start by itself first
            state = franka_module.prepare_for_trial(arm, task.start, max_speed=0.6)
            assert np.abs(state.q - task.start).max() < 0.02
            with McapRecorder(path, info) as recorder:
                result = run_trial(spec, arm=arm, human=human, learner=learner,
                                   planner=planner, sink=recorder)
        finally:
            arm.close()
    return task, result, arm.pushes


def _watchdog_stop(result) -> bool:
    return any(kind == "safety_stop" and "watchdog" in detail
               for _, kind, detail in result.events)


@pytest.mark.slow  # about 30 s of franky-sim's real time; the pulled-cable test below runs
# a shorter trial through the same adapter in the default suite
def test_a_whole_trial_learns_from_the_push_and_records_mcap(franka, scene, tmp_path: Path):
    # franky-sim runs in real time beside this process. On a loaded 2-core machine the trial
    # loop was once descheduled past the adapter's 0.5 s command watchdog (in the full suite
    # only): that stop is the watchdog doing its job (test_watchdog.py tests it), not the
    # adapter failing, so it earns one more trial; a second stop, or any other, fails.
    for attempt in (1, 2):
        path = tmp_path / f"franky_trial_{attempt}.mcap"
        task, result, arm_pushes = _franky_trial(franka, scene, path)
        if not _watchdog_stop(result):
            break
    assert result.status == "complete", result.events
    # How many updates a push makes depends on how many 10 Hz samples it lasted in
    # franky-sim's real time: on a loaded machine 2 once took the table weight to its clip.
    assert result.n_corrections >= 1 and len(result.updates) >= 1
    # the person wants (cup 0, table 1): the pushes taught the table weight, more than the
    # cup's. (Their hand torque also turns the cup towards their own plan's orientation, so
    # the cup weight may move too; that is the learner's business, not the adapter's.) How
    # far it got depends on how many of franky-sim's real-time cycles the push lasted on a
    # loaded machine (0.49 in one CI run), so the bound is on the direction, not the amount.
    theta_star = np.asarray(task.theta_star)
    assert result.theta_final @ theta_star >= 0.3 + np.asarray(task.theta0) @ theta_star
    assert result.theta_final[1] > abs(result.theta_final[0])
    pushes = [w for _, w in arm_pushes if np.any(w)]
    assert pushes, "the simulated person never pushed"

    recording = read_recording(path)
    assert recording.complete and recording.status == "complete"
    log = recording.log
    np.testing.assert_allclose(log.theta_final, result.theta_final)
    assert len(log.thetas) == len(result.updates)
    np.testing.assert_allclose(log.phi_final_plan, result.phi_final_plan)
    assert np.any(log.interaction_torques != 0), "the pushes are in the recording"
    assert log.meta["strategy"] == "one_at_a_time"
    measures = compute_measures(log)
    assert measures["DotFinal"] == pytest.approx(float(result.theta_final @ theta_star))
    # what the robot measured is what the person applied: the recorded wrench estimate
    # follows the pushes (within the FR3's joint friction, about 1 N m per joint)
    frame = recording.interaction
    force = frame[["force_x", "force_y", "force_z"]].to_numpy()
    assert np.linalg.norm(force, axis=1).max() > 10.0


def test_the_robot_measures_the_push_it_gets(franka, scene):
    """tau_ext = J^T w per joint, up to the simulated FR3's dry joint friction: franky-sim
    reports the commanded torque as tau_J (a real FR3 measures link-side torque, after the
    gearbox friction), so stiction shows up in the estimate, never more than it."""
    franka_module, harness = franka
    friction = np.array([1.137, 1.137, 1.137, 1.137, 0.763, 0.44, 0.248])  # fr3.xml, N m
    with harness.franky_sim_process(scene.home) as sim:
        arm = franka_module.FrankaArm(scene, config=_at(franka_module, sim))
        try:
            command = ImpedanceCommand(q_des=scene.home, dq_des=np.zeros(7),
                                       stiffness=STIFFNESS, damping=DAMPING,
                                       feedforward=np.zeros(7))
            data = scene.pin_model.createData()
            for wrench in ([15.0, 0, 0, 0, 0, 0], [0, -15.0, 10.0, 0, 0, 0],
                           [0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 0]):
                wrench = np.array(wrench)
                sim.push(wrench)
                t_end = arm.read().time + 0.4
                while (state := arm.wait_for_next_cycle()).time < t_end:
                    arm.command_impedance(command)
                jacobian = pin.computeFrameJacobian(scene.pin_model, data, state.q,
                                                    scene.hand_frame, pin.LOCAL_WORLD_ALIGNED)
                error = np.abs(state.tau_ext - jacobian.T @ wrench)
                assert np.all(error <= friction + 0.3), (wrench, error)
            assert arm.capabilities.has_native_external_torque is False
        finally:
            arm.close()


def test_a_pulled_cable_stops_records_and_recovers(franka, scene, tmp_path: Path):
    franka_module, harness = franka
    task, planner, human, learner, spec, info = _trial_parts(scene, strategy="one_at_a_time")
    path = tmp_path / "dropped.mcap"
    with harness.franky_sim_process(task.start) as sim:
        arm = _pushed_arm_class(franka_module)(scene, sim=sim, config=_at(franka_module, sim))
        threading.Timer(1.5, sim.kill).start()  # mid-trial the robot vanishes
        with McapRecorder(path, info) as recorder:
            result = run_trial(spec, arm=arm, human=human, learner=learner,
                               planner=planner, sink=recorder)
    assert result.status == "aborted"
    assert result.stop_reason is StopReason.CONNECTION_LOST
    state = arm.read()
    assert state.stopped and state.stop_reason is StopReason.CONNECTION_LOST
    assert not arm.connected
    assert "connection" in arm.faults[-1].detail.lower()
    with pytest.raises(ConnectionError, match=re.escape(sim.host)):
        arm.recover()  # nobody there yet: stays stopped, says where it tried
    assert arm.read().stopped
    # the recording says what happened and is readable like any other trial
    recording = read_recording(path)
    assert recording.status == "aborted"
    events = recording.events
    assert "connection_lost" in " ".join(events["detail"].astype(str))
    # the robot is back: recover reconnects, the clock goes on, commands act again
    t_before = state.time
    with harness.franky_sim_process(task.start, host=sim.host):  # where the arm reconnects
        arm.recover()
        state = arm.wait_for_next_cycle()
        assert not state.stopped and state.time > t_before
        target = state.q.copy()
        target[0] += 0.05
        command = ImpedanceCommand(q_des=target, dq_des=np.zeros(7), stiffness=STIFFNESS,
                                   damping=DAMPING, feedforward=np.zeros(7))
        t_end = state.time + 1.0
        while (state := arm.wait_for_next_cycle()).time < t_end:
            arm.command_impedance(command)
        assert abs(state.q[0] - target[0]) < 0.01
        arm.close()


def test_scene_kinematics_are_the_fr3s(franka, scene):
    """Our Panda scene's hand frame against franky-sim's own O_T_EE (FR3) along a motion."""
    franka_module, harness = franka
    with harness.franky_sim_process(scene.home) as sim:
        arm = franka_module.FrankaArm(scene, config=_at(franka_module, sim))
        try:
            goal = scene.home + np.array([0.5, 0.3, -0.4, 0.4, 0.6, -0.3, 0.5])
            start = arm.read().q.copy()
            errors, seen = [], []

            class Watching:  # checks every state move_to sees on its way
                def __getattr__(self, name):
                    return getattr(arm, name)

                def wait_for_next_cycle(self):
                    state, position, rotation = arm.ee_pose_reported()
                    errors.append(max(np.abs(position - state.ee_position).max(),
                                      np.abs(rotation - state.ee_rotation).max()))
                    seen.append(state.q.copy())
                    return arm.wait_for_next_cycle()

            state = franka_module.move_to(Watching(), goal, stiffness=STIFFNESS,
                                          damping=DAMPING, max_speed=0.8)
            assert np.abs(state.q - goal).max() < 0.02
            # The comparison covers the whole motion, densely: how many cycles a Python loop
            # sees depends on the machine's load (1400 idle, 281 once in CI), so the test
            # asserts coverage, not a count: from the start to the goal in steps under
            # 0.1 rad (at the 0.8 rad/s cap a sample at least every 125 ms; a stall of the
            # loop once left a 0.075 rad step in a fresh-clone CI run).
            seen = np.array(seen)
            assert np.abs(seen[0] - start).max() < 0.02
            assert np.abs(seen[-1] - goal).max() < 0.05
            assert np.abs(np.diff(seen, axis=0)).max() < 0.1
            # The first few states straddle the switch from idle reading to torque control;
            # under a loaded machine franky-sim's O_T_EE there lagged its q by ~5e-6 (seen
            # once in 4 full CI runs). Kinematics are compared along the motion after it.
            assert max(errors[10:]) < 1e-6  # m and rotation-matrix entries
            assert max(errors) < 1e-4
            assert np.abs(sim.tcp - state.ee_position).max() < 2e-3  # the simulator's TCP
        finally:
            arm.close()


def test_fr3_and_panda_urdf_share_kinematics_not_dynamics(franka):
    """Why the adapter takes kinematics from the scene and dynamics from the FR3 model."""
    import franky_sim

    fr3 = pin.buildModelFromUrdf(str(Path(franky_sim.__file__).parent / "assets"
                                     / "fr3_clean.urdf"))
    panda = pin.buildModelFromUrdf(str(robots_dir() / "panda_description/urdf/panda.urdf"))
    fr3_data, panda_data = fr3.createData(), panda.createData()
    rng = np.random.default_rng(3)
    lower = np.maximum(fr3.lowerPositionLimit, panda.lowerPositionLimit[:7])
    upper = np.minimum(fr3.upperPositionLimit, panda.upperPositionLimit[:7])
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(lower, upper)
        pin.framesForwardKinematics(fr3, fr3_data, q)
        pin.framesForwardKinematics(panda, panda_data, np.concatenate([q, np.zeros(2)]))
        a = fr3_data.oMf[fr3.getFrameId("link8")]
        b = panda_data.oMf[panda.getFrameId("panda_link8")]
        worst = max(worst, np.abs(a.homogeneous - b.homogeneous).max())
    assert worst < 1e-12
    masses_fr3 = np.array([fr3.inertias[j].mass for j in range(1, 8)])
    masses_panda = np.array([panda.inertias[j].mass for j in range(1, 8)])
    assert np.abs(masses_fr3 - masses_panda).max() > 1.0  # kg: other links, other dynamics
    # and the joint limits differ: joint 6 of the FR3 cannot go below 0.44 rad
    assert fr3.lowerPositionLimit[5] > panda.lowerPositionLimit[5] + 0.4


def test_fr3_dynamics_model_is_the_simulated_one(franka):
    """The observer's FR3 model against franky-sim's MuJoCo model: bias forces and mass
    matrix (armature included) at random states."""
    franka_module, _ = franka
    import franky_sim

    assets = Path(franky_sim.__file__).parent / "assets"
    xml = (assets / "fr3.xml").read_text().replace('meshdir="assets"',
                                                  f'meshdir="{assets / "meshes"}"')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    dynamics = franka_module.fr3_dynamics_model()
    pin_data = dynamics.createData()
    rng = np.random.default_rng(5)
    lower = np.array(franka_module.FR3_Q_LOWER) + 0.3
    upper = np.array(franka_module.FR3_Q_UPPER) - 0.3
    for _ in range(20):
        q, dq = rng.uniform(lower, upper), rng.normal(size=7)
        data.qpos[:7], data.qpos[7:] = q, 0.0
        data.qvel[:] = 0.0
        data.qvel[:7] = dq
        mujoco.mj_forward(model, data)
        bias = pin.rnea(dynamics, pin_data, q, dq, np.zeros(7))
        np.testing.assert_allclose(bias, data.qfrc_bias[:7], atol=1e-9)
        mass = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, mass)
        crba = pin.crba(dynamics, pin_data, q)
        crba = np.triu(crba) + np.triu(crba, 1).T
        np.testing.assert_allclose(crba, mass[:7, :7], atol=1e-9)


def test_only_ip_addresses_are_accepted(franka):
    franka_module, _ = franka
    assert franka_module.FrankaConfig().robot_ip == "127.0.0.1"
    with pytest.raises(ValueError, match="IP address"):
        franka_module.FrankaConfig(robot_ip="panda.local")
    with pytest.raises(ValueError, match="velocity_limits"):
        franka_module.FrankaConfig(velocity_limits=(3.0,) * 7)
    with pytest.raises(ValueError, match="torque_limits"):
        franka_module.FrankaConfig(torque_limits=(100.0,) * 7)
