"""The ArmBackend contract, run against every implementation: the MuJoCo arm, and the
Franka adapter talking to franky-sim on a free loopback address (marker ``franka``).

Each test uses only the protocol plus one way to push the hand (the simulated person).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from study.arms.base import ArmBackend, ArmState, ImpedanceCommand, StopReason
from study.arms.control import PANDA_DAMPING, PANDA_STIFFNESS
from study.arms.mujoco_arm import MuJoCoArm
from study.robot.scene import Scene, hand_pose, load_scene
from study.trial import limit_detail

STIFFNESS = np.array(PANDA_STIFFNESS)
DAMPING = np.array(PANDA_DAMPING)


@dataclass
class Rig:
    arm: ArmBackend
    push: Callable[[np.ndarray], None]
    scene: Scene
    exact_clock: bool  # the simulation advances exactly one period per cycle


@pytest.fixture(scope="module")
def scene() -> Scene:
    return load_scene("panda")


@pytest.fixture(params=["mujoco", pytest.param("franka", marks=pytest.mark.franka)])
def rig(request, scene) -> Iterator[Rig]:
    if request.param == "mujoco":
        arm = MuJoCoArm(scene)
        yield Rig(arm, arm.apply_hand_wrench, scene, exact_clock=True)
        arm.close()
        return
    sim = request.getfixturevalue("franky_sim_at_home")
    from study.arms.franka import FrankaArm, FrankaConfig, move_to

    # joint 7 may spin up to 2.3 rad/s so that its 12 N m saturation is reached before the
    # speed limit (the torque rate limit takes 12 ms to get there)
    config = FrankaConfig(robot_ip=sim.host, velocity_limits=(1.0, 1.0, 1.0, 1.0, 2.3, 2.3, 2.3),
                          watchdog_timeout=0.2)
    sim.push(np.zeros(6))
    arm = FrankaArm(scene, config=config)
    move_to(arm, scene.home, stiffness=STIFFNESS, damping=DAMPING, max_speed=0.6)
    try:
        yield Rig(arm, sim.push, scene, exact_clock=False)
    finally:
        sim.push(np.zeros(6))
        arm.close()


def hold(arm: ArmBackend, q: np.ndarray) -> ImpedanceCommand:
    command = ImpedanceCommand(q_des=q, dq_des=np.zeros(7), stiffness=STIFFNESS,
                               damping=DAMPING, feedforward=np.zeros(7))
    arm.command_impedance(command)
    return command


def cycles(arm: ArmBackend, seconds: float, command: Callable[[ArmState], None] | None = None
           ) -> list[ArmState]:
    """Run the cycle loop for ``seconds`` of arm time, commanding before every cycle."""
    states = [arm.read()]
    t_end = states[0].time + seconds
    while states[-1].time < t_end:
        if command is not None:
            command(states[-1])
        states.append(arm.wait_for_next_cycle())
    return states


def jacobian(scene: Scene, q: np.ndarray) -> np.ndarray:
    data = scene.pin_model.createData()
    return pin.computeFrameJacobian(scene.pin_model, data, q, scene.hand_frame,
                                    pin.LOCAL_WORLD_ALIGNED)


def test_state_fields_shapes_and_frames(rig: Rig) -> None:
    caps = rig.arm.capabilities
    assert caps.dof == 7 and caps.control_period == pytest.approx(1e-3)
    assert caps.torque_limits.shape == caps.velocity_limits.shape == (7,)
    assert caps.has_torque_control and caps.has_impedance_control
    state = rig.arm.read()
    for name in ("q", "dq", "tau_measured", "tau_ext"):
        value = getattr(state, name)
        assert value.shape == (7,) and np.all(np.isfinite(value)), name
    assert state.ee_position.shape == (3,) and state.ee_wrench.shape == (6,)
    rotation = state.ee_rotation
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-9)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-9)
    # the hand frame is the scene's cup frame, computed from the same q
    position, expected = hand_pose(rig.scene, state.q)
    np.testing.assert_allclose(state.ee_position, position, atol=1e-9)
    np.testing.assert_allclose(rotation, expected, atol=1e-9)
    assert not state.stopped and state.stop_reason is None


def test_time_is_monotonic_and_advances_by_cycles(rig: Rig) -> None:
    q = rig.arm.read().q.copy()
    states = cycles(rig.arm, 0.3, lambda s: hold(rig.arm, q))
    times = np.array([s.time for s in states])
    steps = np.diff(times)
    assert np.all(steps > 0), "time must increase strictly with every cycle"
    assert steps.min() >= 0.999e-3  # a cycle is at least one control period
    if rig.exact_clock:
        np.testing.assert_allclose(steps, 1e-3, atol=1e-12)


def test_holding_without_contact_measures_no_push(rig: Rig) -> None:
    q = rig.arm.read().q.copy()
    states = cycles(rig.arm, 0.5, lambda s: hold(rig.arm, q))
    tail = states[len(states) // 2:]
    assert max(np.abs(s.tau_ext).max() for s in tail) < 0.5  # N m
    assert max(np.linalg.norm(s.ee_wrench[:3]) for s in tail) < 3.0  # N
    assert np.abs(states[-1].q - q).max() < 0.01


def test_push_on_the_hand_is_measured(rig: Rig) -> None:
    q = rig.arm.read().q.copy()
    wrench = np.array([0.0, 20.0, -10.0, 0.0, 0.0, 0.0])
    rig.push(wrench)
    try:
        states = cycles(rig.arm, 0.6, lambda s: hold(rig.arm, q))
    finally:
        rig.push(np.zeros(6))
    final = states[-1]
    assert not final.stopped
    # the arm yields a little to the push but the observer sees the push itself
    np.testing.assert_allclose(final.ee_wrench[:3], wrench[:3], atol=2.5)
    expected = jacobian(rig.scene, final.q).T @ wrench
    np.testing.assert_allclose(final.tau_ext, expected, atol=1.0)


def test_torque_commands_are_saturated(rig: Rig) -> None:
    limits = rig.arm.capabilities.torque_limits
    tau = np.zeros(7)
    tau[6] = 500.0  # far above joint 7's limit
    states = cycles(rig.arm, 0.1, lambda s: rig.arm.command_torque(tau))
    measured = np.array([s.tau_measured for s in states])
    assert np.all(np.abs(measured) <= limits + 1e-6)
    assert measured[:, 6].max() >= 0.95 * limits[6]  # and the limit is actually reached


def test_speed_limit_stops_the_arm_which_then_brakes(rig: Rig) -> None:
    arm = rig.arm
    tau = np.zeros(7)
    tau[0] = 60.0
    states = cycles(arm, 0.6, lambda s: arm.command_torque(tau))
    stopped = [s for s in states if s.stopped]
    assert stopped, "a joint spinning past its speed limit must stop the arm"
    assert stopped[0].stop_reason is StopReason.VELOCITY_LIMIT
    first = states.index(stopped[0])
    limit = arm.capabilities.velocity_limits[0]
    assert max(abs(s.dq[0]) for s in states[:first + 1]) > limit * 0.99
    # after the stop the arm brakes to rest however hard the torque command still is
    later = cycles(arm, 1.0, lambda s: arm.command_torque(tau))
    assert all(s.stopped for s in later)
    assert np.abs(later[-1].dq).max() < 0.05


def test_force_limit_stops_the_arm(rig: Rig) -> None:
    q = rig.arm.read().q.copy()
    force_limit = rig.arm.capabilities.force_limit
    rig.push(np.array([0.0, 1.5 * force_limit, 0.0, 0.0, 0.0, 0.0]))
    try:
        states = cycles(rig.arm, 0.5, lambda s: hold(rig.arm, q))
    finally:
        rig.push(np.zeros(6))
    stopped = [s for s in states if s.stopped]
    assert stopped and stopped[0].stop_reason is StopReason.FORCE_LIMIT
    # after the push is gone the stopped arm still reports what tripped it: the value of
    # the tripping sample, not of the state the caller reads now (about 0 N)
    later = cycles(rig.arm, 0.3)
    assert np.linalg.norm(later[-1].ee_wrench[:3]) < force_limit
    detail = limit_detail(later[-1], rig.arm.capabilities)
    match = re.fullmatch(r"force_limit: hand force (\S+) N > (\S+) N", detail)
    assert match, detail
    assert force_limit < float(match[1]) < 2.0 * force_limit
    assert float(match[2]) == pytest.approx(force_limit)


def test_watchdog_stops_the_arm_when_commands_stop(rig: Rig) -> None:
    arm = rig.arm
    timeout = arm.capabilities.watchdog_timeout
    q = arm.read().q.copy()
    cycles(arm, 0.05, lambda s: hold(arm, q))
    before = arm.read().time  # the last command happens between these two states
    hold(arm, q)
    after = arm.wait_for_next_cycle().time
    states = cycles(arm, timeout + 0.1)  # no commands
    early = [s for s in states if s.time < before + timeout - 1e-3]
    late = [s for s in states if s.time > after + timeout + 5e-3]
    assert early and not any(s.stopped for s in early)
    assert late and all(s.stopped for s in late)
    assert late[-1].stop_reason is StopReason.WATCHDOG


def test_stop_ignores_commands_until_recover(rig: Rig) -> None:
    arm = rig.arm
    q = arm.read().q.copy()
    cycles(arm, 0.05, lambda s: hold(arm, q))
    arm.stop()
    state = arm.read()
    assert state.stopped and state.stop_reason is StopReason.REQUESTED
    target = q.copy()
    target[0] += 0.06  # a step the stiffness takes well within the speed limits
    states = cycles(arm, 0.5, lambda s: hold(arm, target))
    assert all(s.stopped for s in states)
    assert abs(states[-1].q[0] - q[0]) < 0.01, "a stopped arm must not follow commands"
    arm.recover()
    assert not arm.read().stopped
    states = cycles(arm, 1.0, lambda s: hold(arm, target))
    assert not states[-1].stopped
    assert abs(states[-1].q[0] - target[0]) < 0.01, "after recover commands act again"


def test_bad_commands_are_refused_clearly(rig: Rig) -> None:
    with pytest.raises(ValueError, match=r"\(7,\)"):
        rig.arm.command_torque(np.zeros(6))
    with pytest.raises(ValueError, match="q_des"):
        rig.arm.command_impedance(ImpedanceCommand(
            q_des=np.zeros(5), dq_des=np.zeros(7), stiffness=STIFFNESS, damping=DAMPING,
            feedforward=np.zeros(7)))
