"""Arm features Phi(xi) of a waypoint trajectory, with analytic gradients and Hessians.

Used by the planner (cost theta . Phi, paper Eq. 2), its implicit differentiation (Eq. 8)
and the learners (Phi(xi_c) - Phi(xi), Eq. 7 and 10). Conventions are those of ``scene``.

Definitions (waypoints xi = (q_0, ..., q_{N-1}), (N, dof) joint angles; hand = cup frame):
- efficiency: sum_{k=1}^{N-1} ||q_k - q_{k-1}||^2 (the fixed-weight term of the study);
- table: sum_{k=1}^{N-1} (z_k - table_height), the hand's height above the table;
- cup: sum_{k=1}^{N-1} (1 - a_k . e_z) with a_k the cup's axis in the world, i.e.
  1 - cos(tilt): 0 upright, 1 on its side, 2 upside down. The study's lab code used
  |R00| + |R10| of the hand's x-axis, which is not differentiable where the cup is
  upright; 1 - cos(tilt) is smooth, has the same zero and grows monotonically with the tilt
  (about tilt^2 / 2 for small tilts), and does not vanish when the cup is upside down
  (unlike the squared horizontal norm sin^2(tilt)).
- person: sum_{k=1}^{N-1} s(r - d_k), d_k the horizontal distance of the hand to the
  participant, r = 0.4 m, s a hinge max(0, x) whose kink is rounded quadratically over
  ``smoothing`` metres (s(x) = x^2 / (2 w) for 0 < x < w, x - w / 2 above) so that its
  gradient is continuous. The start waypoint k = 0 is skipped like the study did.

Second derivatives of the hand position p and cup axis a come from the Jacobian alone:
for a serial chain of revolute joints with world axes w_j,
d^2 p / dq_i dq_j = w_i x (d p / dq_j) and d^2 a / dq_i dq_j = w_i x (w_j x a), i <= j.
(Pinocchio's kinematic Hessian is not used: a check of it against finite differences
failed here; ours is tested against finite differences in tests/robot/test_features.py.)
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from study.robot.scene import Scene, to_pin_q

PERSON_RADIUS = 0.4  # m, the study's r
PERSON_SMOOTHING = 0.02  # m, width over which the person hinge is rounded


@dataclass(frozen=True)
class HandKinematics:
    """Hand (cup-frame) kinematics at each waypoint.

    position: (N, 3) world positions; axis: (N, 3) cup axes in the world;
    linear, angular: (N, 3, dof) world-aligned Jacobians w.r.t. the joint angles (None when
    only values were asked for).
    """

    position: np.ndarray
    axis: np.ndarray
    linear: np.ndarray | None = None
    angular: np.ndarray | None = None

    @cached_property
    def _position_hessian(self) -> np.ndarray:
        # c[n, i, j] = w_i x (dp/dq_j); the Hessian is c[min(i,j), max(i,j)]
        return _symmetrise_upper(_pairwise_cross(self.angular, self.linear))

    def position_hessian(self) -> np.ndarray:
        """d^2 p / dq_i dq_j, (N, 3, dof, dof) (computed once per instance)."""
        return self._position_hessian

    def axis_hessian(self) -> np.ndarray:
        """d^2 a / dq_i dq_j, (N, 3, dof, dof): w_i x (w_j x a) for i <= j."""
        return _symmetrise_upper(_pairwise_cross(self.angular, self.axis_jacobian()))

    def axis_jacobian(self) -> np.ndarray:
        """d a / dq, (N, 3, dof): column j is w_j x a."""
        w, a = self.angular, self.axis[:, :, None]
        return np.stack(
            [w[:, 1] * a[:, 2] - w[:, 2] * a[:, 1],
             w[:, 2] * a[:, 0] - w[:, 0] * a[:, 2],
             w[:, 0] * a[:, 1] - w[:, 1] * a[:, 0]],
            axis=1,
        )  # fmt: skip


def _pairwise_cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """c[n, :, i, j] = u[n, :, i] x v[n, :, j] for u, v (N, 3, dof) -> (N, 3, dof, dof)."""
    ux, uy, uz = (u[:, k, :, None] for k in range(3))
    vx, vy, vz = (v[:, k, None, :] for k in range(3))
    return np.stack([uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx], axis=1)


def _symmetrise_upper(c: np.ndarray) -> np.ndarray:
    """(N, 3, dof, dof) with valid entries for i <= j -> symmetric (N, 3, dof, dof)."""
    upper = np.triu(np.ones(c.shape[-2:], dtype=bool))
    return np.where(upper, c, c.swapaxes(-1, -2))


def hand_kinematics(
    scene: Scene, waypoints: np.ndarray, *, jacobians: bool = True, pin_data=None
) -> HandKinematics:
    """Forward kinematics (and Jacobians) of the hand at every waypoint (N >= 1, dof)."""
    waypoints = _check_waypoints(scene, waypoints, minimum=1)
    model, frame = scene.pin_model, scene.hand_frame
    data = model.createData() if pin_data is None else pin_data
    n = waypoints.shape[0]
    q_pin = to_pin_q(scene, waypoints)
    position = np.empty((n, 3))
    rotation = np.empty((n, 3, 3))
    linear = np.empty((n, 3, scene.dof)) if jacobians else None
    angular = np.empty((n, 3, scene.dof)) if jacobians else None
    for k in range(n):
        if jacobians:
            jac = pin.computeFrameJacobian(model, data, q_pin[k], frame, pin.LOCAL_WORLD_ALIGNED)
            linear[k] = jac[:3]
            angular[k] = jac[3:]
            placement = data.oMf[frame]
        else:
            pin.forwardKinematics(model, data, q_pin[k])
            placement = pin.updateFramePlacement(model, data, frame)
        position[k] = placement.translation
        rotation[k] = placement.rotation
    axis = rotation @ scene.cup_axis
    return HandKinematics(position=position, axis=axis, linear=linear, angular=angular)


def _check_waypoints(scene: Scene, waypoints: np.ndarray, minimum: int = 2) -> np.ndarray:
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[1] != scene.dof or waypoints.shape[0] < minimum:
        raise ValueError(
            f"waypoints must have shape (N >= {minimum}, {scene.dof}), got {waypoints.shape}"
        )
    return waypoints


@dataclass(frozen=True)
class Terms:
    """Per-waypoint terms of a hand feature: Phi = sum_k value[k] over waypoints 1..N-1.

    value: (N,); gradient: (N, dof); hessian: (N, dof, dof) or None. Row 0 is zero.
    """

    value: np.ndarray
    gradient: np.ndarray | None = None
    hessian: np.ndarray | None = None


# ----------------------------------------------------------------------------------------
# the features: each maps hand kinematics to per-waypoint terms


@dataclass(frozen=True)
class TableFeature:
    """Height of the hand above the table, summed over waypoints 1..N-1 (m)."""

    table_height: float
    name: str = "table"

    def terms(self, kin: HandKinematics, order: int) -> Terms:
        value = kin.position[:, 2] - self.table_height
        gradient = kin.linear[:, 2, :] if order >= 1 else None
        hessian = kin.position_hessian()[:, 2] if order >= 2 else None
        return _skip_start(value, gradient, hessian)


@dataclass(frozen=True)
class CupFeature:
    """1 - cos(tilt of the cup's axis from upright), summed over waypoints 1..N-1."""

    name: str = "cup"

    def terms(self, kin: HandKinematics, order: int) -> Terms:
        value = 1.0 - kin.axis[:, 2]
        gradient = -kin.axis_jacobian()[:, 2, :] if order >= 1 else None
        hessian = -kin.axis_hessian()[:, 2] if order >= 2 else None
        return _skip_start(value, gradient, hessian)


@dataclass(frozen=True)
class PersonFeature:
    """Smoothed max(0, r - d) with d the hand's horizontal distance to the person (m)."""

    person_position: np.ndarray
    radius: float = PERSON_RADIUS
    smoothing: float = PERSON_SMOOTHING
    name: str = "person"

    def terms(self, kin: HandKinematics, order: int) -> Terms:
        offset = kin.position[:, :2] - np.asarray(self.person_position)[:2]
        distance = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
        x = self.radius - distance
        w = self.smoothing
        value = np.where(x <= 0, 0.0, np.where(x < w, x**2 / (2 * w), x - w / 2))
        if order == 0:
            return _skip_start(value, None, None)
        slope = np.clip(x / w, 0.0, 1.0)  # s'(x)
        u = offset / distance[:, None]  # (N, 2) unit direction away from the person
        jac_xy = kin.linear[:, :2, :]
        grad_d = np.einsum("nc,ncj->nj", u, jac_xy)
        gradient = -slope[:, None] * grad_d
        hessian = None
        if order >= 2:
            curvature = np.where((x > 0) & (x < w), 1.0 / w, 0.0)  # s''(x)
            projector = np.eye(2)[None] - u[:, :, None] * u[:, None, :]
            hess_d = np.einsum("nci,ncd,ndj->nij", jac_xy, projector, jac_xy) / distance[
                :, None, None
            ] + np.einsum("nc,ncij->nij", u, kin.position_hessian()[:, :2])
            hessian = (
                curvature[:, None, None] * grad_d[:, :, None] * grad_d[:, None, :]
                - slope[:, None, None] * hess_d
            )
        return _skip_start(value, gradient, hessian)


def _skip_start(value, gradient, hessian) -> Terms:
    value = value.copy()
    value[0] = 0.0
    if gradient is not None:
        gradient = gradient.copy()
        gradient[0] = 0.0
    if hessian is not None:
        hessian = hessian.copy()
        hessian[0] = 0.0
    return Terms(value=value, gradient=gradient, hessian=hessian)


def efficiency(waypoints: np.ndarray) -> float:
    """sum_{k>=1} ||q_k - q_{k-1}||^2 for waypoints (N, dof)."""
    steps = np.diff(waypoints, axis=0)
    return float(np.sum(steps**2))


def efficiency_gradient(waypoints: np.ndarray) -> np.ndarray:
    """d efficiency / d waypoints, (N, dof)."""
    steps = np.diff(waypoints, axis=0)
    gradient = np.zeros_like(waypoints, dtype=float)
    gradient[1:] += 2 * steps
    gradient[:-1] -= 2 * steps
    return gradient


HAND_FEATURES = ("table", "cup", "person")
FEATURE_NAMES = ("efficiency", *HAND_FEATURES)


def make_feature(scene: Scene, name: str):
    """The hand feature called ``name`` ("table", "cup" or "person") for ``scene``."""
    if name == "table":
        return TableFeature(table_height=scene.table_height)
    if name == "cup":
        return CupFeature()
    if name == "person":
        return PersonFeature(person_position=np.array(scene.person_position))
    raise ValueError(f"unknown feature {name!r}; choose from {FEATURE_NAMES}")


class FeatureSet:
    """A named, ordered tuple of features evaluated together (one kinematics pass).

    ``names`` may contain "efficiency", "table", "cup" and "person"; results follow that
    order. Each thread gets its own Pinocchio workspace, so one instance may be shared (the
    trial loop evaluates Phi while a worker thread replans).
    """

    def __init__(self, scene: Scene, names: Sequence[str]):
        names = tuple(names)
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"feature names must be distinct and non-empty, got {names}")
        for name in names:
            if name not in FEATURE_NAMES:
                raise ValueError(f"unknown feature {name!r}; choose from {FEATURE_NAMES}")
        self.scene = scene
        self.names = names
        self._hand = {name: make_feature(scene, name) for name in names if name != "efficiency"}
        self._local = threading.local()

    def kinematics(self, waypoints: np.ndarray, *, jacobians: bool = True) -> HandKinematics:
        """Hand kinematics at every waypoint (N, dof), in this thread's workspace."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.scene.pin_model.createData()
        return hand_kinematics(self.scene, waypoints, jacobians=jacobians, pin_data=data)

    def evaluate(self, waypoints: np.ndarray) -> np.ndarray:
        """Phi(xi), (F,), for waypoints (N, dof)."""
        waypoints = _check_waypoints(self.scene, waypoints)
        kin = self.kinematics(waypoints, jacobians=False) if self._hand else None
        return np.array([self._value(name, waypoints, kin) for name in self.names])

    def evaluate_with_gradient(self, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Phi (F,), dPhi/dxi (F, N, dof))."""
        waypoints = _check_waypoints(self.scene, waypoints)
        kin = self.kinematics(waypoints) if self._hand else None
        values, gradients = [], []
        for name in self.names:
            if name == "efficiency":
                values.append(efficiency(waypoints))
                gradients.append(efficiency_gradient(waypoints))
            else:
                terms = self._hand[name].terms(kin, 1)
                values.append(float(terms.value.sum()))
                gradients.append(terms.gradient)
        return np.array(values), np.stack(gradients)

    def gradient(self, waypoints: np.ndarray) -> np.ndarray:
        """dPhi/dxi, (F, N, dof)."""
        return self.evaluate_with_gradient(waypoints)[1]

    def terms(self, kin: HandKinematics, order: int) -> dict[str, Terms]:
        """Per-waypoint terms of the hand features (for the planner)."""
        return {name: feature.terms(kin, order) for name, feature in self._hand.items()}

    def _value(self, name: str, waypoints: np.ndarray, kin: HandKinematics | None) -> float:
        if name == "efficiency":
            return efficiency(waypoints)
        return float(self._hand[name].terms(kin, 0).value.sum())


def evaluate(scene: Scene, names: Sequence[str], waypoints: np.ndarray) -> np.ndarray:
    """Phi(xi) (F,) of the features ``names`` for waypoints (N, dof) (one-off convenience)."""
    return FeatureSet(scene, names).evaluate(waypoints)


@dataclass(frozen=True)
class Feature:
    """One feature bound to a scene: ``evaluate`` -> float, ``gradient`` -> (N, dof)."""

    scene: Scene
    name: str

    def __post_init__(self) -> None:
        if self.name not in FEATURE_NAMES:
            raise ValueError(f"unknown feature {self.name!r}; choose from {FEATURE_NAMES}")

    def evaluate(self, waypoints: np.ndarray) -> float:
        return float(FeatureSet(self.scene, (self.name,)).evaluate(waypoints)[0])

    def gradient(self, waypoints: np.ndarray) -> np.ndarray:
        return FeatureSet(self.scene, (self.name,)).gradient(waypoints)[0]
