"""External joint torque from proprioception alone: a generalised-momentum observer.

The same code runs on the MuJoCo arm and on real arms (it needs q, dq and the torque the
motors apply), so what the learner sees in simulation is what it would see on hardware.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

MAX_GAIN_STEP = 0.5
"""Largest K dt integrated as a sample: the residual's step factor 1 - K dt stays in
[0.5, 1), a monotone first-order response (10 ms at K = 50, ten control periods)."""


class MomentumObserver:
    """Generalised-momentum observer (De Luca et al. 2003) on a Pinocchio model.

    With p = M(q) dq the dynamics M ddq + C dq + g + D dq = tau + tau_ext give
    dp/dt = tau + tau_ext + C^T dq - g - D dq, so the residual
    ``r = K (p - p(0) - integral(tau + C^T dq - g - D dq + r))`` obeys
    dr/dt = K (tau_ext - r): a first-order low-pass estimate of tau_ext with bandwidth K
    (1/s per joint), free of joint accelerations. M includes the model's rotor armature; D
    is the model's viscous joint damping (``model.damping``), the known part of friction,
    so it is not mistaken for a push. The object keeps the integral as its only state (the
    Pinocchio data is scratch space); call :meth:`reset` when the arm (re)starts.

    The rectangle rule feeds the residual back with factor (1 - K dt) per sample, so a
    sample gap with K dt >= 2 (40 ms at K = 50: a stalled real-time loop) would make the
    estimate grow without bound, and one with K dt near 1 overshoots. A gap with
    K dt > ``MAX_GAIN_STEP`` is held instead: the estimate keeps its last value (nothing was
    seen in between) and the integral restarts under it, so the next samples go on from
    there at the normal bandwidth. :attr:`held_gaps` counts them.

    model: Pinocchio model; q arguments are Pinocchio configurations (nq,) (for arms with
    continuous joints convert with ``study.robot.scene.to_pin_q``), velocities and torques
    (nv,); gain: scalar or (nv,) in 1/s.
    """

    def __init__(self, model: pin.Model, *, gain: float | np.ndarray = 100.0) -> None:
        gain_array = np.broadcast_to(np.asarray(gain, dtype=float), (model.nv,)).copy()
        if np.any(gain_array <= 0) or not np.all(np.isfinite(gain_array)):
            raise ValueError(f"observer gain must be positive and finite, got {gain}")
        self._model = model
        self._data = model.createData()
        self._gain = gain_array
        self._damping = np.array(model.damping, dtype=float)
        self._damping_matrix = np.diag(self._damping)
        self._integral = np.zeros(model.nv)
        self._residual = np.zeros(model.nv)
        self._started = False
        self._max_step = MAX_GAIN_STEP / float(np.max(gain_array))
        self.held_gaps = 0

    @property
    def dof(self) -> int:
        return self._model.nv

    gravity: np.ndarray
    """g(q) (nv,) at the last updated q: a controller can reuse it (saves one pass)."""

    @property
    def estimate(self) -> np.ndarray:
        """Latest external torque estimate (nv,), N m (a copy)."""
        return self._residual.copy()

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Start observing from state (q, dq): the estimate is zero at this instant."""
        # the integral starts at p(0), so the residual is K (p - integral)
        self._integral = pin.crba(self._model, self._data, q) @ dq
        self.gravity = pin.computeGeneralizedGravity(self._model, self._data, q).copy()
        self._residual = np.zeros(self._model.nv)
        self._started = True
        self._kinematics_ready = False  # crba and gravity alone leave no joint Jacobians

    def update(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, dt: float) -> np.ndarray:
        """Advance one sample and return the estimate of tau_ext (nv,), N m.

        q: (nq,) and dq: (nv,) measured state now; tau: (nv,) joint torque the motors applied during
        the last ``dt`` seconds (commanded torque after saturation, plus gravity
        compensation if the robot adds it itself). The first call only initialises; a
        ``dt`` too long to integrate (K dt > MAX_GAIN_STEP) holds the last estimate.
        """
        if not self._started:
            self.reset(q, dq)
            return self._residual.copy()
        model, data = self._model, self._data
        # M dq and C^T dq as dq M and dq C: M is symmetric, and a row vector times the matrix
        # skips a transposed view (this runs every control cycle; every call counts).
        momentum = dq @ pin.crba(model, data, q)
        # the joint damping folded in: dq (C - diag(D)) = C^T dq - D dq
        # (a new array: what Pinocchio returns may be a view of its data)
        rate = dq @ (pin.computeCoriolisMatrix(model, data, q, dq) - self._damping_matrix)
        gravity = pin.computeGeneralizedGravity(model, data, q).copy()
        self.gravity = gravity
        self._kinematics_ready = True
        if not 0.0 <= dt <= self._max_step:
            # A gap: the residual r = K (p - integral) keeps its value when the integral
            # restarts at p - r / K.
            if not np.isfinite(dt):
                raise ValueError(f"observer dt must be finite, got {dt}")
            self._integral = momentum - self._residual / self._gain
            self.held_gaps += 1
            return self._residual.copy()
        # Rectangle rule with the previous residual: exact for the semi-implicit Euler step
        # of the simulator up to O(dt) in the change of M over one sample.
        rate += tau
        rate -= gravity
        rate += self._residual
        rate *= dt
        self._integral += rate
        momentum -= self._integral
        momentum *= self._gain
        self._residual = momentum
        return self._residual.copy()

    def frame_kinematics(self, frame: int) -> tuple[np.ndarray, pin.SE3]:
        """Jacobian (6, nv) in LOCAL_WORLD_ALIGNED form and world placement of the
        Pinocchio frame ``frame`` at the q of the last :meth:`update`, from the joint
        Jacobians and placements its Coriolis pass computed: no second kinematics pass for
        a controller that needs the hand too. The placement is Pinocchio's own object,
        overwritten by the next update: copy what you keep."""
        if not self._kinematics_ready:
            raise RuntimeError("frame_kinematics needs an update() since the last reset()")
        model, data = self._model, self._data
        return (pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED),
                pin.updateFramePlacement(model, data, frame))


_REGULARISERS: dict[tuple[int, float], np.ndarray] = {}  # damping^2 I by (size, damping)


def estimate_wrench(jacobian: np.ndarray, tau_ext: np.ndarray, *,
                    damping: float = 1e-3) -> np.ndarray:
    """Hand wrench (6,) (force N, torque N m) that explains tau_ext = J^T w best.

    jacobian: (6, nv) hand Jacobian in LOCAL_WORLD_ALIGNED form (world axes, hand origin);
    damped least squares w = (J J^T + damping^2 I)^-1 J tau_ext, well defined near
    singularities.
    """
    jacobian = np.asarray(jacobian, dtype=float)
    jjt = jacobian @ jacobian.T
    n = jjt.shape[0]
    regulariser = _REGULARISERS.get((n, damping))
    if regulariser is None:
        regulariser = _REGULARISERS[n, damping] = damping**2 * np.eye(n)
    jjt += regulariser
    # MuJoCo's in-place Cholesky (thin C calls): this runs every control cycle, where
    # LAPACK through scipy (argument checks, copies) and numpy.linalg.solve cost 2-4 times
    # as much at 6 x 6. A pivot below mjMINVAL (1e-15) lowers the rank it reports, so it
    # refuses what LAPACK's dposv would (pivots <= 0) and pivots too small to divide by.
    if mujoco.mju_cholFactor(jjt, mujoco.mjMINVAL) != n:
        raise ValueError(f"hand Jacobian is rank deficient beyond damping {damping}")
    wrench = np.empty(n)
    mujoco.mju_cholSolve(wrench, jjt, jacobian @ tau_ext)
    return wrench
