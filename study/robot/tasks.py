"""The study's tasks on the simulated arms: start, goal, theta0 and theta* per task.

The paper's familiarisation task, Task 1 (one feature wrong) and Task 2 (two features wrong),
re-posed for the Panda and the JACO2 of ``scene`` (the JACO2 7-DoF angles of the study do not
fit them). Engineer-facing defaults; the protocol TOML copies them.

Every planner weights efficiency by N - 1 (``efficiency_weight``: the study's weight 1 was
for its few waypoints). Every task carries the cup to a place on the table (hand 0.13 m
above it, so the cup's bottom is 4 cm above the table top; the planner's clearance is
0.12 m). Hand positions in metres, world frame; the participant stands at (0.65, -0.75).
- familiarisation: from a "shelf" pose (hand at (0.25, -0.5, 0.55); JACO (0.22, -0.45, 0.5))
  to a place at (0.5, 0.3, 0.13). Panda: the goal is an upright inverse-kinematics solution
  on another wrist branch, so the default (theta0) trajectory swings the cup to about 31
  degrees tilt mid-task while theta* = (cup 1, table 0) keeps it within 9 degrees ("the
  robot did not initially care about tilting the cup mid-task", paper 4.6). JACO: its six
  joints leave no such branch, so its familiarisation starts with the cup tilted instead.
- one_feature (Task 1): from a hand-over pose near the participant (hand at
  (0.42, -0.45, 0.45); JACO (0.40, -0.46, 0.38): its reach with an upright cup is shorter;
  within 0.4 m of the person, cup upright) to a joint goal with the hand at
  (0.45, 0.42, 0.13). theta0 = (0, 0) plans the straight joint-space line, visibly too high
  (mean hand height about 0.27 m); theta* = (cup 0, table 1) drops towards the clearance
  (mean 0.15 m).
- two_feature (Task 2): the same hand-over pose with the cup tilted by about 34 degrees
  (Panda joint 6, JACO joint 5 turned by 0.6 rad: the analogue of the study's joint 7 at
  200 degrees) and a hand-position goal at the same place; theta* = (cup 1, table 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from study.robot.planner import STUDY_HORIZON, ArmPlanner, PlannerOptions
from study.robot.scene import Scene, hand_pose, load_scene

LEARNED_FEATURES = ("cup", "table")  # the study's learned features, in protocol order
N_WAYPOINTS = 20


@dataclass(frozen=True)
class TaskSpec:
    """One task: what the robot starts believing (theta0), what the person wants (theta*).

    feature_names: learned features, the order of theta0 / theta_star (F,); start: (dof,)
    joint angles; exactly one of goal_q (dof,) joint goal or goal_position (3,) hand-position
    goal (m, world frame); n_waypoints: N of the planner; horizon: T in seconds;
    efficiency_weight: the fixed weight of efficiency, default N - 1 (``efficiency_weight``).
    """

    name: str
    robot: str
    feature_names: tuple[str, ...]
    theta0: np.ndarray
    theta_star: np.ndarray
    start: np.ndarray
    goal_q: np.ndarray | None = None
    goal_position: np.ndarray | None = None
    n_waypoints: int = N_WAYPOINTS
    horizon: float = STUDY_HORIZON
    description: str = field(default="", compare=False)
    efficiency_weight: float | None = None

    def __post_init__(self) -> None:
        names = tuple(self.feature_names)
        object.__setattr__(self, "feature_names", names)
        for attribute in ("theta0", "theta_star", "start", "goal_q", "goal_position"):
            value = getattr(self, attribute)
            if value is None:
                continue
            array = np.array(value, dtype=float)
            if array.ndim != 1 or not np.all(np.isfinite(array)):
                raise ValueError(f"task {self.name!r}: {attribute} must be a finite vector")
            array.setflags(write=False)
            object.__setattr__(self, attribute, array)
        for attribute in ("theta0", "theta_star"):
            if getattr(self, attribute).shape != (len(names),):
                raise ValueError(
                    f"task {self.name!r}: {attribute} needs one weight per feature {names}"
                )
        if (self.goal_q is None) == (self.goal_position is None):
            raise ValueError(f"task {self.name!r}: give exactly one of goal_q, goal_position")
        if self.goal_position is not None and self.goal_position.shape != (3,):
            raise ValueError(f"task {self.name!r}: goal_position must have 3 entries")
        if self.goal_q is not None and self.goal_q.shape != self.start.shape:
            raise ValueError(f"task {self.name!r}: goal_q and start differ in length")
        if self.n_waypoints < 3 or not self.horizon > 0:
            raise ValueError(f"task {self.name!r}: needs n_waypoints >= 3 and horizon > 0")
        if self.efficiency_weight is not None and not self.efficiency_weight > 0:
            raise ValueError(f"task {self.name!r}: efficiency_weight must be positive")

    def planner(
        self, scene: Scene | None = None, *, options: PlannerOptions | None = None
    ) -> ArmPlanner:
        """The ``ArmPlanner`` of this task (on ``scene``, default ``load_scene(robot)``)."""
        scene = load_scene(self.robot) if scene is None else scene
        if scene.robot_name != self.robot:
            raise ValueError(f"task {self.name!r} is for {self.robot}, not {scene.robot_name}")
        return ArmPlanner(
            scene,
            start=self.start,
            goal_q=self.goal_q,
            goal_position=self.goal_position,
            feature_names=self.feature_names,
            n_waypoints=self.n_waypoints,
            horizon=self.horizon,
            efficiency_weight=efficiency_weight(self.n_waypoints)
            if self.efficiency_weight is None else self.efficiency_weight,
            options=options,
        )  # fmt: skip


def efficiency_weight(n_waypoints: int) -> float:
    """The fixed efficiency weight for N waypoints: N - 1.

    Efficiency sum_k ||q_k - q_{k-1}||^2 of a given path shrinks as 1 / (N - 1) when it is
    cut into more waypoints, while the learned features are sums over N - 1 waypoints and
    grow with N. The study's weight 1 belonged to its few waypoints; at N = 20 with weight 1
    a cup weight of -0.05 tipped the planned cup from 31 to 83 degrees, so single learning
    updates swung the arm by tens of centimetres and the cup hit the table while the
    participant pushed. Weighted by N - 1, efficiency is T * integral ||dq/dt||^2 dt
    (T the horizon; the waypoints are T / (N - 1) apart), independent of N for a path.
    """
    return float(n_waypoints - 1)


def solve_ik(
    scene: Scene,
    position: np.ndarray,
    *,
    axis: np.ndarray = (0.0, 0.0, 1.0),
    seed: np.ndarray | None = None,
    regularisation: float = 0.01,
) -> np.ndarray:
    """Joint angles (dof,) putting the hand at ``position`` (3,) with the cup's axis along
    ``axis`` (3,), near ``seed`` (default home), within the joint limits (5 cm margin).

    Bounded least squares (scipy); how the task poses below were derived. Check the result
    with ``hand_pose``: an unreachable target returns the closest configuration found.
    """
    position, axis = np.asarray(position, dtype=float), np.asarray(axis, dtype=float)
    seed = scene.home if seed is None else np.asarray(seed, dtype=float)
    lower, upper = scene.q_lower + 0.05, scene.q_upper - 0.05
    data = scene.pin_model.createData()

    def residual(q):
        p, rotation = hand_pose(scene, q, data)
        return np.concatenate(
            [p - position, rotation @ scene.cup_axis - axis, regularisation * (q - seed)]
        )

    result = scipy.optimize.least_squares(residual, np.clip(seed, lower, upper),
                                          bounds=(lower, upper))  # fmt: skip
    return result.x


# Poses from solve_ik (rounded to 1 mrad) at the hand positions in the module docstring.
_POSES = {
    "panda": {
        "shelf": (-0.58, 0.045, -0.545, -1.449, 0.023, 1.487, 0.785),
        "shelf_place": (-0.633, 1.117, 1.345, -2.002, -1.226, 1.946, -2.438),
        "handover": (-0.482, 0.183, -0.378, -1.534, 0.068, 1.705, 0.785),
        "place": (0.442, 0.488, 0.321, -1.964, -0.226, 2.418, 0.785),
        "tilt_joint": 5,
    },
    "jaco": {
        "shelf": (-0.435, 3.726, 2.646, 3.142, 1.081, 0.0),
        "shelf_place": (-2.094, 4.0, 1.927, 3.142, 2.073, 0.0),
        "handover": (-0.7, 4.027, 2.813, 3.142, 1.215, 0.0),
        "place": (-2.305, 4.081, 2.102, 3.142, 1.979, 0.0),
        "tilt_joint": 4,
    },
}
TILT = 0.6  # rad added to the tilt joint for a tilted cup (about 34 degrees)
PLACE_POSITION = (0.45, 0.42, 0.13)  # m, where the cup is put down (Tasks 1 and 2)
SHELF_PLACE_POSITION = (0.5, 0.3, 0.13)  # m, the familiarisation's place
# m, the hand-over and shelf hand positions; the JACO's reach with an upright cup is shorter
HANDOVER_POSITION = {"panda": (0.42, -0.45, 0.45), "jaco": (0.40, -0.46, 0.38)}
SHELF_POSITION = {"panda": (0.25, -0.5, 0.55), "jaco": (0.22, -0.45, 0.50)}


def default_tasks(robot: str = "panda") -> dict[str, TaskSpec]:
    """The familiarisation, one_feature and two_feature tasks for ``robot``."""
    if robot not in _POSES:
        raise ValueError(f"no default tasks for robot {robot!r}; choose from {sorted(_POSES)}")
    poses = _POSES[robot]
    tilted_handover = np.array(poses["handover"])
    tilted_handover[poses["tilt_joint"]] += TILT
    if robot == "panda":
        familiarisation_start = np.array(poses["shelf"])
        familiarisation_text = "shelf to table; the default trajectory tilts the cup mid-task"
    else:
        familiarisation_start = np.array(poses["shelf"])
        familiarisation_start[poses["tilt_joint"]] += TILT
        familiarisation_text = "shelf to table; the cup starts tilted (JACO: no tilting branch)"
    common = {"robot": robot, "feature_names": LEARNED_FEATURES, "theta0": (0.0, 0.0)}
    return {
        "familiarisation": TaskSpec(
            name="familiarisation", theta_star=(1.0, 0.0), start=familiarisation_start,
            goal_q=poses["shelf_place"], description=familiarisation_text, **common,
        ),
        "one_feature": TaskSpec(
            name="one_feature", theta_star=(0.0, 1.0), start=poses["handover"],
            goal_q=poses["place"],
            description="hand-over pose to the table; only the table weight is wrong",
            **common,
        ),
        "two_feature": TaskSpec(
            name="two_feature", theta_star=(1.0, 1.0), start=tilted_handover,
            goal_position=PLACE_POSITION,
            description="tilted cup from the hand-over pose to a place on the table; "
            "cup and table weights are wrong",
            **common,
        ),
    }  # fmt: skip
