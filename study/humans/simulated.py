"""Simulated participants: people who know theta*, want the arm on their own optimal
trajectory and push its hand (a force and a torque) when it strays (paper Section 3),
with what the recorded study shows people do (paper Sections 1 and 5, Fig. 1):

- they watch first and teach for a while: no push before ``onset`` or after ``stop`` s,
  and for at most ``budget`` s of pushing in a trial, whatever is still wrong (the
  recorded people pushed about 2 s per trial whether one aspect was wrong or two);
- they judge the robot's plan, not only where the hand is now: what is wrong is the plan's
  error over the next ``lookahead`` s against their own trajectory (the study showed them
  the default and the desired trajectory before each condition, paper 4.6), so they keep
  teaching while the plan is still wrong although every plan ends at the same goal; they
  see a new plan only ``perception_delay`` s after the robot adopted it, as the arm's
  motion shows it, and so push on for a while after it is right;
- they push in bouts (``push_duration``) separated by pauses (``pause``), gamma-distributed
  (``bout_shape``), each one way (a height a push overshot counts as fixed);
- a push grows over ``ramp_time`` until they see the robot yield, then holds: they push as
  hard as it takes, up to their limits (``max_force``, ``max_torque``), and its errors
  grow with it (signal-dependent noise, ``noise_force``, ``noise_torque``);
- they attend to the aspects that are wrong (the hand's height, the cup's tilt) either
  together or one at a time, the most salient (largest error relative to what they
  tolerate) first (``attention``);
- a push meant for one aspect changes the other: pushing the hand down also tilts the cup
  (``bias``) and turning the cup upright also presses the hand down (``tilt_coupling``);
  holding the hand, they resist part of the motion they do not mean (``grip``): the cup's
  turn while they move the hand, the hand's shift while they turn the cup; told the robot
  learns one aspect per push, they couple less (``isolation``) and may grip harder
  (``isolation_grip``, ``PersonParameters.told``);
- an aspect that was right at the start and went wrong through the robot's learning is
  undone only with probability ``undo`` per push.

Kinds: optimal (pushes exactly towards the desired pose), noisy (Gaussian, time-correlated
errors in the push) and biased (pushing the hand down also tilts the cup). The person acts
only through the wrench they apply; the robot measures it with its observer. Every random
draw comes from the Generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from study.arms.base import ArmState
from study.arms.control import TrackingReference
from study.humans.base import SIMULATED_KINDS
from study.robot.features import hand_kinematics
from study.robot.scene import Scene, hand_pose
from study.robot.types import Trajectory

ASPECTS = ("height", "tilt")  # what the person sees wrong: hand position, cup tilt
ATTENTION_MODES = ("together", "sequential")
_PLAN_SAMPLE_PERIOD = 0.25  # s between the opening plan's poses the person compares


_NONNEGATIVE = ("force_gain", "torque_gain", "max_force", "max_torque", "noise_force",
                "noise_torque", "bias", "reaction_delay", "horizontal_weight", "onset",
                "pause", "lookahead", "perception_delay", "ramp_time", "overshoot")
_SHARES = ("undo", "grip", "isolation", "isolation_grip")  # in [0, 1]
_POSITIVE = ("position_margin", "tilt_margin", "noise_correlation_time", "decision_period",
             "push_duration", "bout_shape", "budget")
_MAY_BE_INFINITE = ("push_duration", "budget")


@dataclass(frozen=True)
class PersonParameters:
    """One simulated participant.

    Effort: force_gain (N per m of hand position error), torque_gain (N m per rad of cup
    tilt error); max_force (N) and max_torque (N m): how hard they push at most.
    Tolerance: position_margin (m) and tilt_margin (rad): errors they tolerate (an aspect is
    wrong above its margin and fixed below half of it); horizontal_weight: how much of the
    horizontal position error they push against (1: all of it; people are told the robot
    knows the cup's tilt and the distance to the table, so a timing difference along the
    path is mostly left alone).
    Noise: noise_force (N) and noise_torque (N m): standard deviation per axis of the
    Gaussian error of their push at its full force (max_force, max_torque), proportional to
    the push's size below it (signal-dependent motor noise), correlated over
    noise_correlation_time s.
    Coupling (Fig. 1): bias (m): lever of the unintended cup torque of a downward push
    (torque = bias x downward force about the horizontal axis across the person's line of
    sight); tilt_coupling (N per N m): vertical force that comes with turning the cup
    (positive: the hand is pressed down).
    Timing: onset and stop (s of the trial): no push before onset or after stop;
    budget (s): how long they push in all in one trial; once it is spent they stop (a
    push ends, no new one starts) whatever is still wrong (inf: no limit);
    reaction_delay (s): an error has to persist (or be gone) this long before they start
    (or stop) pushing; push_duration (s): mean length of one push (gamma, see bout_shape;
    inf: until the aspect is fixed); pause (s): mean rest between two pushes (gamma);
    decision_period (s) between updates of their push.
    Attention: attention "together" (every wrong aspect in one push) or "sequential" (one
    aspect per push, the most salient first, held until it is fixed or the push ends);
    undo: probability that a push also addresses an aspect that was right on the robot's
    opening plan and went wrong since (unintended learning).
    Judgement: lookahead (s): what they judge is the robot's plan over the next lookahead s
    (its waypoints after now), averaged, against their own trajectory at the same times;
    0: the hand where it is now against where their trajectory has it now;
    perception_delay (s): a new plan becomes visible to them only this long after the robot
    adopted it (they see it in the arm's motion, which joins a new plan over about 1 s).
    bout_shape: shape of the gamma distributions of push and pause lengths (1: exponential;
    the recorded pushes and pauses vary with a coefficient of variation of about 0.6, 2.5).
    Effort: ramp_time (s): a push, its noise with it, grows from nothing to its full force
    over this time and stops growing once they see the robot yield (its first new plan
    during the push, perception_delay + reaction_delay s later): people push only as hard
    as it takes (the recorded torques sit just above the thresholds); 0: full force at
    once.
    Grip: grip (0-1): the share of the unintended hand motion that their push would cause
    on the arm (under its joint stiffness) that they resist with their hand: the rotation
    of a force (holding the cup's orientation while moving it, ``grip_torque``) and the
    translation of a torque (holding the cup in place while turning it, ``grip_force``); 1:
    a pure translation or a pure turn, 0: a bare force or torque; isolation (0-1):
    what they do when told the robot learns one aspect per push (``told``): both couplings
    shrink by this share, and the grip closes isolation x isolation_grip of its gap to 1;
    isolation_grip (0-1): 1, told people also hold the cup's orientation harder while
    moving the hand (the fits up to hri2018-fitted-budget); 0, they push as cleanly but
    grip as they always do (told one-at-a-time, the recorded people's pushes loaded the
    wrist joints less, not more: ``study.calibration.summaries.wrist_share``).
    Target: overshoot (>= 0): what they want of an aspect that was wrong on the robot's
    opening plan lies beyond the plan of theta*, by this share of how far theta*'s plan is
    from the opening one, pose by pose: height target p* + overshoot (p* - p_open) and tilt
    target max(0, tilt* + overshoot (tilt* - tilt_open)). 0: theta*'s plan is what they
    want, so they stop once the robot plans it; above 0 they push on at theta*, where the
    learner clips the weight (the recorded people made 57-62% of their one-at-a-time
    updates with a weight already at its clip, ``study.calibration.summaries.at_clip``).
    """

    force_gain: float = 400.0
    torque_gain: float = 10.0
    max_force: float = 30.0
    max_torque: float = 5.0
    position_margin: float = 0.03
    tilt_margin: float = 0.12
    noise_force: float = 0.0
    noise_torque: float = 0.0
    noise_correlation_time: float = 0.3
    bias: float = 0.0
    tilt_coupling: float = 0.0
    reaction_delay: float = 0.2
    decision_period: float = 0.01
    horizontal_weight: float = 0.1
    onset: float = 0.0
    stop: float = math.inf
    budget: float = math.inf
    push_duration: float = math.inf
    pause: float = 0.0
    attention: str = "together"
    undo: float = 1.0
    lookahead: float = 0.0
    perception_delay: float = 0.0
    ramp_time: float = 0.0
    grip: float = 0.0
    isolation: float = 0.0
    isolation_grip: float = 1.0
    bout_shape: float = 1.0
    overshoot: float = 0.0

    def __post_init__(self) -> None:
        for name in _NONNEGATIVE:
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"PersonParameters.{name} must be finite and >= 0, got "
                                 f"{value}")
        for name in _POSITIVE:
            value = getattr(self, name)
            if math.isnan(value) or value <= 0 or (name not in _MAY_BE_INFINITE
                                                   and not math.isfinite(value)):
                raise ValueError(f"PersonParameters.{name} must be > 0, got {value}")
        if not math.isfinite(self.tilt_coupling):
            raise ValueError(f"PersonParameters.tilt_coupling must be finite, got "
                             f"{self.tilt_coupling}")
        if math.isnan(self.stop) or self.stop < self.onset:
            raise ValueError(f"PersonParameters.stop must be >= onset {self.onset}, got "
                             f"{self.stop}")
        if self.attention not in ATTENTION_MODES:
            raise ValueError(f"PersonParameters.attention must be one of {ATTENTION_MODES}, "
                             f"got {self.attention!r}")
        for name in _SHARES:
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"PersonParameters.{name} must be in [0, 1], got {value}")

    def told(self, one_aspect: bool) -> PersonParameters:
        """This person in a condition whose instructions (paper 4.6) say that the robot
        learns one aspect per push (``one_aspect``; for a strategy,
        ``study.robot.learner_factory.updates_one_feature``): they push more cleanly, grip
        + isolation x isolation_grip x (1 - grip), couplings x (1 - isolation); otherwise
        (all-at-once, or a learner that moves every weight) they push as they are."""
        if not one_aspect or self.isolation == 0:
            return self
        keep = 1.0 - self.isolation
        tighter = self.isolation * self.isolation_grip
        return replace(self, grip=self.grip + tighter * (1.0 - self.grip),
                       bias=self.bias * keep, tilt_coupling=self.tilt_coupling * keep)


def parameters_for_kind(kind: str, base: PersonParameters | None = None) -> PersonParameters:
    """The preset of ``kind`` ("optimal", "noisy", "biased") on top of ``base``.

    optimal: no noise, no coupling; noisy: push errors of 8 N and 0.8 N m per axis (about
    a third of a firm push), no coupling; biased: no noise, a downward push of 30 N also
    applies 1.5 N m of cup-tilting torque. The timing and attention of ``base`` are kept.
    """
    base = PersonParameters() if base is None else base
    if kind == "optimal":
        return replace(base, noise_force=0.0, noise_torque=0.0, bias=0.0, tilt_coupling=0.0)
    if kind == "noisy":
        return replace(base, noise_force=8.0, noise_torque=0.8, bias=0.0, tilt_coupling=0.0)
    if kind == "biased":
        return replace(base, noise_force=0.0, noise_torque=0.0, bias=0.05)
    raise ValueError(f"unknown simulated human kind {kind!r}; choose one of {SIMULATED_KINDS}")


def _clip_norm(vector: np.ndarray, bound: float) -> np.ndarray:
    norm = math.sqrt(float(vector @ vector))
    return vector * (bound / norm) if norm > bound else vector


def _tilt(axis: np.ndarray) -> float:
    """Angle (rad) between a cup axis (3,) and upright."""
    return math.acos(min(1.0, max(-1.0, float(axis[2]))))


def cancelling_wrench(rows: np.ndarray, other: np.ndarray, compliance: np.ndarray,
                      push: np.ndarray) -> np.ndarray:
    """(3,) the part of a wrench along ``rows`` (the hand Jacobian's 3 rows of one kind,
    (3, dof)) that cancels the hand motion of that kind which ``push`` along ``other`` would
    cause on an arm of joint ``compliance`` (dof,): (A K^-1 A^T)^-1 A K^-1 B^T push."""
    weighted = rows * compliance  # A K^-1
    return np.linalg.solve(weighted @ rows.T, weighted @ (other.T @ push))


def _towards_upright(axis: np.ndarray) -> np.ndarray:
    """Unit rotation axis (3,) that turns the cup axis (3,) towards upright (axis x e_z
    normalised; zeros when the cup is upright)."""
    norm = math.hypot(axis[0], axis[1])
    return np.array([axis[1] / norm, -axis[0] / norm, 0.0]) if norm > 1e-9 else np.zeros(3)


class SimulatedHuman:
    """A participant who wants the arm on ``desired`` (their xi_H* = argmin theta* . Phi).

    At every decision (``decision_period``) they compare the arm's hand with where their
    desired trajectory has it at time t, in the terms they were told the robot knows: the
    hand's position error e (m; mostly its height, see ``horizontal_weight``) and how much
    more the cup is tilted than on their trajectory (rad). Each aspect's salience is its
    error over its margin. Between ``onset`` and ``stop``, once an aspect they attend to
    is above its margin for ``reaction_delay`` s, they start a push of a drawn length (at
    most what is left of their ``budget`` of pushing time in the trial): the
    force clip(force_gain e) for the height and the torque clip(torque_gain x excess tilt)
    that turns the cup towards upright for the tilt (only the attended aspect when
    ``attention`` is sequential), plus the couplings and their noise. The push ends when
    the attended aspects are below half their margins (a height the push overshot counts
    as fixed: a push pushes one way) for ``reaction_delay`` s or its time is up, followed
    by a drawn pause. Between decisions the push is held.

    With ``lookahead`` > 0 the errors are those of the robot's plan over the next
    lookahead s (``plan_errors``) instead of the hand's now (``errors``): the mean height
    error and the mean excess tilt of its waypoints, the torque turning the cup about the
    axis that rights the most tilted of them. With ``grip`` > 0 the push's force comes with
    the torque that cancels that share of the hand rotation the force would cause on the
    arm (``grip_torque``, joint stiffness ``stiffness``), and its torque with the force that
    cancels that share of the hand's displacement (``grip_force``).

    Which aspects were wrong from the start is read from the first plan they see (the
    robot's opening plan, as the study showed participants the default trajectory); any
    other aspect that goes wrong later is the robot's unintended learning (``undo``).

    scene: for the hand pose of the desired trajectory; desired: the person's optimal
    trajectory on the trial clock; params: who they are; rng: their randomness; stiffness:
    (dof,) N m / rad, the arm's joint stiffness they feel (default: equal on every joint).
    """

    def __init__(self, scene: Scene, desired: Trajectory, params: PersonParameters, *,
                 rng: np.random.Generator, kind: str = "custom",
                 stiffness: np.ndarray | None = None) -> None:
        self.scene = scene
        self.desired = desired
        self.params = params
        self.kind = kind
        self._rng = rng
        self._data = scene.pin_model.createData()
        stiffness = np.ones(scene.dof) if stiffness is None else np.asarray(stiffness,
                                                                            dtype=float)
        if stiffness.shape != (scene.dof,) or not np.all(np.isfinite(stiffness)) or (
                np.any(stiffness <= 0)):
            raise ValueError(f"stiffness must be {scene.dof} positive numbers, got {stiffness}")
        self._compliance = 1.0 / stiffness
        # (time first passed, the plan, its waypoints' times, positions, axes): the plan
        # they see and the newer ones not yet visible
        self._seen: list[tuple[float, Trajectory, tuple[np.ndarray, ...]]] = []
        self._plan: Trajectory | None = None  # the newest plan passed to act
        self._effort = 0.0  # share of the push's full force reached (ramp_time)
        self._push_start = 0.0  # when the current push started
        self._pushed = 0.0  # s of pushing in the pushes that ended (budget)
        self._push_plan: Trajectory | None = None  # the plan when the push started
        self._responded_at: float | None = None  # when the robot first replanned in it
        # whether the height error is up (+1) or down (-1) now and at the push's start: a
        # push pushes one way, and a height overshot by it counts as fixed
        self._height_sign = self._push_sign = 1.0
        # The desired hand pose sampled on the decision grid of the tracked (splined) path.
        times = np.arange(desired.times[0], desired.times[-1] + params.decision_period,
                          params.decision_period)
        self._grid_start = float(times[0])
        self._grid_times = times
        self._desired_position, desired_axes = self._poses(desired, times)
        self._desired_tilt = [_tilt(axis) for axis in desired_axes]  # per grid point
        self._person = np.asarray(scene.person_position, dtype=float)
        self._axis_weights = np.array([params.horizontal_weight, params.horizontal_weight, 1.0])
        self._noise = np.zeros(6)
        # the noise process's constants (params are frozen): decay per decision and
        # sqrt(1 - decay^2) x the stationary standard deviation per axis
        self._noise_decay = math.exp(-params.decision_period / params.noise_correlation_time)
        self._noise_scale = None if params.noise_force == 0 and params.noise_torque == 0 else (
            math.sqrt(1 - self._noise_decay**2)
            * np.repeat([params.noise_force, params.noise_torque], 3))
        self._wrench = np.zeros(6)
        self._attended: tuple[str, ...] = ()  # aspects of the current push (empty: none)
        self._push_end = math.inf
        self._rest_until = -math.inf
        self._since: float | None = None  # when the current wish to switch began
        self._next_decision = -math.inf
        self.intended: tuple[str, ...] | None = None  # wrong on the opening plan

    @property
    def pushing(self) -> bool:
        return bool(self._attended)

    def _poses(self, trajectory: Trajectory, times: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Hand positions (T, 3) and cup axes (T, 3) of the tracked ``trajectory``."""
        reference = TrackingReference(trajectory)
        positions, axes = [], []
        for t in times:
            position, rotation = hand_pose(self.scene, reference.at(float(t))[0], self._data)
            positions.append(position)
            axes.append(rotation @ self.scene.cup_axis)
        return np.array(positions), np.array(axes)

    @property
    def next_decision(self) -> float:
        """Trial time (s) of the next decision: before it ``act`` returns the same wrench
        whatever the state, so a simulation may run the cycles up to it in one go."""
        return self._next_decision

    def _desired_at(self, t: float) -> tuple[np.ndarray, float]:
        """What they want at time t: hand position (3,) and cup tilt (rad), ``overshoot``
        included once they have seen the opening plan."""
        k = self._grid_index(t)
        return self._desired_position[k], self._desired_tilt[k]

    def _overshoot_targets(self, opening: Trajectory) -> None:
        """Move the targets of the aspects wrong on ``opening`` (``intended``) beyond
        theta*'s plan by ``overshoot`` (``PersonParameters``), on the decision grid."""
        shift = self.params.overshoot
        positions, axes = self._poses(opening, self._grid_times)
        if "height" in self.intended:
            self._desired_position = self._desired_position + shift * (
                self._desired_position - positions)
        if "tilt" in self.intended:
            self._desired_tilt = [max(0.0, tilt + shift * (tilt - _tilt(axis)))
                                  for tilt, axis in zip(self._desired_tilt, axes, strict=True)]

    def _grid_index(self, t: float) -> int:
        k = round((t - self._grid_start) / self.params.decision_period)
        return min(max(k, 0), len(self._desired_position) - 1)

    def errors(self, t: float, state: ArmState) -> tuple[np.ndarray, float, np.ndarray]:
        """What the person sees wrong at time t: (position error (3,) m, horizontal parts
        scaled by horizontal_weight; excess tilt (rad) of the cup over the tilt of their
        desired trajectory, positive when too tilted; unit axis (3,) that rotates the cup
        towards upright)."""
        k = self._grid_index(t)
        axis = state.ee_rotation @ self.scene.cup_axis
        error = (self._desired_position[k] - state.ee_position) * self._axis_weights
        # the same operations as on the (3,) arrays, on Python floats (the same doubles)
        a0, a1, a2 = axis.tolist()
        norm = math.hypot(a0, a1)
        towards_upright = (np.array([a1 / norm, -a0 / norm, 0.0 / norm]) if norm > 1e-9
                           else np.zeros(3))  # axis x e_z, normalised
        tilt = math.acos(min(1.0, max(-1.0, a2)))  # _tilt(axis)
        return error, tilt - self._desired_tilt[k], towards_upright

    def _poses_of_plan(self, t: float, plan: Trajectory
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times (N,), hand positions (N, 3), cup axes (N, 3)) of the waypoints of the plan
        the person sees at time t: the plan the robot had ``perception_delay`` s ago (they
        see a new plan only as the arm's motion shows it), the first one they saw before
        that. Each plan's poses are computed once (the trial replans at most at 10 Hz)."""
        if not self._seen or self._seen[-1][1] is not plan:
            kin = hand_kinematics(self.scene, plan.waypoints, jacobians=False)
            self._seen.append((t, plan, (np.asarray(plan.times, dtype=float), kin.position,
                                         kin.axis)))
        shown = t - self.params.perception_delay
        while len(self._seen) > 1 and self._seen[1][0] <= shown:
            self._seen.pop(0)  # a newer plan is visible by now
        return self._seen[0][2]

    def plan_errors(self, t: float, state: ArmState, plan: Trajectory
                    ) -> tuple[np.ndarray, float, np.ndarray]:
        """What the person sees wrong in the robot's plan at time t: the mean over the
        plan's waypoints in (t, t + lookahead] of (their trajectory's hand position - the
        plan's) (3,) m, horizontal parts scaled by horizontal_weight, and of the plan's
        excess tilt over theirs (rad, the positive parts), and the unit axis (3,) that
        rights the cup of the most tilted of those waypoints (the hand's own when none is
        too tilted). No waypoint left: no error."""
        times, positions, axes = self._poses_of_plan(t, plan)
        ahead = np.flatnonzero((times > t) & (times <= t + self.params.lookahead))
        if ahead.size == 0:
            return np.zeros(3), 0.0, np.zeros(3)
        errors = np.empty((ahead.size, 3))
        excess = np.empty(ahead.size)
        for row, k in enumerate(ahead):
            desired_position, desired_tilt = self._desired_at(float(times[k]))
            errors[row] = (desired_position - positions[k]) * self._axis_weights
            excess[row] = max(0.0, _tilt(axes[k]) - desired_tilt)
        worst = axes[ahead[int(np.argmax(excess))]] if excess.max() > 0 else (
            state.ee_rotation @ self.scene.cup_axis)
        return errors.mean(axis=0), float(excess.mean()), _towards_upright(worst)

    def hand_jacobian(self, state: ArmState) -> tuple[np.ndarray, np.ndarray]:
        """(Jv, Jw), each (3, dof): the hand's linear and angular Jacobian at ``state``."""
        kin = hand_kinematics(self.scene, state.q[None, :])
        return kin.linear[0], kin.angular[0]

    def grip_torque(self, force: np.ndarray, state: ArmState, *,
                    jacobian: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(3,) N m: the torque with which the person, holding the hand, resists ``grip``
        of the rotation that ``force`` alone would give it on the arm. Quasi-statically a
        wrench w moves the joints by K^-1 J^T w and turns the hand by Jw K^-1 J^T w (J =
        (Jv; Jw) at the hand, K the joint stiffness); the torque that cancels the turn is
        T = -(Jw K^-1 Jw^T)^-1 Jw K^-1 Jv^T force. ``jacobian``: ``hand_jacobian(state)``
        when the caller has it."""
        if self.params.grip == 0 or not np.any(force):
            return np.zeros(3)
        linear, angular = self.hand_jacobian(state) if jacobian is None else jacobian
        return -self.params.grip * cancelling_wrench(angular, linear, self._compliance, force)

    def grip_force(self, torque: np.ndarray, state: ArmState, *,
                   jacobian: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(3,) N: the other half of the grip. Turning the cup, the person holds the hand
        where it is and resists ``grip`` of the displacement that ``torque`` alone would
        give it on the arm, F = -(Jv K^-1 Jv^T)^-1 Jv K^-1 Jw^T torque (``grip_torque``'s
        quasi-static arm): righting a cup does not also move it. On an arm whose wrist
        joints are parallel to its elbow (the Panda's 2, 4 and 6) a bare cup-righting
        torque also loads the elbow above its threshold and the robot reads a height
        correction; the recorded study's cup corrections left the table weight alone."""
        if self.params.grip == 0 or not np.any(torque):
            return np.zeros(3)
        linear, angular = self.hand_jacobian(state) if jacobian is None else jacobian
        return -self.params.grip * cancelling_wrench(linear, angular, self._compliance, torque)

    def wrong_on(self, plan: Trajectory) -> tuple[str, ...]:
        """The aspects whose error exceeds its margin somewhere along ``plan`` (the
        person's reading of the robot's default trajectory, Section 4.6)."""
        times = np.arange(plan.times[0], plan.times[-1] + 1e-9, _PLAN_SAMPLE_PERIOD)
        positions, axes = self._poses(plan, times)
        height = tilt = 0.0
        for t, position, axis in zip(times, positions, axes, strict=True):
            desired_position, desired_tilt = self._desired_at(float(t))
            error = (desired_position - position) * self._axis_weights
            height = max(height, math.sqrt(float(error @ error)))
            tilt = max(tilt, _tilt(axis) - desired_tilt)
        wrong = {"height": height > self.params.position_margin,
                 "tilt": tilt > self.params.tilt_margin}
        return tuple(a for a in ASPECTS if wrong[a])

    def _salience(self, position_error: np.ndarray, excess_tilt: float) -> dict[str, float]:
        return {"height": math.sqrt(float(position_error @ position_error))
                / self.params.position_margin,
                "tilt": abs(excess_tilt) / self.params.tilt_margin}

    def _choose(self, salience: dict[str, float]) -> tuple[str, ...]:
        """Aspects a new push attends to: the wrong ones they mean to fix (an unintended
        one with probability undo), all of them or the most salient one."""
        wrong = [a for a in ASPECTS if salience[a] > 1.0]
        chosen = [a for a in wrong
                  if a in (self.intended or ()) or self._rng.random() < self.params.undo]
        if self.params.attention == "sequential" and len(chosen) > 1:
            chosen = [max(chosen, key=lambda a: salience[a])]
        return tuple(chosen)

    def _draw_duration(self, mean: float) -> float:
        """A push's or pause's length: gamma with this mean and shape ``bout_shape`` (1:
        exponential)."""
        if not math.isfinite(mean):
            return math.inf
        shape = self.params.bout_shape
        return float(self._rng.gamma(shape, mean / shape)) if mean > 0 else 0.0

    def _update_state(self, t: float, salience: dict[str, float]) -> None:
        """Starts, keeps or ends a push (the state behind ``pushing``)."""
        p = self.params
        if self._attended:
            fixed = all(salience[a] < 0.5 for a in self._attended)
            if t >= self._push_end or t > p.stop:
                self._end_push(t)
                return
            wants_switch = fixed
        else:
            can_start = (p.onset <= t <= p.stop and t >= self._rest_until
                         and self._pushed < p.budget)
            wants_switch = can_start and any(s > 1.0 for s in salience.values())
        if not wants_switch:
            self._since = None
            return
        if self._since is None:
            self._since = t
        if t - self._since < p.reaction_delay:
            return
        self._since = None
        if self._attended:
            self._end_push(t)
            return
        self._attended = self._choose(salience)
        if self._attended:
            length = max(self._draw_duration(p.push_duration), p.decision_period)
            self._push_end = t + min(length, max(p.budget - self._pushed, p.decision_period))
            self._effort, self._push_start = (0.0 if p.ramp_time > 0 else 1.0), t
            self._push_plan, self._responded_at = self._plan, None
            self._push_sign = self._height_sign

    def _ramp(self, t: float) -> float:
        """The share of their full push now (``ramp_time``): (t - start) / ramp_time from
        the push's start until they see the robot yield (its first new plan during the push,
        ``perception_delay`` s after it) and react (``reaction_delay``), then held; at most
        1."""
        p = self.params
        if self._responded_at is None and self._plan is not self._push_plan:
            self._responded_at = t
        seen = None if self._responded_at is None else (
            self._responded_at + p.perception_delay + p.reaction_delay)
        if seen is None or t < seen:
            self._effort = (min(1.0, (t - self._push_start) / p.ramp_time)
                            if p.ramp_time > 0 else 1.0)
        return self._effort

    def _end_push(self, t: float) -> None:
        self._pushed += t - self._push_start
        self._attended = ()
        self._since = None
        self._rest_until = t + self._draw_duration(self.params.pause)

    def act(self, t: float, state: ArmState, plan: Trajectory) -> np.ndarray:
        if t < self._next_decision:
            return self._wrench
        p = self.params
        if self.intended is None:
            self.intended = self.wrong_on(plan)
            if p.overshoot > 0:
                self._overshoot_targets(plan)
        self._next_decision = t + p.decision_period - 1e-9
        self._plan = plan
        self._advance_noise()
        position_error, excess_tilt, towards_upright = (
            self.plan_errors(t, state, plan) if p.lookahead > 0 else self.errors(t, state))
        if self._attended and self._push_sign * position_error[2] < 0:
            position_error = np.zeros(3)  # overshot: the push was down (up), now too low (high)
        self._height_sign = math.copysign(1.0, position_error[2])
        self._update_state(t, self._salience(position_error, excess_tilt))
        if not self._attended:
            self._wrench = np.zeros(6)
            return self._wrench
        together = p.attention == "together"
        force = np.zeros(3)
        torque = np.zeros(3)
        if together or "height" in self._attended:
            force = _clip_norm(p.force_gain * position_error, p.max_force)
        if together or "tilt" in self._attended:
            torque = _clip_norm(p.torque_gain * excess_tilt * towards_upright, p.max_torque)
        # both halves of the grip at one Jacobian (about 0.1 ms of kinematics per decision)
        jacobian = self.hand_jacobian(state) if p.grip > 0 else None
        held = self.grip_force(torque, state, jacobian=jacobian)  # the torque they mean
        force = force + self._tilt_coupling_force(torque)
        torque = torque + self._bias_torque(force, state) + self.grip_torque(
            force, state, jacobian=jacobian)
        force = force + held
        effort = self._ramp(t)
        force, torque = effort * force, effort * torque
        wrench = np.concatenate([force, torque]) + self._motor_noise(force, torque)
        self._wrench = np.concatenate([_clip_norm(wrench[:3], p.max_force),
                                       _clip_norm(wrench[3:], p.max_torque)])
        return self._wrench

    def _bias_torque(self, force: np.ndarray, state: ArmState) -> np.ndarray:
        """Pushing down on the hand from the person's side: the push's line of action is
        offset towards the person, so it also tilts the cup away from them (Fig. 1)."""
        if self.params.bias <= 0 or force[2] >= 0:
            return np.zeros(3)
        toward_hand = state.ee_position[:2] - self._person[:2]
        norm = math.hypot(*toward_hand)
        if norm <= 1e-9:
            return np.zeros(3)
        u0, u1 = float(toward_hand[0]) / norm, float(toward_hand[1]) / norm
        # np.cross(u, e_z) term by term (u = (u0, u1, 0)): the same operations, in floats
        across = np.array([u1 * 1.0 - 0.0 * 0.0, 0.0 * 0.0 - u0 * 1.0, u0 * 0.0 - u1 * 0.0])
        return self.params.bias * (-force[2]) * across

    def _tilt_coupling_force(self, torque: np.ndarray) -> np.ndarray:
        """Turning the cup with the hand on it also presses the hand down (or lifts it,
        when tilt_coupling < 0) by tilt_coupling N per N m of torque."""
        if self.params.tilt_coupling == 0:
            return np.zeros(3)
        magnitude = math.sqrt(float(torque @ torque))
        return np.array([0.0, 0.0, -self.params.tilt_coupling * magnitude])

    def _motor_noise(self, force: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """(6,) the push's error: the noise process scaled by the push's size relative to
        their full push (motor noise grows with the force, Harris and Wolpert 1998): sd
        noise_force per axis at a force of max_force, noise_torque at max_torque."""
        if self._noise_scale is None:
            return np.zeros(6)
        p = self.params
        force_share = math.sqrt(float(force @ force)) / p.max_force if p.max_force > 0 else 0.0
        torque_share = (math.sqrt(float(torque @ torque)) / p.max_torque
                        if p.max_torque > 0 else 0.0)
        return self._noise * np.repeat([force_share, torque_share], 3)

    def _advance_noise(self) -> None:
        if self._noise_scale is None:
            return
        # Ornstein-Uhlenbeck: stationary standard deviation (noise_force, noise_torque) per
        # axis, correlation time noise_correlation_time: a person's error persists for a
        # while instead of averaging out at the decision rate.
        self._noise = self._noise_decay * self._noise + self._noise_scale * (
            self._rng.standard_normal(6)
        )


def make_simulated_human(kind: str, scene: Scene, desired: Trajectory, *,
                         rng: np.random.Generator,
                         params: PersonParameters | None = None,
                         stiffness: np.ndarray | None = None) -> SimulatedHuman:
    """A simulated participant of ``kind`` ("optimal", "noisy", "biased"); ``params`` (for
    example drawn by ``study.humans.population``) replaces the kind's preset when given;
    ``stiffness``: the arm's joint stiffness (``SimulatedHuman``)."""
    if kind not in SIMULATED_KINDS:
        raise ValueError(f"unknown simulated human kind {kind!r}; choose one of {SIMULATED_KINDS}")
    chosen = parameters_for_kind(kind) if params is None else params
    return SimulatedHuman(scene, desired, chosen, rng=rng, kind=kind, stiffness=stiffness)
