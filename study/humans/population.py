"""Person-to-person variability for simulated studies: the population a protocol's simulated
participants are drawn from, each parameter documented, each person drawn from a seeded
Generator, and the one place a simulated session gets its person (``simulated_person``).

A population is a TOML file (``[population]`` with the keys of ``POPULATION_PARAMETERS``);
``phri calibrate`` writes one fitted to recorded sessions. This module imports no
simulation code at load time, so ``study.design`` can check a protocol's population file.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from study.humans.simulated import PersonParameters, SimulatedHuman
    from study.robot.scene import Scene
    from study.robot.types import Trajectory

POPULATION_FORMAT = 1


@dataclass(frozen=True)
class ParameterInfo:
    """One population parameter: its bounds (inclusive) and what it means."""

    lower: float
    upper: float
    doc: str


# name -> (lower, upper, meaning). Medians of log-normal draws, means and sds of normal
# draws; "per person" draws use the participant's Generator, "per trial" ones the trial's.
POPULATION_PARAMETERS: dict[str, ParameterInfo] = {
    # effort: how hard they push
    "force_gain_median": ParameterInfo(1.0, 1e4, "N per m of hand position error (median)"),
    "torque_gain_median": ParameterInfo(0.01, 1e3, "N m per rad of cup tilt error (median)"),
    "gain_log_sd": ParameterInfo(0.0, 2.0, "log-sd of the gains per person (both together)"),
    "max_force_median": ParameterInfo(0.5, 60.0, "N, the hardest push (median)"),
    "max_torque_median": ParameterInfo(0.05, 12.0, "N m, the hardest cup-turning torque"),
    "effort_log_sd": ParameterInfo(0.0, 2.0, "log-sd of the push limits per person"),
    # noise: how noisily
    "noise_force_median": ParameterInfo(0.0, 60.0, "N per axis, push error sd (median)"),
    "noise_torque_median": ParameterInfo(0.0, 12.0, "N m per axis, torque error sd"),
    "noise_log_sd": ParameterInfo(0.0, 2.0, "log-sd of the push errors per person"),
    "noise_effort_exponent": ParameterInfo(0.0, 1.0,
                                           "k: a person's push errors x (their hardest push / "
                                           "the median)^k (1: a share of their own push; 0: "
                                           "drawn apart from it)"),
    "noise_correlation_time": ParameterInfo(0.01, 10.0, "s a push error persists"),
    # coupling between the aspects (Fig. 1)
    "bias_mean": ParameterInfo(-0.5, 0.5, "m, lever of the cup tilt of a downward push"),
    "bias_sd": ParameterInfo(0.0, 0.5, "m, its sd per person (clipped at 0)"),
    "tilt_coupling_mean": ParameterInfo(-20.0, 20.0,
                                        "N of downward force per N m of cup-turning torque"),
    "tilt_coupling_sd": ParameterInfo(0.0, 20.0, "its sd per person"),
    # timing: when they start correcting and for how long
    "reaction_delay_median": ParameterInfo(0.001, 5.0, "s an error must last before a push"),
    "reaction_delay_log_sd": ParameterInfo(0.0, 2.0, "its log-sd per person"),
    "onset_median": ParameterInfo(0.0, 20.0, "s of the trial before the first push"),
    "onset_log_sd": ParameterInfo(0.0, 2.0, "its log-sd per person"),
    "teaching_median": ParameterInfo(0.1, math.inf,
                                     "s from onset to their last push (inf: whole trial)"),
    "teaching_log_sd": ParameterInfo(0.0, 2.0, "its log-sd per person"),
    "trial_log_sd": ParameterInfo(0.0, 2.0,
                                  "log-sd of onset and teaching time from trial to trial"),
    "budget_median": ParameterInfo(0.01, math.inf,
                                   "s of pushing in a trial before they stop, whatever is "
                                   "still wrong (inf: no limit)"),
    "budget_log_sd": ParameterInfo(0.0, 2.0, "its log-sd per person"),
    "budget_trial_log_sd": ParameterInfo(0.0, 2.0, "its log-sd from trial to trial"),
    "push_duration_median": ParameterInfo(0.01, math.inf,
                                          "s, mean length of one push (inf: until fixed)"),
    "pause_median": ParameterInfo(0.0, 20.0, "s, mean rest between pushes"),
    "bout_log_sd": ParameterInfo(0.0, 2.0, "log-sd per person of push and pause lengths"),
    "bout_shape": ParameterInfo(0.1, 100.0, "gamma shape of push and pause lengths (1: "
                                            "exponential)"),
    "perception_delay": ParameterInfo(0.0, 5.0, "s before a new plan shows in the arm's "
                                                "motion to them"),
    "ramp_time_median": ParameterInfo(0.0, 10.0, "s a push takes to reach its full force "
                                                 "(0: at once)"),
    # holding the cup while moving the hand, and pushing more cleanly when told the robot
    # learns one aspect per push
    "grip_mean": ParameterInfo(0.0, 1.0,
                               "share of the unintended hand motion of a push that they "
                               "resist (a force's turn, a torque's shift)"),
    "grip_sd": ParameterInfo(0.0, 1.0, "its sd per person (clipped to [0, 1])"),
    "isolation": ParameterInfo(0.0, 1.0, "told one-at-a-time: share of the couplings "
                                         "removed (and of the grip's gap to 1 closed, times "
                                         "isolation_grip)"),
    "isolation_grip": ParameterInfo(0.0, 1.0, "share of isolation that also tightens the grip "
                                              "(1: all of it; 0: the grip stays as it is)"),
    # what they judge: the robot's plan ahead, or the hand now
    "lookahead": ParameterInfo(0.0, 30.0, "s of the robot's plan ahead they judge (0: the "
                                          "hand now)"),
    # attention and undoing
    "sequential_share": ParameterInfo(0.0, 1.0,
                                      "share of people who correct one aspect at a time"),
    "undo_mean": ParameterInfo(0.0, 1.0, "probability a push undoes unintended learning"),
    "undo_sd": ParameterInfo(0.0, 1.0, "its sd per person (clipped to [0, 1])"),
    # what they tolerate
    "position_margin": ParameterInfo(1e-4, 1.0, "m of hand error they tolerate"),
    "tilt_margin": ParameterInfo(1e-4, 3.0, "rad of excess cup tilt they tolerate"),
    "horizontal_weight": ParameterInfo(0.0, 1.0, "share of horizontal error pushed against"),
    # what they want: theta*'s plan, or beyond it
    "overshoot": ParameterInfo(0.0, 3.0, "share of theta*'s change from the opening plan "
                                         "they want beyond it (0: theta*'s plan)"),
}


@dataclass(frozen=True)
class PopulationModel:
    """Distribution of simulated participants (see ``POPULATION_PARAMETERS`` for each
    field's meaning and bounds). The defaults are the uncalibrated people the toolkit had
    before calibration: a push from t = 0 until everything is fixed, both aspects together,
    always undoing, judging the hand where it is now, no grip. Log-normal draws are
    median x exp(log_sd z); normal ones mean + sd z.
    """

    force_gain_median: float = 400.0
    torque_gain_median: float = 10.0
    gain_log_sd: float = 0.3
    max_force_median: float = 30.0
    max_torque_median: float = 5.0
    effort_log_sd: float = 0.0
    noise_force_median: float = 8.0
    noise_torque_median: float = 0.8
    noise_log_sd: float = 0.4
    noise_effort_exponent: float = 0.0
    noise_correlation_time: float = 0.3
    bias_mean: float = 0.02
    bias_sd: float = 0.02
    tilt_coupling_mean: float = 0.0
    tilt_coupling_sd: float = 0.0
    reaction_delay_median: float = 0.25
    reaction_delay_log_sd: float = 0.3
    onset_median: float = 0.0
    onset_log_sd: float = 0.0
    teaching_median: float = math.inf
    teaching_log_sd: float = 0.0
    trial_log_sd: float = 0.0
    budget_median: float = math.inf
    budget_log_sd: float = 0.0
    budget_trial_log_sd: float = 0.0
    push_duration_median: float = math.inf
    pause_median: float = 0.0
    bout_log_sd: float = 0.0
    bout_shape: float = 1.0
    perception_delay: float = 0.0
    ramp_time_median: float = 0.0
    grip_mean: float = 0.0
    grip_sd: float = 0.0
    isolation: float = 0.0
    isolation_grip: float = 1.0
    lookahead: float = 0.0
    sequential_share: float = 0.0
    undo_mean: float = 1.0
    undo_sd: float = 0.0
    position_margin: float = 0.03
    tilt_margin: float = 0.12
    horizontal_weight: float = 0.1
    overshoot: float = 0.0

    def __post_init__(self) -> None:
        for name in POPULATION_PARAMETERS:
            check_parameter(name, getattr(self, name), source="PopulationModel")

    def draw(self, rng: np.random.Generator) -> PersonParameters:
        """One participant's parameters; consumes a fixed number of draws from ``rng``
        (13 normals and one uniform), so participant k does not depend on the others."""
        from study.humans.simulated import PersonParameters

        z = rng.standard_normal(13)
        u = float(rng.random())
        gain = math.exp(self.gain_log_sd * z[0])
        effort = math.exp(self.effort_log_sd * z[1])
        onset = self.onset_median * math.exp(self.onset_log_sd * z[6])
        bout = math.exp(self.bout_log_sd * z[8])
        # signal-dependent noise across people: with k = 1 the noise of a full push is a
        # share of the person's own hardest push, drawn per person
        noise = effort**self.noise_effort_exponent
        return PersonParameters(
            force_gain=self.force_gain_median * gain,
            torque_gain=self.torque_gain_median * gain,
            max_force=self.max_force_median * effort,
            max_torque=self.max_torque_median * effort,
            noise_force=self.noise_force_median * noise * math.exp(self.noise_log_sd * z[2]),
            noise_torque=self.noise_torque_median * noise * math.exp(self.noise_log_sd * z[3]),
            noise_correlation_time=self.noise_correlation_time,
            bias=max(0.0, self.bias_mean + self.bias_sd * z[4]),
            tilt_coupling=self.tilt_coupling_mean + self.tilt_coupling_sd * z[10],
            reaction_delay=self.reaction_delay_median
            * math.exp(self.reaction_delay_log_sd * z[5]),
            onset=onset,
            stop=onset + self.teaching_median * math.exp(self.teaching_log_sd * z[7]),
            budget=self.budget_median * math.exp(self.budget_log_sd * z[11]),
            push_duration=self.push_duration_median * bout,
            pause=self.pause_median * bout,
            attention="sequential" if u < self.sequential_share else "together",
            undo=min(1.0, max(0.0, self.undo_mean + self.undo_sd * z[9])),
            grip=min(1.0, max(0.0, self.grip_mean + self.grip_sd * z[12])),
            isolation=self.isolation,
            isolation_grip=self.isolation_grip,
            lookahead=self.lookahead,
            perception_delay=self.perception_delay,
            bout_shape=self.bout_shape,
            ramp_time=self.ramp_time_median * effort,
            position_margin=self.position_margin,
            tilt_margin=self.tilt_margin,
            horizontal_weight=self.horizontal_weight,
            overshoot=self.overshoot,
        )

    def for_trial(self, person: PersonParameters, rng: np.random.Generator
                  ) -> PersonParameters:
        """``person`` on one trial: onset and teaching time vary from trial to trial by
        exp(trial_log_sd z) each, the pushing budget by exp(budget_trial_log_sd z) (three
        normals from ``rng``, the budget's last)."""
        z = rng.standard_normal(3)
        onset = person.onset * math.exp(self.trial_log_sd * z[0])
        teaching = (person.stop - person.onset) * math.exp(self.trial_log_sd * z[1])
        budget = person.budget * math.exp(self.budget_trial_log_sd * z[2])
        return replace(person, onset=onset, stop=onset + teaching, budget=budget)

    def draw_many(self, n: int, rng: np.random.Generator) -> list[PersonParameters]:
        """``n`` participants, in order (participant k's parameters do not depend on n)."""
        if n < 0:
            raise ValueError(f"number of participants must be >= 0, got {n}")
        return [self.draw(rng) for _ in range(n)]

    def to_table(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def check_parameter(name: str, value: Any, *, source: str) -> float:
    """``value`` as a float within the bounds of population parameter ``name``; a
    ValueError naming ``source``, the key and the value otherwise."""
    if name not in POPULATION_PARAMETERS:
        raise ValueError(f"{source}: population.{name}: unknown parameter (known: "
                         f"{', '.join(POPULATION_PARAMETERS)})")
    info = POPULATION_PARAMETERS[name]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{source}: population.{name} = {value!r}: expected a number")
    value = float(value)
    if math.isnan(value) or not info.lower <= value <= info.upper:
        raise ValueError(f"{source}: population.{name} = {value!r}: expected "
                         f"{info.lower:g} to {info.upper:g} ({info.doc})")
    return value


def population_from_table(table: Mapping[str, Any], *, source: str) -> PopulationModel:
    """A ``PopulationModel`` from a ``[population]`` table (missing keys keep their
    defaults); errors name ``source``, the key and the value."""
    values = {name: check_parameter(name, value, source=source)
              for name, value in table.items() if name != "format"}
    if table.get("format", POPULATION_FORMAT) != POPULATION_FORMAT:
        raise ValueError(f"{source}: population.format = {table['format']!r}: expected "
                         f"{POPULATION_FORMAT}")
    return PopulationModel(**values)


BUNDLED = Path(__file__).resolve().parent / "populations"


def population_path(name: str, *, relative_to: str | Path) -> Path:
    """Where the population a protocol names lives: a bare name (no folder, no suffix) is a
    population shipped with the toolkit (``BUNDLED``/<name>.toml, e.g. "hri2018-fitted"), so
    a protocol copied anywhere still finds it; anything else is a path, relative to the
    folder ``relative_to`` unless absolute."""
    candidate = Path(name)
    if candidate.name == name and not candidate.suffix:
        return BUNDLED / f"{name}.toml"
    return candidate if candidate.is_absolute() else Path(relative_to) / candidate


def load_population(path: str | Path) -> PopulationModel:
    """Read a population TOML file (``[population]`` table)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"{path}: cannot read the population file: {error}") from None
    if not isinstance(data.get("population"), dict):
        raise ValueError(f"{path}: no [population] table")
    return population_from_table(data["population"], source=str(path))


def _toml_float(value: float) -> str:
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def population_to_toml(model: PopulationModel, *, comments: str = "") -> str:
    """The TOML text of ``model``: ``comments`` (each line prefixed with '# '), then the
    ``[population]`` table with every parameter and its meaning."""
    lines = [f"# {line}".rstrip() for line in comments.splitlines()]
    lines += ["", "[population]", f"format = {POPULATION_FORMAT}"]
    for name, info in POPULATION_PARAMETERS.items():
        lines.append(f"{name} = {_toml_float(getattr(model, name))}  # {info.doc}")
    return "\n".join(lines) + "\n"


def participant_rng(seed: int, participant: int) -> np.random.Generator:
    """The Generator of participant ``participant`` in a study seeded with ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(participant)]))


def simulated_person(kind: str, scene: Scene, desired: Trajectory, *,
                     participant_rng: np.random.Generator, trial_rng: np.random.Generator,
                     population: PopulationModel | None = None, told_one_aspect: bool = False,
                     stiffness: np.ndarray | None = None) -> SimulatedHuman:
    """The simulated participant of one trial, wanting the arm on ``desired``: who they are
    (drawn from ``population``, default ``PopulationModel()``, with the participant's
    Generator, so the same person on every trial), how this trial varies for them (onset and
    teaching time) and the moment-to-moment noise of their pushes (the trial's Generator).
    ``kind`` "noisy" is the population as drawn; "optimal" and "biased" put that preset's
    noise and coupling on the drawn person. ``told_one_aspect``: their instructions say the
    robot learns one aspect per push (``PersonParameters.told``); ``stiffness``: (dof,) the arm's
    joint stiffness, which their grip works against (``SimulatedHuman``)."""
    from study.humans.base import SIMULATED_KINDS
    from study.humans.simulated import SimulatedHuman, parameters_for_kind

    if kind not in SIMULATED_KINDS:
        raise ValueError(f"unknown simulated human kind {kind!r}; choose one of "
                         f"{SIMULATED_KINDS}")
    model = PopulationModel() if population is None else population
    person = model.draw(participant_rng)
    jitter_rng, behaviour_rng = trial_rng.spawn(2)
    person = model.for_trial(person, jitter_rng).told(told_one_aspect)
    if kind != "noisy":
        person = parameters_for_kind(kind, base=person)
    return SimulatedHuman(scene, desired, person, rng=behaviour_rng, kind=kind,
                          stiffness=stiffness)
