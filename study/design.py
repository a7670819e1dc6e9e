"""A study protocol (``protocol/*.toml``) loaded into a frozen, validated ``StudyDesign``.

First step of the flow: everything downstream (schedule, runner, analysis) reads the design,
never the TOML. Any problem raises ``ValueError`` naming the file, the key path and the value.
"""

from __future__ import annotations

import hashlib
import itertools
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from study.conditions import Condition
from study.questionnaire.items import Questionnaire, parse_questionnaire
from study.robot.learner_parameters import (
    BayesianParameters,
    ChiSquared,
    ConfidenceParameters,
    FilterParameters,
    RelevanceModel,
)
from study.robot.learners import STRATEGIES, LearnerConfig

FORMAT_VERSION = 1
# Feature names the arm world implements (study.robot.features.FEATURE_NAMES) and the 2-D
# world's (study.planar.world: length, table, human), so one loader serves both. Listed here
# rather than imported so that checking a protocol never loads the physics engines.
KNOWN_FEATURES = ("efficiency", "cup", "table", "person", "length", "human")
KNOWN_STRATEGIES = STRATEGIES
# study.robot.scene.ROBOTS, plus "j2s7s300": the HRI 2018 study's Kinova JACO2 7-DoF, known
# only from its own URDF ([robot.model]; recorded sessions are imported, not simulated).
KNOWN_ROBOTS = ("panda", "jaco", "j2s7s300")
MODEL_ROBOTS = ("j2s7s300",)  # robots that need a [robot.model] table
RANGE_SOURCES = ("calibrate", "given")
SCALINGS = ("none", "study_ranges")


# What a protocol comparing learners may change against the study it extends: its name,
# its strategy levels and their instructions, the learners' own tables, and its number of
# participants (more levels need more rows to fill a Williams square); everything else
# (tasks, people, interaction, planner, questionnaire) must be the base study's.
COMPARISON_KEYS = ("study.name", "study.title", "study.participants", "factors.strategy",
                   "learner.bayesian", "learner.filtered", "learner.confidence",
                   "instructions.strategy")


def protocol_differences(base: Mapping[str, object], other: Mapping[str, object], *,
                         prefix: str = "") -> list[str]:
    """Dotted key paths at which two parsed protocol tables differ (a key present in one
    only counts), in sorted order."""
    differences = []
    for key in sorted(set(base) | set(other)):
        path = f"{prefix}{key}"
        a, b = base.get(key, ...), other.get(key, ...)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            differences += protocol_differences(a, b, prefix=f"{path}.")
        elif a != b:
            differences.append(path)
    return differences


def comparison_differences(base_path: str | Path, other_path: str | Path) -> list[str]:
    """Where a learner-comparison protocol departs from its base study beyond
    ``COMPARISON_KEYS`` (instructions of the base's own strategies must stay too); empty
    when the two run the same study on the same people."""
    base, other = (tomllib.loads(Path(p).read_text(encoding="utf-8"))
                   for p in (base_path, other_path))
    base_levels = set(base.get("factors", {}).get("strategy", ()))
    allowed = []
    for path in protocol_differences(base, other):
        if path.startswith("instructions.strategy."):
            if path.removeprefix("instructions.strategy.") not in base_levels:
                continue  # a new level's instructions
        elif any(path == key or path.startswith(f"{key}.") for key in COMPARISON_KEYS):
            continue
        allowed.append(path)
    return allowed


def protocol_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of the protocol file's bytes: recorded with every trial."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _frozen_vector(values: list[float]) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class Feature:
    """A feature of the objective: learned (weight in theta) or fixed (weight in the cost)."""

    name: str
    learned: bool
    weight: float | None  # the fixed weight; None when learned
    # True: the weight is per segment of the trajectory, the planner uses weight * (N - 1)
    # (efficiency sum ||q_k - q_k-1||^2 then approximates T * integral ||dq/dt||^2 dt,
    # independent of the number of waypoints N)
    scale_with_waypoints: bool = False


@dataclass(frozen=True)
class TaskDesign:
    """One task. theta0, theta_star: (F,) learned-feature order; start: (dof,) rad; exactly
    one of goal (dof,) rad, a joint goal, or goal_position (3,) m, a hand-position goal in
    the world frame (the study's Task 2)."""

    name: str
    description: str
    theta0: np.ndarray
    theta_star: np.ndarray
    start: np.ndarray
    goal: np.ndarray | None = None
    goal_position: np.ndarray | None = None


@dataclass(frozen=True)
class LearnerDesign:
    """Learner parameters: alpha (F,), clip (lo, hi), ranges (F,) or None to calibrate;
    bayesian, filtered, confidence: the parameters of the learners beyond the paper
    ([learner.bayesian], [learner.filtered], [learner.confidence])."""

    alpha: np.ndarray
    clip: tuple[float, float]
    range_source: str
    ranges: np.ndarray | None
    calibration_grid: tuple[float, ...]
    bayesian: BayesianParameters = field(default_factory=BayesianParameters)
    filtered: FilterParameters = field(default_factory=FilterParameters)
    confidence: ConfidenceParameters = field(default_factory=ConfidenceParameters)


@dataclass(frozen=True)
class RobotModelDesign:
    """A robot known from its URDF alone (no MuJoCo scene): urdf is a path relative to the
    folder of the data that names it (an import's ROOT); end_effector_frame: the link whose
    pose the features use; joint_names: (dof,) in recording order; joint_offset: (dof,) rad
    added to a source's recorded joint angles to get the angles the URDF expects."""

    urdf: str
    end_effector_frame: str
    joint_names: tuple[str, ...]
    joint_offset: np.ndarray


@dataclass(frozen=True)
class RobotDesign:
    name: str
    dof: int
    control_rate_hz: float
    recording_rate_hz: float
    model: RobotModelDesign | None = None


@dataclass(frozen=True)
class SafetyDesign:
    """max_joint_torque, max_joint_speed: (dof,) N m and rad/s; force in N; timeout in s."""

    max_joint_torque: np.ndarray
    max_joint_speed: np.ndarray
    max_interaction_force: float
    watchdog_timeout: float


@dataclass(frozen=True)
class PlannerDesign:
    """waypoints: N of every plan; horizon: T (s); max_iterations: per plan; goal_tolerance:
    rad per joint within which the goal counts as reached; settle_time: s allowed after the
    horizon to reach it."""

    waypoints: int
    horizon: float
    max_iterations: int
    goal_tolerance: float
    settle_time: float


@dataclass(frozen=True)
class InteractionDesign:
    """torque_thresholds: (dof,) N m below which external torque is zeroed; admittance_gain:
    mu (rad per N m); admittance_scaling: "none" or "study_ranges" (mu times the geometric
    mean of reference_ranges (F,) / our calibrated ranges)."""

    torque_thresholds: np.ndarray
    admittance_gain: float
    deformation_window: int
    update_rate_hz: float
    admittance_scaling: str = "none"
    reference_ranges: np.ndarray | None = None

    def gain_for(self, ranges: np.ndarray | None) -> float:
        """mu for features whose calibrated ranges (F,) are ``ranges``."""
        if self.admittance_scaling == "none":
            return self.admittance_gain
        if ranges is None or self.reference_ranges is None:
            raise ValueError("admittance_scaling = \"study_ranges\" needs feature ranges")
        ratios = self.reference_ranges / np.asarray(ranges, dtype=float)
        return float(self.admittance_gain * np.exp(np.mean(np.log(ratios))))


@dataclass(frozen=True)
class FamiliarisationDesign:
    task: str
    strategy: str
    trials: int


@dataclass(frozen=True)
class Instructions:
    """Text shown before each condition: general, then the task's, then the strategy's."""

    general: str
    strategy: Mapping[str, str]
    task: Mapping[str, str]

    def for_condition(self, condition: Condition) -> str:
        parts = [self.general, self.task.get(condition.task, ""),
                 self.strategy.get(condition.strategy, "")]
        return "\n\n".join(p for p in parts if p)


@dataclass(frozen=True)
class RecordedStudyDesign:
    """How another lab recorded this study, for importing their logs (``[recorded_study]``).

    source: where the recordings come from (free text); method_codes / task_codes: the
    source's codes -> this protocol's strategy / task levels; ideal_features: task ->
    {feature: value} of the source's own plan for theta* (efficiency, cup, table);
    grid_step (s) and grid_entries: the time grid the source's analysis put theta on;
    interaction_sample_period: s per recorded interaction sample; plan_sample_step: s
    between the points a plan is interpolated at before its features are computed.
    """

    source: str
    method_codes: Mapping[str, str]
    task_codes: Mapping[str, str]
    ideal_features: Mapping[str, Mapping[str, float]]
    grid_step: float
    grid_entries: int
    interaction_sample_period: float
    plan_sample_step: float


@dataclass(frozen=True)
class StudyDesign:
    """The whole study. ``conditions`` is the product of the factor levels in protocol order
    (first factor varies slowest); ``learned_features`` is the order of every theta."""

    source: str
    sha256: str
    name: str
    title: str
    reference: str
    seed: int
    trials_per_condition: int
    participants: int
    factors: Mapping[str, tuple[str, ...]]
    conditions: tuple[Condition, ...]
    features: tuple[Feature, ...]
    robot: RobotDesign
    safety: SafetyDesign
    learner: LearnerDesign
    planner: PlannerDesign
    interaction: InteractionDesign
    tasks: Mapping[str, TaskDesign]
    familiarisation: FamiliarisationDesign
    instructions: Instructions
    questionnaire: Questionnaire
    recorded_study: RecordedStudyDesign | None = None
    # The simulated participants (study.humans.population.PopulationModel) and how they
    # answer (study.questionnaire.administer.ResponseModel), from [simulated_participants]
    # population = FILE; None: the toolkit's default people and respondents.
    population: Any = None
    answer_model: Any = None

    @property
    def learned_features(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.features if f.learned)

    @property
    def fixed_weights(self) -> dict[str, float]:
        """Fixed weights as the planner uses them (scaled by N - 1 where the protocol says
        so)."""
        segments = self.planner.waypoints - 1
        return {f.name: float(f.weight) * (segments if f.scale_with_waypoints else 1)
                for f in self.features if not f.learned}

    def learner_config(self, *, ranges: np.ndarray | None = None) -> LearnerConfig:
        """The learners' configuration (study.robot.learners). ``ranges`` (F,) overrides the
        protocol's (needed when range_source = "calibrate")."""
        if ranges is None:
            ranges = self.learner.ranges
        n = len(self.learned_features)
        return LearnerConfig(
            feature_names=self.learned_features, step_sizes=self.learner.alpha,
            lower=np.full(n, self.learner.clip[0]), upper=np.full(n, self.learner.clip[1]),
            learnable=np.ones(n, dtype=bool), ranges=ranges,
            bayesian=self.learner.bayesian, filtered=self.learner.filtered,
            confidence=self.learner.confidence,
        )


class _Table:
    """A TOML table being validated: typed getters that name file + key path on error, and a
    final check that no unknown key is left."""

    def __init__(self, data: Mapping[str, object], *, source: str, path: str) -> None:
        if not isinstance(data, Mapping):
            raise _error(source, path, data, "expected a table")
        self.data = data
        self.source = source
        self.path = path
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, value: object, problem: str) -> ValueError:
        return _error(self.source, self.key(name), value, problem)

    def raw(self, name: str, default: object = ...) -> object:
        """The value at ``name``; ``default`` when missing (required when no default)."""
        self.used.add(name)
        if name not in self.data:
            if default is ...:
                raise _error(self.source, self.key(name), None, "missing required key")
            return default
        return self.data[name]

    def table(self, name: str) -> _Table:
        return _Table(self.raw(name), source=self.source, path=self.key(name))

    def string(self, name: str, default: object = ...) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.fail(name, value, "expected a string")
        return value

    def choice(self, name: str, options: tuple[str, ...], default: object = ...) -> str:
        value = self.string(name, default)
        if value not in options:
            raise self.fail(name, value, f"unknown value; expected one of {', '.join(options)}")
        return value

    def integer(self, name: str, default: object = ..., *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(name, value, "expected an integer")
        if minimum is not None and value < minimum:
            raise self.fail(name, value, f"must be at least {minimum}")
        if maximum is not None and value > maximum:
            raise self.fail(name, value, f"must be at most {maximum}")
        return value

    def number(self, name: str, default: object = ..., *, positive: bool = False,
               minimum: float | None = None, maximum: float | None = None) -> float:
        """A finite number; ``positive``: > 0; ``minimum``/``maximum``: inclusive bounds."""
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, value, "expected a number")
        if not np.isfinite(value):
            raise self.fail(name, value, "must be finite")
        _check_range(self, name, value, np.array([value], dtype=float), positive=positive,
                     minimum=minimum, maximum=maximum)
        return float(value)

    def boolean(self, name: str, default: object = ...) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.fail(name, value, "expected true or false")
        return value

    def vector(self, name: str, length: int | None, *, what: str = "", default: object = ...,
               positive: bool = False, minimum: float | None = None,
               maximum: float | None = None) -> np.ndarray:
        """An array of finite numbers (``length`` of them unless None), each within the
        bounds as for ``number``."""
        value = self.raw(name, default)
        if not isinstance(value, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            raise self.fail(name, value, "expected an array of numbers")
        if length is not None and len(value) != length:
            raise self.fail(name, value,
                            f"expected {length} values{f' ({what})' if what else ''}, "
                            f"got {len(value)}")
        array = _frozen_vector(value)
        if not np.all(np.isfinite(array)):
            raise self.fail(name, value, "values must be finite")
        _check_range(self, name, value, array, positive=positive, minimum=minimum,
                     maximum=maximum)
        return array

    def strings(self, name: str) -> tuple[str, ...]:
        value = self.raw(name)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.fail(name, value, "expected a non-empty array of strings")
        if len(set(value)) != len(value):
            raise self.fail(name, value, "values must be unique")
        return tuple(value)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            name = unknown[0]
            raise self.fail(name, self.data[name], "unknown key")


def _check_range(table: _Table, name: str, value: object, array: np.ndarray, *,
                 positive: bool, minimum: float | None, maximum: float | None) -> None:
    each = "values" if isinstance(value, list) else "value"
    if positive and np.any(array <= 0):
        raise table.fail(name, value, f"{each} must be positive")
    if minimum is not None and np.any(array < minimum):
        raise table.fail(name, value, f"{each} must be at least {minimum:g}")
    if maximum is not None and np.any(array > maximum):
        raise table.fail(name, value, f"{each} must be at most {maximum:g}")


def _error(source: str, path: str, value: object, problem: str) -> ValueError:
    return ValueError(f"{source}: {path or '<top level>'} = {value!r}: {problem}")


def load_design(path: str | Path) -> StudyDesign:
    """Read and validate a protocol file; raises ``ValueError`` (file, key path, value) or
    ``FileNotFoundError``. Nothing is run or written."""
    path = Path(path)
    source = str(path)
    if path.is_dir():
        raise ValueError(f"{source}: is a folder; give a protocol file such as "
                         f"{path / 'hri2018.toml'}")
    if not path.is_file():
        raise FileNotFoundError(f"{source}: no such protocol file")
    try:
        raw_bytes = path.read_bytes()
    except OSError as error:  # unreadable (permissions, a device): one line, no traceback
        raise ValueError(f"{source}: cannot read: {error.strerror or error}") from None
    try:
        data = tomllib.loads(raw_bytes.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{source}: not valid TOML: {error}") from error
    return parse_design(data, source=source,
                        sha256=hashlib.sha256(raw_bytes).hexdigest())


# Plausibility bounds of the protocol's numbers: a value outside them is a typo or a unit
# mistake, refused at load time before anything is registered or run. Safety limits are
# bounded so that no protocol can lift them beyond what a person next to an arm may take:
# 150 N is about the quasi-static contact limit for the hand (ISO/TS 15066, 140 N).
MAX_INTERACTION_FORCE_N = 150.0
MAX_JOINT_TORQUE_NM = 1000.0
MAX_JOINT_SPEED_RAD_S = 10.0
MAX_WATCHDOG_TIMEOUT_S = 1.0


def parse_design(data: Mapping[str, object], *, source: str, sha256: str = "") -> StudyDesign:
    """Validate an already-parsed protocol table (``load_design`` without the file)."""
    top = _Table(data, source=source, path="")
    version = top.integer("format")
    if version != FORMAT_VERSION:
        raise top.fail("format", version,
                       f"unsupported format; this version reads {FORMAT_VERSION}")
    study = _parse_study(top.table("study"))
    factors = _parse_factors(top.table("factors"), source)
    robot = _parse_robot(top.table("robot"))
    safety = _parse_safety(top.table("safety"), robot.dof)
    features = _parse_features(top, source)
    learned = tuple(f.name for f in features if f.learned)
    learner = _parse_learner(top.table("learner"), learned)
    _check_relevance_models(source, learner, learned, factors["strategy"])
    planner = _parse_planner(top.table("planner"))
    interaction = _parse_interaction(top.table("interaction"), robot, learned, planner)
    tasks = _parse_tasks(top.table("tasks"), robot.dof, learned, learner.clip)
    for level in factors["task"]:
        if level not in tasks:
            raise _error(source, "factors.task", level,
                         f"unknown task; define [tasks.{level}] (defined: {', '.join(tasks)})")
    fam_table = top.table("familiarisation")
    familiarisation = FamiliarisationDesign(
        task=fam_table.choice("task", tuple(tasks)),
        strategy=fam_table.choice("strategy", KNOWN_STRATEGIES),
        trials=fam_table.integer("trials", minimum=0, maximum=100),
    )
    fam_table.finish()
    instructions = _parse_instructions(top, source, factors, familiarisation)
    questionnaire = parse_questionnaire(top.raw("questionnaire"), source=source,
                                        prefix="questionnaire")
    recorded_study = _parse_recorded_study(top, learned, factors["task"])
    population, answer_model = _parse_population(top, source)
    top.finish()
    conditions = tuple(Condition(strategy=s, task=t)
                       for s, t in itertools.product(factors["strategy"], factors["task"]))
    return StudyDesign(
        source=source, sha256=sha256, **study, factors=MappingProxyType(factors),
        conditions=conditions, features=features, robot=robot, safety=safety,
        learner=learner, planner=planner, interaction=interaction,
        tasks=MappingProxyType(tasks), familiarisation=familiarisation,
        instructions=instructions, questionnaire=questionnaire, recorded_study=recorded_study,
        population=population, answer_model=answer_model,
    )


def _parse_population(top: _Table, source: str) -> tuple[Any, Any]:
    """[simulated_participants] population = NAME or FILE: the population simulated
    participants are drawn from and, in its [answers], how they answer the questionnaire (a
    TOML file written by ``phri calibrate``). A bare name is one shipped with the toolkit
    (study/humans/populations); a path is relative to the protocol file. Absent: (None,
    None), the default people."""
    if "simulated_participants" not in top.data:
        return None, None
    from study.humans.population import load_population, population_path
    from study.questionnaire.administer import response_model_from_table

    table = top.table("simulated_participants")
    name = table.string("population")
    table.finish()
    path = population_path(name, relative_to=Path(source).parent)
    if not path.is_file():
        raise table.fail("population", name, f"no such file {path}")
    try:
        population = load_population(path)
        answers = tomllib.loads(path.read_text(encoding="utf-8")).get("answers")
        model = (None if answers is None
                 else response_model_from_table(answers, source=str(path)))
    except ValueError as error:
        raise table.fail("population", name, str(error)) from None
    return population, model


def _parse_study(table: _Table) -> dict[str, object]:
    study = {
        "name": table.string("name"),
        "title": table.string("title", ""),
        "reference": table.string("reference", ""),
        "seed": table.integer("seed", minimum=0, maximum=2**63 - 1),
        "trials_per_condition": table.integer("trials_per_condition", minimum=1, maximum=100),
        "participants": table.integer("participants", 0, minimum=0, maximum=100_000),
    }
    table.finish()
    return study


def _parse_factors(table: _Table, source: str) -> dict[str, tuple[str, ...]]:
    factors = {factor: table.strings(factor) for factor in list(table.data)}
    if set(factors) != {"strategy", "task"}:
        raise _error(source, "factors", sorted(factors),
                     "the design needs exactly the factors 'strategy' and 'task'")
    for level in factors["strategy"]:
        if level not in KNOWN_STRATEGIES:
            raise _error(source, "factors.strategy", level,
                         f"unknown strategy; expected one of {', '.join(KNOWN_STRATEGIES)}")
    table.finish()
    return factors


def _parse_robot(table: _Table) -> RobotDesign:
    control = table.number("control_rate_hz", minimum=100.0, maximum=10_000.0)
    robot = RobotDesign(
        name=table.choice("name", KNOWN_ROBOTS),
        dof=table.integer("dof", minimum=1, maximum=20),
        control_rate_hz=control,
        recording_rate_hz=table.number("recording_rate_hz", positive=True, maximum=control),
        model=_parse_robot_model(table),
    )
    table.finish()
    return robot


def _parse_safety(table: _Table, dof: int) -> SafetyDesign:
    safety = SafetyDesign(
        max_joint_torque=table.vector("max_joint_torque", dof, what="one per joint",
                                      positive=True, maximum=MAX_JOINT_TORQUE_NM),
        max_joint_speed=table.vector("max_joint_speed", dof, what="one per joint",
                                     positive=True, maximum=MAX_JOINT_SPEED_RAD_S),
        max_interaction_force=table.number("max_interaction_force", positive=True,
                                           maximum=MAX_INTERACTION_FORCE_N),
        watchdog_timeout=table.number("watchdog_timeout", positive=True,
                                      maximum=MAX_WATCHDOG_TIMEOUT_S),
    )
    table.finish()
    return safety


def _parse_learner(table: _Table, learned: tuple[str, ...]) -> LearnerDesign:
    n_learned = len(learned)
    what_theta = f"one per learned feature {learned}"
    alpha = table.vector("alpha", n_learned, what=what_theta, positive=True, maximum=1e6)
    clip = table.vector("clip", 2, what="lower, upper")
    if not clip[0] < clip[1]:
        raise table.fail("clip", clip.tolist(), "lower bound must be below upper bound")
    range_source = table.choice("range_source", RANGE_SOURCES)
    ranges = (table.vector("ranges", n_learned, what=what_theta, positive=True)
              if "ranges" in table.data else None)
    if range_source == "given" and ranges is None:
        raise table.fail("ranges", None, "required when range_source = \"given\"")
    grid = table.vector("calibration_grid", None, default=[-1.0, -0.5, 0.0, 0.5, 1.0])
    if len(grid) < 2:
        raise table.fail("calibration_grid", grid.tolist(), "needs at least two weights")
    learner = LearnerDesign(alpha=alpha, clip=(float(clip[0]), float(clip[1])),
                            range_source=range_source, ranges=ranges,
                            calibration_grid=tuple(float(g) for g in grid),
                            **_parse_learner_parameters(table, learned))
    table.finish()
    return learner


def _parse_planner(table: _Table) -> PlannerDesign:
    planner = PlannerDesign(
        waypoints=table.integer("waypoints", minimum=3, maximum=1000),
        horizon=table.number("horizon", positive=True, maximum=3600.0),
        max_iterations=table.integer("max_iterations", minimum=1, maximum=100_000),
        goal_tolerance=table.number("goal_tolerance", positive=True, maximum=1.0),
        settle_time=table.number("settle_time", minimum=0.0, maximum=600.0),
    )
    table.finish()
    return planner


def _parse_interaction(table: _Table, robot: RobotDesign, learned: tuple[str, ...],
                       planner: PlannerDesign) -> InteractionDesign:
    interaction = InteractionDesign(
        torque_thresholds=table.vector("torque_thresholds", robot.dof, what="one per joint",
                                       minimum=0.0, maximum=MAX_JOINT_TORQUE_NM),
        # rad per N m: our torque sign makes the study's mu positive; 1 rad per N m would
        # turn a 1 N m push into a whole radian of deformation
        admittance_gain=table.number("admittance_gain", positive=True, maximum=1.0),
        deformation_window=table.integer("deformation_window", minimum=1,
                                         maximum=planner.waypoints - 2),
        update_rate_hz=table.number("update_rate_hz", positive=True,
                                    maximum=robot.control_rate_hz),
        admittance_scaling=table.choice("admittance_scaling", SCALINGS, "none"),
        reference_ranges=(table.vector("reference_ranges", len(learned),
                                       what=f"one per learned feature {learned}",
                                       positive=True)
                          if "reference_ranges" in table.data else None),
    )
    if interaction.admittance_scaling != "none" and interaction.reference_ranges is None:
        raise table.fail("reference_ranges", None, f"required when admittance_scaling = "
                         f"\"{interaction.admittance_scaling}\"")
    table.finish()
    return interaction


def _parse_tasks(tasks_table: _Table, dof: int, learned: tuple[str, ...],
                 clip: tuple[float, float]) -> dict[str, TaskDesign]:
    what_theta = f"one per learned feature {learned}"
    tasks: dict[str, TaskDesign] = {}
    for task_name in list(tasks_table.data):
        t = tasks_table.table(task_name)
        if ("goal" in t.data) == ("goal_position" in t.data):
            raise _error(t.source, t.path, sorted(t.data),
                         "give exactly one of goal (joint angles) or goal_position (x, y, z)")
        task = TaskDesign(
            name=task_name,
            description=t.string("description", ""),
            theta0=t.vector("theta0", len(learned), what=what_theta),
            theta_star=t.vector("theta_star", len(learned), what=what_theta),
            start=t.vector("start", dof, what="one angle per joint"),
            goal=(t.vector("goal", dof, what="one angle per joint")
                  if "goal" in t.data else None),
            goal_position=(t.vector("goal_position", 3, what="x, y, z")
                           if "goal_position" in t.data else None),
        )
        for vector_name in ("theta0", "theta_star"):
            vector = getattr(task, vector_name)
            if np.any(vector < clip[0]) or np.any(vector > clip[1]):
                raise t.fail(vector_name, vector.tolist(),
                             f"outside the learner's clip interval {list(clip)}")
        t.finish()
        tasks[task_name] = task
    tasks_table.finish()
    return tasks


def _parse_learner_parameters(learner_table: _Table,
                              learned: tuple[str, ...]) -> dict[str, object]:
    """The optional [learner.bayesian], [learner.filtered] and [learner.confidence] tables
    (study.robot.learner_parameters; a missing table or key keeps its default)."""
    parameters: dict[str, object] = {}
    if "bayesian" in learner_table.data:
        table = learner_table.table("bayesian")
        default = BayesianParameters()
        min_belief = table.number("min_belief", default.min_belief, positive=True)
        if min_belief > 1:
            raise table.fail("min_belief", min_belief, "must be at most 1")
        parameters["bayesian"] = BayesianParameters(
            rationality=table.number("rationality", default.rationality, positive=True),
            correction_gap=table.number("correction_gap", default.correction_gap,
                                        positive=True),
            min_belief=min_belief)
        table.finish()
    if "filtered" in learner_table.data:
        table = learner_table.table("filtered")
        parameters["filtered"] = FilterParameters(time_constant=table.number(
            "time_constant", FilterParameters().time_constant, positive=True))
        table.finish()
    if "confidence" in learner_table.data:
        parameters["confidence"] = _parse_confidence(learner_table.table("confidence"),
                                                     learned)
    return parameters


def _check_relevance_models(source: str, learner: LearnerDesign, learned: tuple[str, ...],
                            strategies: tuple[str, ...]) -> None:
    """A study with the confidence strategy needs a relevance model per learned feature."""
    missing = [name for name in learned if name not in learner.confidence.relevance]
    if "confidence" in strategies and missing:
        raise _error(source, "learner.confidence", None,
                     f"no relevance model for learned feature(s) {missing}; add "
                     f"[learner.confidence.relevance.{missing[0]}]")


def _parse_confidence(table: _Table, learned: tuple[str, ...]) -> ConfidenceParameters:
    """[learner.confidence]: prior_relevant, irrelevant_precision and, per feature,
    [learner.confidence.relevance.<feature>] with irrelevant / relevant = {df, scale, loc}
    (chi-squared densities of beta_hat); features not given keep the published models."""
    default = ConfidenceParameters()
    relevance = dict(default.relevance)
    if "relevance" in table.data:
        models = table.table("relevance")
        for feature in list(models.data):
            if feature not in learned:
                raise models.fail(feature, models.data[feature],
                                  f"not a learned feature ({', '.join(learned)})")
            entry = models.table(feature)
            densities = {}
            for kind in ("irrelevant", "relevant"):
                density = entry.table(kind)
                densities[kind] = ChiSquared(df=density.number("df", positive=True),
                                             scale=density.number("scale", positive=True),
                                             loc=density.number("loc", 0.0))
                density.finish()
            entry.finish()
            relevance[feature] = RelevanceModel(**densities)
        models.finish()
    prior = table.number("prior_relevant", default.prior_relevant, positive=True)
    if not prior < 1:
        raise table.fail("prior_relevant", prior, "must be below 1")
    parameters = ConfidenceParameters(
        relevance=relevance, prior_relevant=prior,
        irrelevant_precision=table.number("irrelevant_precision",
                                          default.irrelevant_precision, positive=True))
    table.finish()
    return parameters


def _parse_features(top: _Table, source: str) -> tuple[Feature, ...]:
    raw = top.raw("features")
    if not isinstance(raw, list) or not raw:
        raise _error(source, "features", raw, "expected an array of [[features]] tables")
    features = []
    for i, entry in enumerate(raw):
        table = _Table(entry, source=source, path=f"features[{i}]")
        name = table.choice("name", KNOWN_FEATURES)
        learned = table.boolean("learned", False)
        if learned:
            if "weight" in table.data:
                raise table.fail("weight", table.data["weight"],
                                 "a learned feature takes its weights from the tasks' theta0")
            weight = None
        else:
            # a cost's weight: negative would reward the cost (e.g. the longest path)
            weight = table.number("weight", minimum=0.0)
        scale = table.boolean("scale_with_waypoints", False)
        if scale and learned:
            raise table.fail("scale_with_waypoints", scale, "only for fixed weights")
        table.finish()
        if any(f.name == name for f in features):
            raise table.fail("name", name, "feature listed twice")
        features.append(Feature(name=name, learned=learned, weight=weight,
                                scale_with_waypoints=scale))
    if not any(f.learned for f in features):
        raise _error(source, "features", [f.name for f in features],
                     "at least one feature must have learned = true")
    return tuple(features)


def _parse_instructions(top: _Table, source: str, factors: Mapping[str, tuple[str, ...]],
                        familiarisation: FamiliarisationDesign) -> Instructions:
    table = top.table("instructions")
    general = table.string("general", "")
    per_factor: dict[str, dict[str, str]] = {}
    for factor in ("strategy", "task"):
        sub = table.table(factor) if factor in table.data else None
        texts: dict[str, str] = {}
        allowed = set(factors[factor])
        allowed.add(familiarisation.task if factor == "task" else familiarisation.strategy)
        if sub is not None:
            for level in list(sub.data):
                if level not in allowed:
                    raise sub.fail(level, sub.data[level],
                                   f"unknown {factor} level; expected one of "
                                   f"{', '.join(sorted(allowed))}")
                texts[level] = sub.string(level)
            sub.finish()
        per_factor[factor] = texts
    table.finish()
    return Instructions(general=general, strategy=MappingProxyType(per_factor["strategy"]),
                        task=MappingProxyType(per_factor["task"]))


def _parse_robot_model(robot_table: _Table) -> RobotModelDesign | None:
    """``[robot.model]``: required for the robots in MODEL_ROBOTS, refused for the others."""
    name = robot_table.data.get("name")
    if "model" not in robot_table.data:
        if name in MODEL_ROBOTS:
            raise robot_table.fail("model", None, f"required for robot {name!r} (its URDF)")
        return None
    if name not in MODEL_ROBOTS:
        raise robot_table.fail("model", robot_table.data["model"],
                               f"only for robots known from a URDF ({', '.join(MODEL_ROBOTS)})")
    table = robot_table.table("model")
    dof = robot_table.data.get("dof")
    names = table.strings("joint_names")
    if len(names) != dof:
        raise table.fail("joint_names", list(names), f"expected {dof} names (robot.dof)")
    model = RobotModelDesign(
        urdf=table.string("urdf"),
        end_effector_frame=table.string("end_effector_frame"),
        joint_names=names,
        joint_offset=table.vector("joint_offset", len(names), what="one per joint"),
    )
    table.finish()
    return model


def _parse_recorded_study(top: _Table, learned: tuple[str, ...],
                          task_levels: tuple[str, ...]) -> RecordedStudyDesign | None:
    """``[recorded_study]`` (optional): the codes, constants and grid of a recorded study."""
    if "recorded_study" not in top.data:
        return None
    table = top.table("recorded_study")
    codes: dict[str, dict[str, str]] = {}
    for key, levels in (("method_codes", KNOWN_STRATEGIES), ("task_codes", task_levels)):
        sub = table.table(key)
        codes[key] = {code: sub.choice(code, tuple(levels)) for code in list(sub.data)}
        sub.finish()
    ideal_table = table.table("ideal_features")
    ideal: dict[str, Mapping[str, float]] = {}
    for task in list(ideal_table.data):
        if task not in task_levels:
            raise ideal_table.fail(task, ideal_table.data[task],
                                   f"unknown task; expected one of {', '.join(task_levels)}")
        values = ideal_table.table(task)
        needed = ("efficiency", *learned)
        ideal[task] = MappingProxyType({f: values.number(f) for f in needed})
        values.finish()
    missing = [t for t in task_levels if t not in ideal]
    if missing:
        raise ideal_table.fail(missing[0], None, "missing task")
    design = RecordedStudyDesign(
        source=table.string("source"),
        method_codes=MappingProxyType(codes["method_codes"]),
        task_codes=MappingProxyType(codes["task_codes"]),
        ideal_features=MappingProxyType(ideal),
        grid_step=table.number("grid_step", positive=True),
        grid_entries=table.integer("grid_entries", minimum=1),
        interaction_sample_period=table.number("interaction_sample_period", positive=True),
        plan_sample_step=table.number("plan_sample_step", positive=True),
    )
    table.finish()
    return design
