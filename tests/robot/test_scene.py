"""The scene is tested for what it is: both engines agree, every scene steps without warnings."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from study.robot.scene import ROBOTS, from_pin_q, hand_pose, load_scene, to_pin_q

ROBOT_NAMES = sorted(ROBOTS)


def _random_q(scene, rng, n):
    lower = np.where(scene.continuous, -np.pi, scene.q_lower)
    upper = np.where(scene.continuous, np.pi, scene.q_upper)
    return rng.uniform(lower, upper, size=(n, scene.dof))


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_engines_agree_on_hand_pose_and_mass_matrix(robot):
    scene = load_scene(robot)
    mj_data = mujoco.MjData(scene.mj_model)
    pin_data = scene.pin_model.createData()
    rng = np.random.default_rng(3)
    mass_mj = np.zeros((scene.dof, scene.dof))
    worst_pose, worst_mass, worst_bias = 0.0, 0.0, 0.0
    for q in _random_q(scene, rng, 200):
        dq = rng.uniform(-1, 1, scene.dof)
        mj_data.qpos[:] = q
        mj_data.qvel[:] = dq
        mujoco.mj_forward(scene.mj_model, mj_data)
        position, rotation = hand_pose(scene, q, pin_data)
        worst_pose = max(
            worst_pose,
            np.abs(position - mj_data.xpos[scene.hand_body]).max(),
            np.abs(position - mj_data.site_xpos[scene.hand_site]).max(),
            np.abs(rotation - mj_data.xmat[scene.hand_body].reshape(3, 3)).max(),
        )
        mujoco.mj_fullM(scene.mj_model, mj_data, mass_mj)
        q_pin = to_pin_q(scene, q)
        mass_pin = pin.crba(scene.pin_model, pin_data, q_pin)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        # crba adds the armature (rotor inertia); MuJoCo's qM includes it too
        worst_mass = max(worst_mass, np.abs(mass_pin - mass_mj).max())
        # gravity + Coriolis + joint damping: MuJoCo's qfrc_bias excludes passive damping
        bias_pin = pin.nonLinearEffects(scene.pin_model, pin_data, q_pin, dq)
        worst_bias = max(worst_bias, np.abs(bias_pin - mj_data.qfrc_bias).max())
        np.testing.assert_allclose(
            mj_data.qfrc_passive, -scene.damping * dq, atol=1e-12
        )
    assert worst_pose < 1e-9
    assert worst_mass < 1e-9
    assert worst_bias < 1e-9


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_forward_dynamics_agree_with_damping_armature_and_motor_torques(robot):
    # MuJoCo's qacc (motors, gravity, damping, armature) = Pinocchio's ABA of the same
    scene = load_scene(robot)
    mj_data = mujoco.MjData(scene.mj_model)
    pin_data = scene.pin_model.createData()
    rng = np.random.default_rng(8)
    compared = 0
    for q in _random_q(scene, rng, 100):
        dq = rng.uniform(-1, 1, scene.dof)
        tau = rng.uniform(-1, 1, scene.dof) * scene.torque_limits
        mj_data.qpos[:], mj_data.qvel[:], mj_data.ctrl[:] = q, dq, tau
        mujoco.mj_forward(scene.mj_model, mj_data)
        if mj_data.nefc:  # a contact or joint limit is active: not free-space dynamics
            continue
        compared += 1
        qdd = pin.aba(scene.pin_model, pin_data, to_pin_q(scene, q), dq, tau - scene.damping * dq)
        np.testing.assert_allclose(mj_data.qacc, qdd, atol=1e-9 * max(1.0, np.abs(qdd).max()))
    assert compared > 50


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_scene_steps_one_second_under_random_torques_without_warnings(robot):
    scene = load_scene(robot)
    model = scene.mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = scene.home
    rng = np.random.default_rng(0)
    assert model.opt.timestep == pytest.approx(1e-3)
    assert model.nu == scene.dof
    steps = round(1.0 / model.opt.timestep)
    for k in range(steps):
        if k % 50 == 0:  # a new random torque every 50 ms, within the motor limits
            data.ctrl[:] = rng.uniform(-1, 1, scene.dof) * scene.torque_limits
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos))
    assert data.time == pytest.approx(1.0)


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_motors_are_torque_motors_with_the_urdf_limits(robot):
    scene = load_scene(robot)
    data = mujoco.MjData(scene.mj_model)
    data.qpos[:] = scene.home
    data.ctrl[:] = 10 * scene.torque_limits  # saturates at the limit
    mujoco.mj_forward(scene.mj_model, data)
    np.testing.assert_allclose(data.qfrc_actuator, scene.torque_limits, rtol=1e-12)
    assert np.all(scene.velocity_limits > 0)
    assert np.all(scene.q_lower < scene.q_upper)


def test_cup_is_upright_at_home_and_above_the_table():
    for robot in ROBOT_NAMES:
        scene = load_scene(robot)
        position, rotation = hand_pose(scene, scene.home)
        axis = rotation @ scene.cup_axis
        assert axis[2] > np.cos(np.radians(5)), robot
        assert position[2] > scene.table_height + 0.1, robot


def test_cup_mass_is_in_both_models():
    scene = load_scene("panda")
    body_mass = scene.mj_model.body_mass[scene.hand_body]
    assert body_mass == pytest.approx(0.12)
    total_mj = scene.mj_model.body_mass.sum()
    total_pin = sum(inertia.mass for inertia in scene.pin_model.inertias)
    assert total_mj == pytest.approx(total_pin, abs=1e-12)


def test_jaco_q_conversion_round_trips_and_continuous_joints_are_unlimited():
    scene = load_scene("jaco")
    assert scene.dof == 6 and scene.nq_pin == 9
    assert scene.continuous.tolist() == [True, False, False, True, False, True]
    rng = np.random.default_rng(1)
    q = _random_q(scene, rng, 20)
    q_pin = to_pin_q(scene, q)
    assert q_pin.shape == (20, 9)
    np.testing.assert_allclose(from_pin_q(scene, q_pin), q, atol=1e-12)
    # a continuous joint turned by 2 pi is the same configuration
    shifted = q[0] + 2 * np.pi * scene.continuous
    np.testing.assert_allclose(hand_pose(scene, shifted)[0], hand_pose(scene, q[0])[0], atol=1e-12)
    assert not scene.mj_model.jnt_limited[scene.continuous].any()
    with pytest.raises(ValueError, match="6 joint angles"):
        to_pin_q(scene, np.zeros(7))


def test_load_scene_returns_private_models_and_rejects_unknown_robots():
    first, second = load_scene("panda"), load_scene("panda")
    assert first.mj_model is not second.mj_model
    first.mj_model.opt.timestep = 0.01
    assert second.mj_model.opt.timestep == pytest.approx(1e-3)
    assert load_scene("panda").mj_model.opt.timestep == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="unknown robot 'ur5'"):
        load_scene("ur5")
    with pytest.raises(ValueError):
        first.home[0] = 1.0  # read-only arrays
