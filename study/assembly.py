"""From a protocol to the parts of a trial and of a session: the task's planner and ideal
plan, the feature ranges, the learner, the interaction and safety limits, the arm (MuJoCo or
a Franka), the person (simulated, at MuJoCo's viewer, or at a real arm) and the recorder.

This is the one place a ``StudyDesign`` becomes running parts: ``phri trial``, ``phri
session``, the simulated studies and the benchmarks all build their trials here, so no
study number is restated anywhere else.
"""

from __future__ import annotations

import contextlib
import functools
import ipaddress
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.design import StudyDesign, TaskDesign
from study.humans.base import SIMULATED_KINDS
from study.recording.format import STATUS_ABORTED, TrialInfo
from study.recording.writer import McapRecorder
from study.runner import SessionBackends, TrialContext
from study.trial import TrialSpec

ARMS = ("mujoco", "franka")
INTERACTIVE_HUMAN = "interactive"  # a person at MuJoCo's viewer (--arm mujoco)
REAL_HUMAN = "real"  # a person pushing a real arm (--arm franka)
FRANKA_DEFAULT_IP = "127.0.0.1"  # franky-sim


# ----------------------------------------------------------------- one task's world
@functools.lru_cache(maxsize=4)
def scene_for(robot: str) -> Any:
    """The robot's ``Scene`` (MuJoCo + Pinocchio), loaded once per process."""
    from study.robot.scene import load_scene

    return load_scene(robot)


@dataclass
class TaskWorld:
    """What one task needs in one process, built once: the task, its scene, a planner
    factory, the ideal plan for theta* (what a simulated person wants, and every trial's
    reference) and the feature ranges of paper footnote 2 when they are needed."""

    design: StudyDesign
    task: TaskDesign
    scene: Any
    make_planner: Callable[[], Any]
    ideal: Any
    _ranges: np.ndarray | None = field(default=None, repr=False)
    _opening: Any = field(default=None, repr=False)

    def opening(self) -> Any:
        """The plan for theta0 every trial of the task starts with, planned once (a cold
        plan, with the goal's inverse kinematics: the dearest plan of a trial)."""
        if self._opening is None:
            self._opening = self.make_planner().plan(self.task.theta0)
        return self._opening

    def ranges(self) -> np.ndarray:
        """(F,) feature ranges: the protocol's, or calibrated by our planner over the
        protocol's weight grid (``[learner] range_source``)."""
        if self._ranges is None:
            if self.design.learner.range_source == "given":
                self._ranges = np.asarray(self.design.learner.ranges, dtype=float)
            else:
                from study.robot.calibration import calibrate_ranges, product_grid

                grid = product_grid(len(self.design.learned_features),
                                    values=self.design.learner.calibration_grid)
                self._ranges = calibrate_ranges(self.make_planner(), weight_grid=grid)
        return self._ranges


def planner_factory(design: StudyDesign, task: TaskDesign, scene: Any) -> Callable[[], Any]:
    """A function making a fresh ``ArmPlanner`` for ``task`` with the protocol's planner,
    features and fixed weights."""
    from study.robot.planner import ArmPlanner, PlannerOptions

    goal = ({"goal_position": task.goal_position} if task.goal_position is not None
            else {"goal_q": task.goal})
    options = PlannerOptions(max_iterations=design.planner.max_iterations)
    return functools.partial(
        ArmPlanner, scene, start=task.start, feature_names=design.learned_features,
        n_waypoints=design.planner.waypoints, horizon=design.planner.horizon,
        efficiency_weight=design.fixed_weights.get("efficiency", 1.0), options=options,
        **goal)


_WORLDS: dict[tuple, TaskWorld] = {}


def _world_key(design: StudyDesign, task: TaskDesign) -> tuple:
    """Everything a task's world depends on (so that a design changed with
    ``dataclasses.replace`` never meets a world built for another)."""

    def values(array: np.ndarray | None) -> tuple[float, ...] | None:
        return None if array is None else tuple(np.asarray(array, dtype=float).tolist())

    learner = design.learner
    return (design.robot.name, design.learned_features,
            tuple(sorted(design.fixed_weights.items())), design.planner.waypoints,
            design.planner.horizon, design.planner.max_iterations, learner.range_source,
            values(learner.ranges), learner.calibration_grid, task.name, values(task.start),
            values(task.goal), values(task.goal_position), values(task.theta_star))


def task_world(design: StudyDesign, task_name: str) -> TaskWorld:
    """The ``TaskWorld`` of ``task_name``, built once per process."""
    if task_name not in design.tasks:
        raise ValueError(f"{design.source}: no task {task_name!r}; the protocol defines "
                         f"{', '.join(design.tasks)}")
    task = design.tasks[task_name]
    key = _world_key(design, task)
    if key not in _WORLDS:
        scene = scene_for(design.robot.name)
        make_planner = planner_factory(design, task, scene)
        _WORLDS[key] = TaskWorld(design=design, task=task, scene=scene,
                                 make_planner=make_planner,
                                 ideal=make_planner().plan(task.theta_star))
    return _WORLDS[key]


def trial_spec(design: StudyDesign, world: TaskWorld, strategy: str, seed: int, *,
               concurrent_learning: bool = False) -> TrialSpec:
    """The ``TrialSpec`` of one trial: the protocol's rates, horizon, interaction and
    learner. The ranges are calibrated only when something needs them (one-at-a-time
    normalises by them; the admittance scaling uses them for every strategy)."""
    from study.robot.interaction import InteractionConfig

    scaled = design.interaction.admittance_scaling != "none"
    ranges = world.ranges() if scaled or strategy != "all_at_once" else None
    return TrialSpec(
        task=world.task, strategy=strategy, seed=int(seed),
        interaction=InteractionConfig(
            thresholds=design.interaction.torque_thresholds,
            admittance_gain=design.interaction.gain_for(ranges),
            window=design.interaction.deformation_window),
        learner_config=design.learner_config(ranges=ranges),
        control_rate=design.robot.control_rate_hz,
        recording_rate=design.robot.recording_rate_hz,
        update_rate=design.interaction.update_rate_hz,
        horizon=design.planner.horizon,
        settle_time=design.planner.settle_time,
        goal_tolerance=design.planner.goal_tolerance,
        concurrent_learning=concurrent_learning,
    )


def simulated_arm(design: StudyDesign, scene: Any, q0: np.ndarray) -> Any:
    """A MuJoCo arm at ``q0`` with the protocol's [safety] limits and watchdog."""
    from study.arms.control import ControlLimits
    from study.arms.mujoco_arm import MuJoCoArm

    limits = ControlLimits(torque_limits=design.safety.max_joint_torque,
                           velocity_limits=design.safety.max_joint_speed,
                           force_limit=design.safety.max_interaction_force)
    return MuJoCoArm(scene, q0=q0, limits=limits,
                     watchdog_timeout=design.safety.watchdog_timeout)


def simulated_person(world: TaskWorld, kind: str, *, participant_rng: np.random.Generator,
                     trial_rng: np.random.Generator, population: Any = None,
                     strategy: str | None = None) -> Any:
    """The simulated participant of one trial: their traits drawn from ``population`` (the
    protocol's, ``StudyDesign.population``; None: the default people) with the participant's
    Generator (the same on all their trials), their trial-to-trial variation and
    moment-to-moment noise from the trial's; they want the arm on the task's ideal
    trajectory, were told the condition's ``strategy`` (paper 4.6: whether it learns one
    aspect per push, ``updates_one_feature``) and feel the arm's tracking stiffness."""
    from study.arms.control import TrackingGains
    from study.humans.population import simulated_person as draw_person
    from study.robot.learner_factory import updates_one_feature

    design = world.design
    gains = TrackingGains.for_robot(design.robot.name, world.scene.dof,
                                    np.asarray(design.safety.max_joint_torque, dtype=float))
    return draw_person(kind, world.scene, world.ideal.trajectory,
                       participant_rng=participant_rng, trial_rng=trial_rng,
                       population=population, stiffness=gains.stiffness,
                       told_one_aspect=strategy is not None and updates_one_feature(
                           strategy, design.learner_config()))


def check_human_kind(kind: str) -> str:
    if kind not in SIMULATED_KINDS:
        raise ValueError(f"simulated person kind {kind!r}: expected one of "
                         f"{', '.join(SIMULATED_KINDS)}")
    return kind


# ----------------------------------------------------------------- one headless trial
@dataclass(frozen=True)
class SimulatedTrial:
    """The parts of one simulated trial, ready to ``run``; the arm is closed afterwards."""

    design: StudyDesign
    world: TaskWorld
    spec: TrialSpec
    arm: Any
    human: Any
    learner: Any
    planner: Any

    def memory_sink(self) -> Any:
        """A fresh in-memory sink for this trial."""
        from study.recording.memory import MemorySink

        return MemorySink(feature_names=self.design.learned_features,
                          theta0=self.world.task.theta0, theta_star=self.world.task.theta_star,
                          sample_period=1.0 / self.spec.recording_rate)

    def trial_info(self, *, participant: str, trial: int = 0,
                   extra: dict[str, str] | None = None) -> TrialInfo:
        """The recording metadata of this trial."""
        task = self.world.task
        return TrialInfo(
            participant=participant, task=task.name, strategy=self.spec.strategy,
            trial=trial, seed=self.spec.seed, protocol_sha256=self.design.sha256,
            feature_names=self.design.learned_features,
            joint_names=tuple(self.world.scene.joint_names), theta0=task.theta0,
            theta_star=task.theta_star, sample_period=1.0 / self.spec.recording_rate,
            extra={"protocol": self.design.name, **(extra or {})})

    def run(self, sink: Any, **options: Any) -> Any:
        """``run_trial`` with these parts; ``options`` go to it (e.g. ``should_abort``)."""
        from study.trial import run_trial

        options = {"initial_plan": self.world.opening(), **options}
        try:
            return run_trial(self.spec, arm=self.arm, human=self.human, learner=self.learner,
                             planner=self.planner, sink=sink, ideal_plan=self.world.ideal,
                             **options)
        finally:
            self.arm.close()


def simulated_trial(design: StudyDesign, *, task: str, strategy: str, human: str = "noisy",
                    seed: int = 0) -> SimulatedTrial:
    """One trial of the protocol's ``task`` with ``strategy`` (any learner of
    ``study.robot.learners.STRATEGIES``) on the simulated arm, pushed by a simulated person
    of kind ``human`` drawn from the protocol's population.

    ``seed`` seeds the person (numpy SeedSequence [protocol seed, seed]) and their trial
    noise ([protocol seed, seed, 1]); the same protocol and seed give the same trial.
    """
    from study.robot.learner_factory import make_learner

    check_human_kind(human)
    world = task_world(design, task)
    spec = trial_spec(design, world, strategy, seed)
    entropy = [design.seed, int(seed)]
    person = simulated_person(
        world, human, participant_rng=np.random.default_rng(np.random.SeedSequence(entropy)),
        trial_rng=np.random.default_rng(np.random.SeedSequence([*entropy, 1])),
        population=design.population, strategy=strategy)
    return SimulatedTrial(design=design, world=world, spec=spec,
                          arm=simulated_arm(design, world.scene, world.task.start),
                          human=person, learner=make_learner(strategy, spec.learner_config),
                          planner=world.make_planner())


# ----------------------------------------------------------------- sessions
class PacedArm:
    """An arm wrapper that keeps a simulation at ``pace`` x wall-clock speed (a demo, or a
    test that must catch a trial in the middle)."""

    def __init__(self, arm: Any, *, pace: float) -> None:
        self._arm = arm
        self._period = arm.capabilities.control_period / pace
        self._next = time.perf_counter()

    def wait_for_next_cycle(self):
        self._next += self._period
        delay = self._next - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        return self._arm.wait_for_next_cycle()

    def __getattr__(self, name: str):
        return getattr(self._arm, name)


def simulated_kind(human: str) -> str:
    """The kind in ``--human simulated:<kind>`` (``simulated`` alone: noisy)."""
    kind = human.removeprefix("simulated:") if human.startswith("simulated") else None
    if kind in ("simulated", ""):
        kind = "noisy"
    if kind not in SIMULATED_KINDS:
        raise ValueError(f"--human {human!r}: expected simulated:<kind> with kind one of "
                         f"{', '.join(SIMULATED_KINDS)} (a real person needs a real arm "
                         "backend)")
    return kind


def _session_mode(arm: str, human: str, *, pace: float | None,
                  robot_ip: str | None) -> str:
    """Which session ``--arm`` / ``--human`` ask for: "simulated", "interactive" or
    "franka"; a ValueError naming the option and value for anything else."""
    if arm not in ARMS:
        raise ValueError(f"--arm {arm!r}: expected one of {', '.join(ARMS)} (mujoco: the "
                         "simulated arm; franka: a Franka Panda / FR3 through pylibfranka)")
    if robot_ip is not None and arm != "franka":
        raise ValueError(f"--robot-ip {robot_ip!r} is for --arm franka, not --arm {arm}")
    if arm == "franka":
        if human != REAL_HUMAN:
            raise ValueError(
                f"--arm franka --human {human!r}: on the real arm the participant pushes it "
                f"with their hands; use --human {REAL_HUMAN} (a simulated person or MuJoCo's "
                "viewer can only push --arm mujoco)")
        mode = "franka"
    elif human == INTERACTIVE_HUMAN:
        mode = "interactive"
    elif human == REAL_HUMAN or not human.startswith("simulated"):
        raise ValueError(
            f"--arm mujoco --human {human!r}: expected simulated:<kind> with kind one of "
            f"{', '.join(SIMULATED_KINDS)}, or {INTERACTIVE_HUMAN} (a person pushing the "
            f"simulated arm in MuJoCo's viewer); --human {REAL_HUMAN} needs --arm franka")
    else:
        simulated_kind(human)
        mode = "simulated"
    if pace is not None and mode != "simulated":
        raise ValueError(f"--pace {pace} is for a simulated person; with --human {human} the "
                         "person sets the pace (real time)")
    if pace is not None and not pace > 0:
        raise ValueError(f"--pace must be positive, got {pace}")
    return mode


def franka_config(design: StudyDesign, robot_ip: str | None = None) -> Any:
    """The ``FrankaConfig`` of a session: the protocol's [safety] limits (joint torque and
    speed, hand force, watchdog) at ``robot_ip`` (default 127.0.0.1, franky-sim). A real-time
    kernel is demanded for every address but the loopback (a robot is never there)."""
    from study.arms.franka import FrankaConfig

    address = FRANKA_DEFAULT_IP if robot_ip is None else robot_ip
    try:
        loopback = ipaddress.ip_address(address).is_loopback
    except ValueError:
        raise ValueError(f"--robot-ip {address!r}: expected an IP address such as 172.16.0.2 "
                         "(host names are not looked up)") from None
    safety = design.safety
    try:
        return FrankaConfig(robot_ip=address,
                            torque_limits=tuple(map(float, safety.max_joint_torque)),
                            velocity_limits=tuple(map(float, safety.max_joint_speed)),
                            force_limit=float(safety.max_interaction_force),
                            watchdog_timeout=float(safety.watchdog_timeout),
                            realtime=not loopback)
    except ValueError as error:
        raise ValueError(f"{design.source}: [safety] does not fit the Franka: {error}") from None


def _no_trial(sink: Any, n_features: int, detail: str) -> None:
    """Report a trial that could not start (the arm unreachable): recorded as aborted."""
    sink.event(0.0, "arm_unavailable", detail)
    nan = np.full(n_features, np.nan)
    sink.trial_end(0.0, status=STATUS_ABORTED, phi_executed=nan, phi_final_plan=nan,
                   phi_ideal=nan)


def _franka_runner(design: StudyDesign, robot_ip: str | None,
                   resources: contextlib.ExitStack) -> Callable[..., Any]:
    """One connection for the whole session (closed with ``resources``); before each trial
    the arm recovers from the last stop and moves slowly to the task's start."""
    from study.arms.franka import FrankaArm

    franka = FrankaArm(scene_for(design.robot.name), config=franka_config(design, robot_ip))
    resources.callback(franka.close)

    def run(ctx: TrialContext, sink: Any, should_abort: Callable[[], bool]) -> Any:
        from study.arms.franka import prepare_for_trial
        from study.humans.interactive import PhysicalHuman
        from study.robot.learner_factory import make_learner
        from study.trial import run_trial

        world = task_world(design, ctx.condition.task)
        spec = trial_spec(design, world, ctx.condition.strategy, ctx.seed,
                          concurrent_learning=True)
        planner = world.make_planner()
        opening = planner.plan(ctx.task.theta0)  # before the move, not between it and control
        try:
            prepare_for_trial(franka, ctx.task.start)
        except (ConnectionError, RuntimeError) as error:
            # recorded as aborted; the runner repeats the trial, whose recover() reconnects
            _no_trial(sink, len(design.learned_features), f"{type(error).__name__}: {error}")
            return None
        return run_trial(spec, arm=franka, human=PhysicalHuman(should_abort),
                         learner=make_learner(ctx.condition.strategy, spec.learner_config),
                         planner=planner, sink=sink, should_abort=should_abort,
                         ideal_plan=world.ideal, initial_plan=opening)

    return run


def _interactive_runner(design: StudyDesign,
                        resources: contextlib.ExitStack) -> Callable[..., Any]:
    """One simulated arm and one viewer for the whole session (the viewer shows that arm's
    MjData); each trial resets the arm to the task's start. Not paced by a wrapper: the
    person in front of the viewer paces the simulation to real time."""
    from study.humans.interactive import InteractiveHuman

    scene = scene_for(design.robot.name)
    first = next(iter(design.tasks.values()))
    sim_arm = simulated_arm(design, scene, first.start)
    resources.callback(sim_arm.close)
    opened = InteractiveHuman.open(sim_arm, scene)
    resources.callback(opened.close)

    def run(ctx: TrialContext, sink: Any, should_abort: Callable[[], bool]) -> Any:
        from study.robot.learner_factory import make_learner
        from study.trial import run_trial

        world = task_world(design, ctx.condition.task)
        spec = trial_spec(design, world, ctx.condition.strategy, ctx.seed)
        sim_arm.reset(ctx.task.start)
        # A fresh person on the same viewer: their sync schedule starts at this trial's t=0.
        person = InteractiveHuman(scene, sim_arm.data, opened.viewer,
                                  viewer_rate=1.0 / opened.period, realtime=opened.realtime)
        return run_trial(spec, arm=sim_arm, human=person,
                         learner=make_learner(ctx.condition.strategy, spec.learner_config),
                         planner=world.make_planner(), sink=sink,
                         should_abort=lambda: should_abort() or person.should_abort(),
                         ideal_plan=world.ideal)

    return run


def _simulated_runner(design: StudyDesign, kind: str,
                      pace: float | None) -> Callable[..., Any]:
    """A simulated person of ``kind`` with this participant's population-drawn traits on a
    fresh MuJoCo arm per trial."""

    def run(ctx: TrialContext, sink: Any, should_abort: Callable[[], bool]) -> Any:
        from study.robot.learner_factory import make_learner
        from study.trial import run_trial

        world = task_world(design, ctx.condition.task)
        spec = trial_spec(design, world, ctx.condition.strategy, ctx.seed)
        person = simulated_person(world, kind, participant_rng=ctx.participant_rng(),
                                  trial_rng=ctx.rng(), population=design.population,
                                  strategy=ctx.condition.strategy)
        backend = simulated_arm(design, world.scene, ctx.task.start)
        arm = backend if pace is None else PacedArm(backend, pace=pace)
        try:
            return run_trial(spec, arm=arm, human=person,
                             learner=make_learner(ctx.condition.strategy, spec.learner_config),
                             planner=world.make_planner(), sink=sink,
                             should_abort=should_abort, ideal_plan=world.ideal,
                             initial_plan=world.opening())
        finally:
            backend.close()

    return run


def make_backends(design: StudyDesign, *, arm: str = "mujoco", human: str = "simulated:noisy",
                  pace: float | None = None, robot_ip: str | None = None,
                  resources: contextlib.ExitStack | None = None) -> SessionBackends:
    """The parts of a session: the arm, the person, the protocol's learner, the arm planner
    and the MCAP recorder.

    arm "mujoco" with human "simulated:<kind>": the simulated person of that kind with this
    participant's population-drawn traits on a fresh MuJoCo arm per trial; ``pace``:
    simulated seconds per wall second (None: as fast as possible). arm "mujoco" with human
    "interactive": a person pushing the simulated arm in MuJoCo's viewer (opened now, needs
    a display). arm "franka" with human "real": the participant pushes a Franka at
    ``robot_ip`` (default 127.0.0.1, franky-sim; connected now) with the protocol's [safety]
    limits, learning concurrently with the 1 kHz loop. The viewer and the connection last
    the whole session: they are closed by ``resources`` (required for them).
    """
    mode = _session_mode(arm, human, pace=pace, robot_ip=robot_ip)
    if mode != "simulated" and resources is None:
        raise ValueError(f"--arm {arm} --human {human}: the session's arm and viewer need "
                         "an ExitStack (resources=) that closes them")
    if mode == "franka":
        run = _franka_runner(design, robot_ip, resources)
    elif mode == "interactive":
        run = _interactive_runner(design, resources)
    else:
        run = _simulated_runner(design, simulated_kind(human), pace)
    return SessionBackends(run_trial=run,
                           make_recorder=functools.partial(_recorder, robot=design.robot.name),
                           joint_names=tuple(scene_for(design.robot.name).joint_names),
                           sample_period=1.0 / design.robot.recording_rate_hz)


@functools.lru_cache(maxsize=4)
def robot_description(robot: str) -> Any:
    """The scene's URDF and meshes (``RobotDescription``), read once per process: every
    trial's 3D view (the Franka path records the same Panda model)."""
    from study.recording.robot_description import RobotDescription

    return RobotDescription.from_scene(scene_for(robot))


def _recorder(path: Path, info: TrialInfo, *, robot: str) -> McapRecorder:
    return McapRecorder(path, info, robot=robot_description(robot))
