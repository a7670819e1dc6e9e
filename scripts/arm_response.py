"""How the same push teaches the study's arm and ours: the all-at-once update that one
push gives on the authors' Kinova JACO2 (their URDF and their cup and table features) and
on our Panda (protocol/hri2018.toml), at matching moments of each task.

A simulated person is fitted to what people did on the JACO2; on the Panda the same push
can teach a different amount. This prints, for a downward push on the hand (the table
correction) and for a torque that rights the cup (bare, and with the hand held in place,
``SimulatedHuman.grip_force`` at grip 1, on the Panda's tracking stiffness; the JACO2 in
its admittance mode, on equal stiffness), the update -alpha dPhi (paper Eq. 7) of each
arm, both linearised at the pose: tau = J^T w at the hand, the study's per-joint
thresholds, dq = mu tau on the window's waypoints weighted by H (paper Eq. 3), dPhi =
sum_k H_k grad phi(q) . dq. Both arms use the study's mu, alpha, thresholds and window.
Poses: each task's start-to-goal motion at 15% and 30% of the way (the JACO2: the joint-
space line from the authors' start to their goal, which their theta0 plan follows; the
Panda: our opening plan at the same share of the horizon).

    .venv/bin/python scripts/arm_response.py --iact-root ../iact_control

--iact-root: a checkout of the authors' repository (the folder holding src/data/), as for
``phri import iact-control``.
"""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PUSHES = ("12 N down", "1.5 N m righting", "1.5 N m righting, held")
SHARES = (0.15, 0.3)
_STEP = 1e-6  # rad, central differences of the per-waypoint features


def _righting_axis(cup_axis: np.ndarray) -> np.ndarray:
    """Unit axis about which a torque turns the cup axis (3,) towards upright."""
    axis = np.cross(cup_axis, [0.0, 0.0, 1.0])
    norm = np.linalg.norm(axis)
    return axis / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def _wrenches(linear, angular, cup_axis, compliance) -> dict[str, np.ndarray]:
    """The three pushes; held: plus the force that cancels the hand displacement of the
    torque on an arm of joint ``compliance`` (``SimulatedHuman.grip_force`` at grip 1)."""
    from study.humans.simulated import cancelling_wrench

    torque = 1.5 * _righting_axis(cup_axis)
    held = -cancelling_wrench(linear, angular, compliance, torque)
    return {PUSHES[0]: np.r_[0.0, 0.0, -12.0, 0.0, 0.0, 0.0],
            PUSHES[1]: np.r_[0.0, 0.0, 0.0, torque],
            PUSHES[2]: np.r_[held, torque]}


def _update(jacobian, gradient, wrench, *, thresholds, mu, alpha, weights) -> np.ndarray:
    """(cup, table) all-at-once update of one push, linearised (module docstring)."""
    tau = jacobian.T @ wrench
    kept = np.where(np.abs(tau) >= thresholds, tau, 0.0)
    return -alpha * (gradient @ (mu * kept)) * weights.sum()


def _gradient(features, q: np.ndarray) -> np.ndarray:
    """(2, dof) d(cup, table)/dq of one waypoint, by central differences."""
    out = np.empty((2, q.size))
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = _STEP
        out[:, j] = (features(q + dq) - features(q - dq)) / (2 * _STEP)
    return out


class JacoArm:
    """The authors' JACO2 from their URDF (ROOT: their repository), with their features."""

    def __init__(self, root: Path) -> None:
        from study.importers.iact_control.kinematics import JacoModel

        self.protocol = tomllib.loads((ROOT / "protocol" / "hri2018-jaco.toml").read_text())
        model = self.protocol["robot"]["model"]
        self.robot = JacoModel.from_urdf((root / model["urdf"]).read_text(),
                                         joint_names=tuple(model["joint_names"]),
                                         end_effector_frame=model["end_effector_frame"],
                                         source=str(root / model["urdf"]))
        self._data = self.robot.model.createData()
        self._columns = [self.robot.model.joints[self.robot.model.getJointId(name)].idx_v
                         for name in model["joint_names"]]

    def features(self, q: np.ndarray) -> np.ndarray:
        """(cup, table) of one waypoint: |R00| + |R10| and the link's height."""
        from study.importers.iact_control.kinematics import waypoint_features

        cup, table = waypoint_features(self.robot, q[None, :])
        return np.array([cup[0], table[0]])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, dof) the end-effector link's Jacobian, world-aligned (linear; angular)."""
        import pinocchio as pin

        full = pin.computeFrameJacobian(self.robot.model, self._data,
                                        self.robot.pin_configuration(q), self.robot.frame_id,
                                        pin.LOCAL_WORLD_ALIGNED)
        return full[:, self._columns]

    def cup_axis(self, q: np.ndarray) -> np.ndarray:
        """The link's x axis (the authors' cup axis), pointing up."""
        from study.importers.iact_control.kinematics import link_poses

        axis = link_poses(self.robot, q[None, :])[1][0][:, 0]
        return axis if axis[2] >= 0 else -axis


class PandaArm:
    """Our Panda with the protocol's features (cup sin^2(tilt), table height)."""

    def __init__(self, scene, feature_names) -> None:
        from study.robot.features import FeatureSet

        self.scene = scene
        self._features = FeatureSet(scene, feature_names)

    def features(self, q: np.ndarray) -> np.ndarray:
        """(cup, table) of one waypoint (a two-waypoint path: the start is skipped)."""
        return self._features.evaluate(np.vstack([q, q]))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        from study.robot.features import hand_kinematics

        kin = hand_kinematics(self.scene, q[None, :])
        return np.vstack([kin.linear[0], kin.angular[0]])

    def cup_axis(self, q: np.ndarray) -> np.ndarray:
        from study.robot.scene import hand_pose

        return hand_pose(self.scene, q)[1] @ self.scene.cup_axis


def _rows(name, arm, poses, compliance, study) -> list[tuple]:
    rows = []
    for task, share, q in poses:
        jacobian, cup_axis = arm.jacobian(q), arm.cup_axis(q)
        gradient = _gradient(arm.features, q)
        for push, wrench in _wrenches(jacobian[:3], jacobian[3:], cup_axis, compliance).items():
            rows.append((name, task, share, _tilt(cup_axis), push,
                         _update(jacobian, gradient, wrench, **study)))
    return rows


def jaco_rows(root: Path, study) -> list[tuple]:
    arm = JacoArm(root)
    tasks = arm.protocol["tasks"]
    goal = np.array(tasks["one_feature"]["goal"])
    poses = [(task, share, np.array(tasks[task]["start"])
              + share * (goal - np.array(tasks[task]["start"])))
             for task in ("one_feature", "two_feature") for share in SHARES]
    # the JACO2 ran in Kinova's admittance mode: no joint stiffness to weigh by
    return _rows("JACO2", arm, poses, np.ones(goal.size), study)


def panda_rows(study) -> list[tuple]:
    from study.arms.control import PANDA_STIFFNESS, TrackingReference
    from study.assembly import task_world
    from study.design import load_design

    design = load_design(ROOT / "protocol" / "hri2018.toml")
    rows = []
    for task in ("one_feature", "two_feature"):
        world = task_world(design, task)
        plan = world.opening().trajectory
        poses = [(task, share, TrackingReference(plan).at(share * design.planner.horizon)[0])
                 for share in SHARES]
        rows += _rows("Panda", PandaArm(world.scene, design.learned_features), poses,
                      1.0 / np.asarray(PANDA_STIFFNESS), study)
    return rows


def _tilt(cup_axis: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(cup_axis[2])))))


def main() -> None:
    from study.design import load_design
    from study.robot.deform import propagation_vector

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iact-root", required=True, type=Path)
    args = parser.parse_args()
    design = load_design(ROOT / "protocol" / "hri2018.toml")
    study = {"thresholds": np.asarray(design.interaction.torque_thresholds, dtype=float),
             "mu": design.interaction.admittance_gain,
             "alpha": np.asarray(design.learner.alpha, dtype=float),
             "weights": propagation_vector(design.interaction.deformation_window)}
    rows = jaco_rows(args.iact_root, study) + panda_rows(study)
    print("| task | way | push | JACO2 tilt | JACO2 dtheta (cup, table) | Panda tilt | "
          "Panda dtheta (cup, table) |")
    print("|---|---|---|---|---|---|---|")
    by_key = {(arm, task, share, push): (tilt, update)
              for arm, task, share, tilt, push, update in rows}
    for _, task, share, _, push, _ in (r for r in rows if r[0] == "JACO2"):
        (jt, ju), (pt, pu) = by_key["JACO2", task, share, push], by_key["Panda", task, share, push]
        print(f"| {task} | {share:.0%} | {push} | {jt:.0f} deg | ({ju[0]:+.3f}, {ju[1]:+.3f}) "
              f"| {pt:.0f} deg | ({pu[0]:+.3f}, {pu[1]:+.3f}) |")


if __name__ == "__main__":
    main()
