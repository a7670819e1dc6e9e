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


def _held_force(linear: np.ndarray, angular: np.ndarray, torque: np.ndarray,
                compliance: np.ndarray) -> np.ndarray:
    """The force that cancels the hand displacement of ``torque`` on an arm of joint
    ``compliance`` (dof,) (``SimulatedHuman.grip_force`` at grip 1)."""
    weighted = linear * compliance
    return -np.linalg.solve(weighted @ linear.T, weighted @ (angular.T @ torque))


def _wrenches(linear, angular, cup_axis, compliance) -> dict[str, np.ndarray]:
    torque = 1.5 * _righting_axis(cup_axis)
    return {PUSHES[0]: np.r_[0.0, 0.0, -12.0, 0.0, 0.0, 0.0],
            PUSHES[1]: np.r_[0.0, 0.0, 0.0, torque],
            PUSHES[2]: np.r_[_held_force(linear, angular, torque, compliance), torque]}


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


def jaco_rows(root: Path, study) -> list[tuple]:
    import pinocchio as pin

    from study.importers.iact_control.kinematics import JacoModel, link_poses, waypoint_features

    protocol = tomllib.loads((ROOT / "protocol" / "hri2018-jaco.toml").read_text())
    model_table = protocol["robot"]["model"]
    robot = JacoModel.from_urdf((root / model_table["urdf"]).read_text(),
                                joint_names=tuple(model_table["joint_names"]),
                                end_effector_frame=model_table["end_effector_frame"],
                                source=str(root / model_table["urdf"]))
    data = robot.model.createData()
    columns = [robot.model.joints[robot.model.getJointId(name)].idx_v
               for name in model_table["joint_names"]]

    def features(q):
        cup, table = waypoint_features(robot, q[None, :])
        return np.array([cup[0], table[0]])

    goal = np.array(protocol["tasks"]["one_feature"]["goal"])
    rows = []
    for task in ("one_feature", "two_feature"):
        start = np.array(protocol["tasks"][task]["start"])
        for share in SHARES:
            q = start + share * (goal - start)
            jacobian = pin.computeFrameJacobian(robot.model, data, robot.pin_configuration(q),
                                                robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
            jacobian = jacobian[:, columns]
            cup_axis = link_poses(robot, q[None, :])[1][0][:, 0]  # the link's x axis
            cup_axis = cup_axis if cup_axis[2] >= 0 else -cup_axis
            gradient = _gradient(features, q)
            # the JACO2 ran in Kinova's admittance mode: no joint stiffness to weigh by
            wrenches = _wrenches(jacobian[:3], jacobian[3:], cup_axis, np.ones(q.size))
            for push, wrench in wrenches.items():
                rows.append(("JACO2", task, share, _tilt(cup_axis), push,
                             _update(jacobian, gradient, wrench, **study)))
    return rows


def panda_rows(study) -> list[tuple]:
    from study.arms.control import PANDA_STIFFNESS, TrackingReference
    from study.assembly import task_world
    from study.design import load_design
    from study.robot.features import FeatureSet, hand_kinematics
    from study.robot.scene import hand_pose

    design = load_design(ROOT / "protocol" / "hri2018.toml")
    rows = []
    for task in ("one_feature", "two_feature"):
        world = task_world(design, task)
        features_of = FeatureSet(world.scene, design.learned_features)
        plan = world.opening().trajectory

        def features(q, _features=features_of):  # a waypoint's own values (the start is skipped)
            return _features.evaluate(np.vstack([q, q]))

        for share in SHARES:
            q = TrackingReference(plan).at(share * design.planner.horizon)[0]
            kin = hand_kinematics(world.scene, q[None, :])
            jacobian = np.vstack([kin.linear[0], kin.angular[0]])
            cup_axis = hand_pose(world.scene, q)[1] @ world.scene.cup_axis
            gradient = _gradient(features, q)
            wrenches = _wrenches(kin.linear[0], kin.angular[0], cup_axis,
                                 1.0 / np.asarray(PANDA_STIFFNESS))
            for push, wrench in wrenches.items():
                rows.append(("Panda", task, share, _tilt(cup_axis), push,
                             _update(jacobian, gradient, wrench, **study)))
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
