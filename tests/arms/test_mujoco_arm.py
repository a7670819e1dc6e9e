"""The MuJoCo arm behind the ArmBackend protocol: safety limits stop it and say why."""

from __future__ import annotations

import numpy as np
import pytest

from study.arms.base import ArmBackend, ImpedanceCommand, StopReason
from study.arms.control import ControlLimits, TrackingGains
from study.arms.mujoco_arm import MuJoCoArm, default_limits
from study.robot.scene import hand_pose, load_scene


@pytest.fixture(scope="module")
def scene():
    return load_scene("panda")


def _hold(scene):
    gains = TrackingGains.for_robot("panda", 7, scene.torque_limits)
    return ImpedanceCommand(np.array(scene.home), np.zeros(7), gains.stiffness, gains.damping,
                            np.zeros(7))


def test_is_an_arm_backend_and_reports_pose(scene):
    arm = MuJoCoArm(scene)
    assert isinstance(arm, ArmBackend)
    caps = arm.capabilities
    assert caps.dof == 7 and caps.control_period == pytest.approx(1e-3)
    assert not caps.has_native_external_torque
    state = arm.read()
    position, rotation = hand_pose(scene, state.q)
    np.testing.assert_allclose(state.ee_position, position, atol=1e-12)
    np.testing.assert_allclose(state.ee_rotation, rotation, atol=1e-12)
    # the MuJoCo hand site is the same point
    np.testing.assert_allclose(arm.data.site_xpos[scene.hand_site], position, atol=1e-9)


def test_holds_still_under_gravity_without_commands(scene):
    arm = MuJoCoArm(scene)
    for _ in range(1000):
        state = arm.wait_for_next_cycle()
    assert not state.stopped
    assert np.abs(state.q - scene.home).max() < 1e-3
    # gravity compensation is in the measured torque, the observer sees no contact
    assert np.abs(state.tau_measured).max() > 1.0
    assert np.abs(state.tau_ext).max() < 0.05


def test_tracks_an_impedance_set_point(scene):
    arm = MuJoCoArm(scene)
    command = _hold(scene)
    # a step the stiff tracking follows within 90% of the speed limits (0.15 rad on the
    # elbow peaks at 1.98 rad/s from home, over its 1.96: the arm stops itself)
    target = np.array(scene.home) + np.array([0.2, -0.1, 0.1, 0.1, 0.0, -0.1, 0.2])
    command = ImpedanceCommand(target, command.dq_des, command.stiffness, command.damping,
                               command.feedforward)
    for _ in range(3000):
        arm.command_impedance(command)
        state = arm.wait_for_next_cycle()
    assert np.abs(state.q - target).max() < 5e-3


def test_force_limit_stops_the_arm_and_records_why(scene):
    arm = MuJoCoArm(scene, limits=default_limits(scene, force_limit=25.0))
    arm.apply_hand_wrench(np.array([0.0, 0.0, -40.0, 0.0, 0.0, 0.0]))
    for _ in range(500):
        arm.command_impedance(_hold(scene))
        state = arm.wait_for_next_cycle()
        if state.stopped:
            break
    assert state.stopped and state.stop_reason is StopReason.FORCE_LIMIT
    assert np.linalg.norm(state.ee_wrench[:3]) > 25.0
    # a stopped arm ignores commands and brakes; after recover it obeys again
    arm.apply_hand_wrench(np.zeros(6))
    for _ in range(300):
        arm.command_torque(np.full(7, 5.0))
        state = arm.wait_for_next_cycle()
    assert state.stopped and np.abs(state.dq).max() < 0.05
    arm.recover()
    assert not arm.read().stopped and arm.read().stop_reason is None


def test_watchdog_stops_the_arm_when_commands_stop(scene):
    arm = MuJoCoArm(scene, watchdog_timeout=0.05)
    for _ in range(100):
        arm.command_impedance(_hold(scene))
        assert not arm.wait_for_next_cycle().stopped
    silent_cycles = 0
    while not arm.read().stopped and silent_cycles < 100:
        arm.wait_for_next_cycle()
        silent_cycles += 1
    assert arm.read().stop_reason is StopReason.WATCHDOG
    assert 50 <= silent_cycles <= 52  # 50 ms of silence, not earlier, not much later


def test_torque_commands_are_saturated(scene):
    limits = ControlLimits(torque_limits=np.full(7, 3.0), velocity_limits=np.full(7, 50.0),
                           force_limit=1e6)
    arm = MuJoCoArm(scene, limits=limits)
    arm.command_torque(np.array([100.0, -100.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    state = arm.wait_for_next_cycle()
    assert np.all(np.abs(state.tau_measured) <= 3.0 + 1e-12)
    assert np.all(np.abs(arm.data.ctrl) <= 3.0 + 1e-12)


def test_velocity_limit_stops_a_runaway_arm(scene):
    limits = ControlLimits(torque_limits=np.asarray(scene.torque_limits),
                           velocity_limits=np.full(7, 0.5), force_limit=1e6)
    arm = MuJoCoArm(scene, limits=limits)
    for _ in range(2000):
        arm.command_torque(np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        state = arm.wait_for_next_cycle()
        if state.stopped:
            break
    assert state.stop_reason is StopReason.VELOCITY_LIMIT
    assert abs(state.dq[0]) > 0.5


def test_rejects_bad_inputs(scene):
    arm = MuJoCoArm(scene)
    with pytest.raises(ValueError, match="shape"):
        arm.command_torque(np.zeros(3))
    with pytest.raises(ValueError, match="wrench"):
        arm.apply_hand_wrench(np.array([np.nan] * 6))
    arm.command_torque(np.full(7, np.nan))  # a broken controller: stop, don't propagate NaN
    assert arm.read().stop_reason is StopReason.ERROR


def test_pushed_state_matches_its_own_kinematics(scene):
    """The fast per-cycle state (hand pose and wrench from the observer's Pinocchio pass)
    equals what the state's q gives when computed from scratch."""
    import dataclasses

    import pinocchio as pin

    from study.arms.base import ArmState
    from study.arms.observer import estimate_wrench

    arm = MuJoCoArm(scene)
    arm.apply_hand_wrench(np.array([5.0, -3.0, -12.0, 0.2, 0.0, -0.1]))
    for _ in range(300):
        arm.command_impedance(_hold(scene))
        state = arm.wait_for_next_cycle()
    assert not state.stopped
    assert set(vars(state)) == {f.name for f in dataclasses.fields(ArmState)}
    position, rotation = hand_pose(scene, state.q)
    np.testing.assert_allclose(state.ee_position, position, atol=1e-12)
    np.testing.assert_allclose(state.ee_rotation, rotation, atol=1e-12)
    data = scene.pin_model.createData()
    jacobian = pin.computeFrameJacobian(scene.pin_model, data, state.q, scene.hand_frame,
                                        pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(state.ee_wrench,
                               estimate_wrench(jacobian, state.tau_ext, damping=1e-2),
                               atol=1e-9)
    # the push is seen: about the applied 13.4 N after 0.3 s with a 100/s observer
    assert np.linalg.norm(state.ee_wrench[:3]) > 8.0
    # and the next cycle's state is a new object, the old one unchanged
    q_before = state.q.copy()
    arm.command_impedance(_hold(scene))
    arm.wait_for_next_cycle()
    np.testing.assert_array_equal(state.q, q_before)
