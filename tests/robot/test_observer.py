"""The momentum observer against the truth: J^T w of a wrench pushed onto the MuJoCo arm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from study.arms.base import ImpedanceCommand
from study.arms.control import TrackingGains
from study.arms.mujoco_arm import MuJoCoArm
from study.arms.observer import MomentumObserver, estimate_wrench
from study.robot.scene import load_scene


@pytest.fixture(scope="module")
def scene():
    return load_scene("panda")


def _true_torque(scene, q, wrench):
    data = scene.pin_model.createData()
    jacobian = pin.computeFrameJacobian(scene.pin_model, data, q, scene.hand_frame,
                                        pin.LOCAL_WORLD_ALIGNED)
    return jacobian.T @ wrench


def _run(scene, wrench_at, seconds, *, moving=True):
    """Track a moving set-point while a wrench (a function of time) pushes the hand; returns
    per-step (time, estimate, truth)."""
    arm = MuJoCoArm(scene)
    gains = TrackingGains.for_robot("panda", 7, scene.torque_limits)
    home = np.array(scene.home)
    out = []
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        amplitude = 0.25 if moving else 0.0
        direction = np.array([1.0, 0.6, 0.0, 0.8, 0.0, 0.5, 1.0])
        q_des = home + amplitude * np.sin(np.pi * t) * direction
        dq_des = amplitude * np.pi * np.cos(np.pi * t) * direction
        arm.command_impedance(ImpedanceCommand(q_des, dq_des, gains.stiffness, gains.damping,
                                               np.zeros(7)))
        arm.apply_hand_wrench(wrench_at(t))
        state = arm.wait_for_next_cycle()
        assert not state.stopped
        out.append((state.time, state.tau_ext, _true_torque(scene, state.q, wrench_at(t))))
    return out


def test_no_contact_estimate_is_near_zero_while_tracking(scene):
    samples = _run(scene, lambda t: np.zeros(6), 2.0)
    worst = max(np.abs(est).max() for _, est, _ in samples)
    # far below the smallest interaction threshold (1 N m): motion alone never looks like a push
    assert worst < 0.1


def test_estimate_matches_applied_wrench_torque(scene):
    wrench = np.array([8.0, -5.0, -20.0, 0.4, 0.6, -0.2])
    samples = _run(scene, lambda t: wrench if t >= 0.5 else np.zeros(6), 2.0)
    settled = [(est, true) for time, est, true in samples if time > 0.6]
    errors = np.array([np.abs(est - true).max() for est, true in settled])
    scale = max(np.abs(true).max() for _, true in settled)
    assert scale > 5.0  # the push is substantial
    assert errors.max() < 0.05 * scale
    # before the push the estimate is zero; the first-order response reaches 63 % at 1/K s
    at_tau = next(est for time, est, true in samples if abs(time - 0.511) < 5e-4)
    true_now = next(true for time, est, true in samples if abs(time - 0.511) < 5e-4)
    assert 0.4 < np.dot(at_tau, true_now) / np.dot(true_now, true_now) < 0.85


def test_wrench_estimate_recovers_hand_wrench(scene):
    wrench = np.array([0.0, 10.0, -15.0, 0.3, 0.0, 0.0])
    arm = MuJoCoArm(scene)
    arm.apply_hand_wrench(wrench)
    for _ in range(800):
        state = arm.wait_for_next_cycle()  # no command: the arm holds itself
    np.testing.assert_allclose(state.ee_wrench, wrench, atol=0.25)


def test_observer_rejects_bad_gain(scene):
    with pytest.raises(ValueError, match="gain"):
        MomentumObserver(scene.pin_model, gain=0.0)


def test_estimate_wrench_inverts_jacobian_transpose():
    rng = np.random.default_rng(3)
    jacobian = rng.standard_normal((6, 7))
    wrench = rng.standard_normal(6)
    np.testing.assert_allclose(estimate_wrench(jacobian, jacobian.T @ wrench, damping=1e-6),
                               wrench, atol=1e-8)


def test_frame_kinematics_reuses_the_update_pass(scene):
    model = scene.pin_model
    observer = MomentumObserver(model)
    rng = np.random.default_rng(5)
    q = np.array(scene.home)
    observer.reset(q, np.zeros(7))
    with pytest.raises(RuntimeError, match="update"):
        observer.frame_kinematics(scene.hand_frame)
    data = model.createData()
    for _ in range(3):
        q = np.array(scene.home) + 0.3 * rng.standard_normal(7)
        observer.update(q, rng.standard_normal(7), rng.standard_normal(7), 1e-3)
        jacobian, placement = observer.frame_kinematics(scene.hand_frame)
        truth = pin.computeFrameJacobian(model, data, q, scene.hand_frame,
                                         pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(model, data, scene.hand_frame)
        np.testing.assert_allclose(jacobian, truth, atol=1e-12)
        np.testing.assert_allclose(placement.homogeneous,
                                   data.oMf[scene.hand_frame].homogeneous, atol=1e-12)


def test_estimate_wrench_rejects_a_jacobian_without_rank():
    with pytest.raises(ValueError, match="rank"):
        estimate_wrench(np.zeros((6, 7)), np.ones(7), damping=0.0)


def test_estimate_wrench_matches_the_normal_equations_near_a_singularity():
    rng = np.random.default_rng(11)
    jacobian = rng.standard_normal((6, 7))
    jacobian[5] = jacobian[4] * (1 + 1e-9)  # two almost equal rows: nearly rank 5
    tau = rng.standard_normal(7)
    damping = 1e-2
    expected = np.linalg.solve(jacobian @ jacobian.T + damping**2 * np.eye(6), jacobian @ tau)
    np.testing.assert_allclose(estimate_wrench(jacobian, tau, damping=damping), expected,
                               rtol=1e-8, atol=1e-10)
    # integer input is converted, not rejected
    np.testing.assert_allclose(estimate_wrench(np.eye(6, 7, dtype=int), np.arange(7)),
                               np.arange(6) / (1 + 1e-6), rtol=1e-12)


def _observe(scene, samples, gain, *, stride_at):
    """Run a Python observer on recorded MuJoCo samples (time, q, dq, tau_measured, truth),
    keeping every ``stride_at(t)``-th one: a loop that stalls drops the samples between."""
    observer = MomentumObserver(scene.pin_model, gain=gain)
    out, k, last_time = [], 0, None
    while k < len(samples):
        time, q, dq, tau, truth = samples[k]
        dt = 1e-3 if last_time is None else time - last_time
        out.append((time, observer.update(q, dq, tau, dt), truth))
        last_time = time
        k += stride_at(time)
    return observer, out


def test_a_stalled_loop_holds_the_estimate_instead_of_diverging(scene):
    # The Franka loop runs in Python: under load it can miss cycles, and the next state
    # arrives tens of ms later. The rectangle rule's factor 1 - K dt is -2 at K = 50,
    # dt = 60 ms: without the hold the estimate doubles every sample (1e6 after 20).
    wrench = np.array([0.0, 6.0, -18.0, 0.0, 0.0, 0.0])
    arm = MuJoCoArm(scene)
    gains = TrackingGains.for_robot("panda", 7, scene.torque_limits)
    home = np.array(scene.home)
    direction = np.array([1.0, 0.6, 0.0, 0.8, 0.0, 0.5, 1.0])
    samples = []
    for k in range(3000):
        t = k * 1e-3
        push = wrench if t >= 0.3 else np.zeros(6)
        arm.command_impedance(ImpedanceCommand(
            home + 0.25 * np.sin(np.pi * t) * direction,
            0.25 * np.pi * np.cos(np.pi * t) * direction,
            gains.stiffness, gains.damping, np.zeros(7)))
        arm.apply_hand_wrench(push)
        state = arm.wait_for_next_cycle()
        samples.append((state.time, state.q, state.dq, state.tau_measured,
                        _true_torque(scene, state.q, push)))
    # every sample: the Python observer sees the push as the arm's own does
    _, steady = _observe(scene, samples, 50.0, stride_at=lambda t: 1)
    est, truth = steady[-1][1], steady[-1][2]
    assert np.abs(est - truth).max() < 0.05 * np.abs(truth).max()
    # 60 ms gaps from 1.0 to 2.0 s, then every sample again
    observer, gapped = _observe(scene, samples, 50.0,
                                stride_at=lambda t: 60 if 1.0 <= t < 2.0 else 1)
    assert observer.held_gaps >= 15
    worst = max(np.abs(e).max() for _, e, _ in gapped)
    assert worst < 1.2 * max(np.abs(tr).max() for _, _, tr in gapped)
    # across the gaps the estimate is the last one seen: the push, not zero, not a spike
    during = [(e, tr) for time, e, tr in gapped if 1.0 <= time < 2.0]
    assert all(np.dot(e, tr) / np.dot(tr, tr) > 0.8 for e, tr in during)
    # back at 1 kHz it tracks again within 0.2 s (ten time constants)
    after = [(e, tr) for time, e, tr in gapped if time > 2.3]
    assert max(np.abs(e - tr).max() for e, tr in after) < 0.05 * np.abs(wrench).max()


def test_the_hold_keeps_the_kinematics_of_the_sample(scene):
    observer = MomentumObserver(scene.pin_model, gain=50.0)
    q = np.array(scene.home)
    observer.update(q, np.zeros(7), np.zeros(7), 1e-3)
    observer.update(q + 0.1, np.zeros(7), np.zeros(7), 0.5)  # a gap of half a second
    assert observer.held_gaps == 1
    jacobian, _ = observer.frame_kinematics(scene.hand_frame)
    data = scene.pin_model.createData()
    np.testing.assert_allclose(
        jacobian, pin.computeFrameJacobian(scene.pin_model, data, q + 0.1, scene.hand_frame,
                                           pin.LOCAL_WORLD_ALIGNED), atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        observer.update(q, np.zeros(7), np.zeros(7), float("nan"))
