"""Simulated participants: when and how they push, their noise, bias and population."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from study.arms.base import ArmState
from study.humans.base import Human
from study.humans.population import PopulationModel, participant_rng
from study.humans.simulated import (
    PersonParameters,
    SimulatedHuman,
    make_simulated_human,
    parameters_for_kind,
)
from study.robot.poses import solve_ik
from study.robot.scene import hand_pose, load_scene
from study.robot.types import Trajectory


@pytest.fixture(scope="module")
def scene():
    return load_scene("panda")


def _state(scene, q, t=0.0):
    position, rotation = hand_pose(scene, q)
    zero = np.zeros(scene.dof)
    return ArmState(time=t, q=q, dq=zero, tau_measured=zero, tau_ext=zero,
                    ee_position=position, ee_rotation=rotation, ee_wrench=np.zeros(6))


def _still(scene, q, duration=5.0):
    return Trajectory(waypoints=np.array([q, q]), times=np.array([0.0, duration]))


def _lowered_home(scene, drop=0.1):
    """The arm near home with the hand ``drop`` m lower, cup still upright."""
    position, _ = hand_pose(scene, np.array(scene.home))
    return solve_ik(scene, position - [0.0, 0.0, drop])


def _drive(human, scene, q, seconds, t0=0.0):
    wrenches = []
    for k in range(int(seconds * 1000)):
        t = t0 + k * 1e-3
        wrenches.append(human.act(t, _state(scene, q, t), _still(scene, q)).copy())
    return np.array(wrenches)


def test_optimal_human_pushes_towards_their_trajectory_after_the_reaction_delay(scene):
    desired = _still(scene, _lowered_home(scene))
    params = parameters_for_kind("optimal")
    human = make_simulated_human("optimal", scene, desired, rng=np.random.default_rng(0))
    assert isinstance(human, Human)
    wrenches = _drive(human, scene, np.array(scene.home), 1.0)
    onset = np.argmax(np.any(wrenches != 0, axis=1))
    assert onset == pytest.approx(params.reaction_delay * 1000, abs=params.decision_period
                                  * 1000 + 1)
    force = wrenches[-1, :3]
    height_error = hand_pose(scene, _lowered_home(scene))[0][2] - hand_pose(
        scene, np.array(scene.home))[0][2]
    assert height_error < -0.05
    assert force[2] < 0 and abs(force[2]) > 5 * np.abs(force[:2]).max()  # mostly down
    assert np.linalg.norm(force) <= params.max_force + 1e-9


def test_no_push_when_the_arm_is_on_their_trajectory(scene):
    human = make_simulated_human("noisy", scene, _still(scene, np.array(scene.home)),
                                 rng=np.random.default_rng(1))
    assert not np.any(_drive(human, scene, np.array(scene.home), 1.0))


def test_tilted_cup_gets_an_untilting_torque(scene):
    tilted = np.array(scene.home)
    tilted[5] += 0.5  # wrist pitch: cup tilted about 29 degrees
    human = make_simulated_human("optimal", scene, _still(scene, np.array(scene.home)),
                                 rng=np.random.default_rng(0))
    torque = _drive(human, scene, tilted, 0.5)[-1, 3:]
    assert np.linalg.norm(torque) > 1.0
    # turning the cup by this torque reduces its tilt
    _, rotation = hand_pose(scene, tilted)
    axis = rotation @ scene.cup_axis
    rotated_axis = axis + 1e-3 * np.cross(torque / np.linalg.norm(torque), axis)
    assert rotated_axis[2] / np.linalg.norm(rotated_axis) > axis[2]


def test_noise_is_reproducible_and_biased_push_tilts_the_cup(scene):
    desired = _still(scene, _lowered_home(scene))
    runs = [_drive(make_simulated_human("noisy", scene, desired,
                                        rng=np.random.default_rng(7)), scene,
                   np.array(scene.home), 1.0) for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])
    optimal = _drive(make_simulated_human("optimal", scene, desired,
                                          rng=np.random.default_rng(7)), scene,
                     np.array(scene.home), 1.0)
    assert np.abs(runs[0] - optimal).max() > 0.5  # the noise is there
    biased = _drive(make_simulated_human("biased", scene, desired,
                                         rng=np.random.default_rng(7)), scene,
                    np.array(scene.home), 1.0)
    # same force as the optimal person, plus a torque about a horizontal axis
    np.testing.assert_allclose(biased[-1, :3], optimal[-1, :3])
    bias_torque = biased[-1, 3:] - optimal[-1, 3:]
    assert np.linalg.norm(bias_torque) == pytest.approx(
        parameters_for_kind("biased").bias * -optimal[-1, 2], rel=1e-6)
    assert abs(bias_torque[2]) < 1e-9


def test_population_draws_reproducible_varied_people():
    model = PopulationModel()
    first = model.draw_many(30, np.random.default_rng(np.random.SeedSequence([2018, 0])))
    again = model.draw_many(30, np.random.default_rng(np.random.SeedSequence([2018, 0])))
    assert first == again
    gains = np.array([p.force_gain for p in first])
    delays = np.array([p.reaction_delay for p in first])
    assert gains.std() > 0.1 * gains.mean() and delays.std() > 0.05 * delays.mean()
    assert all(p.bias >= 0 and p.noise_force > 0 for p in first)
    other = model.draw_many(30, np.random.default_rng(np.random.SeedSequence([2018, 1])))
    assert other != first


def test_bad_parameters_are_rejected(scene):
    with pytest.raises(ValueError, match="reaction_delay"):
        PersonParameters(reaction_delay=-0.1)
    with pytest.raises(ValueError, match="kind"):
        make_simulated_human("clumsy", scene, _still(scene, np.array(scene.home)),
                             rng=np.random.default_rng(0))
    human = SimulatedHuman(scene, _still(scene, np.array(scene.home)),
                           replace(PersonParameters(), max_force=0.0),
                           rng=np.random.default_rng(0))
    assert not np.any(_drive(human, scene, _lowered_home(scene), 0.5)[:, :3])


# ----------------------------------------------------------------- the calibrated mechanisms
def _tilted_lowered(scene):
    """The arm of ``_lowered_home`` raised back to home height with the cup tilted: height
    and tilt both wrong against a desired ``_lowered_home``."""
    q = np.array(scene.home)
    q[6] += 0.6  # the last joint: cup tilted by 0.6 rad (34 degrees)
    return q


def _person(scene, desired, **changes):
    params = replace(PersonParameters(), reaction_delay=0.05, **changes)
    return SimulatedHuman(scene, desired, params, rng=np.random.default_rng(3))


def test_sequential_person_pushes_only_the_most_salient_aspect_until_it_is_fixed(scene):
    desired = _still(scene, _lowered_home(scene))
    tilted = _tilted_lowered(scene)
    # grip 0: they do not hold the hand in place while turning the cup (no holding force)
    person = _person(scene, desired, attention="sequential", tilt_margin=0.05, grip=0.0)
    wrenches = _drive(person, scene, tilted, 0.5)
    pushing = wrenches[np.any(wrenches != 0, axis=1)]
    assert len(pushing) > 0
    error, excess_tilt, _ = person.errors(0.0, _state(scene, tilted))
    salience = person._salience(error, excess_tilt)
    assert salience["tilt"] > salience["height"] > 1  # both wrong, the tilt more
    # only the tilt: a torque, no force, for as long as the tilt stays wrong
    assert np.all(pushing[:, :3] == 0) and np.all(np.linalg.norm(pushing[:, 3:], axis=1) > 0)
    # once the tilt is fixed (cup as on the desired trajectory) they turn to the height
    fixed_tilt = _drive(person, scene, np.array(scene.home), 0.5, t0=0.5)
    assert np.all(fixed_tilt[-100:, 3:] == 0) and np.all(fixed_tilt[-100:, 2] < 0)
    # a person who attends to both at once pushes both from the start
    together = _drive(_person(scene, desired, tilt_margin=0.05), scene, tilted, 0.5)
    last = together[-1]
    assert last[2] < 0 and np.linalg.norm(last[3:]) > 0


def test_no_push_before_onset_or_after_stop(scene):
    desired = _still(scene, _lowered_home(scene), duration=3.0)
    person = _person(scene, desired, onset=1.0, stop=2.0)
    wrenches = _drive(person, scene, np.array(scene.home), 3.0)
    active = np.flatnonzero(np.any(wrenches != 0, axis=1)) * 1e-3
    assert active.min() == pytest.approx(1.0 + 0.05, abs=0.012)
    assert 2.0 - 0.01 < active.max() <= 2.0 + person.params.decision_period


def test_pushes_come_in_bouts_of_the_drawn_length(scene):
    desired = _still(scene, _lowered_home(scene), duration=10.0)
    person = _person(scene, desired, push_duration=0.3, pause=0.5)
    pushing = np.any(_drive(person, scene, np.array(scene.home), 10.0) != 0, axis=1)
    edges = np.diff(pushing.astype(int))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    assert len(starts) >= 5  # the error is never fixed (the arm does not move), yet it rests
    lengths = (ends[: len(starts)] - starts[: len(ends)]) * 1e-3
    assert 0.1 < np.mean(lengths) < 0.6  # exponential with mean 0.3 s (about 10 draws)


def test_pushing_stops_for_good_once_the_budget_is_spent(scene):
    # the error is never fixed (the arm does not move): without a budget they push in bouts
    # to the end; with 0.7 s of pushing they stop after 0.7 s of it, whatever is still wrong
    desired = _still(scene, _lowered_home(scene), duration=6.0)
    unlimited = _person(scene, desired, push_duration=0.3, pause=0.2)
    limited = _person(scene, desired, push_duration=0.3, pause=0.2, budget=0.7)
    pushed = {}
    for name, person in (("unlimited", unlimited), ("limited", limited)):
        pushing = np.any(_drive(person, scene, np.array(scene.home), 6.0) != 0, axis=1)
        pushed[name] = (np.count_nonzero(pushing) * 1e-3, np.flatnonzero(pushing).max() * 1e-3)
    assert pushed["unlimited"][0] > 2.0 and pushed["unlimited"][1] > 5.0
    # each bout is cut to what is left of the budget (decisions every 10 ms)
    assert pushed["limited"][0] == pytest.approx(0.7, abs=0.03)
    assert pushed["limited"][1] < 3.0


def test_population_draws_budgets_per_person_and_per_trial():
    model = PopulationModel(budget_median=2.0, budget_log_sd=0.4, budget_trial_log_sd=0.3)
    people = model.draw_many(3000, participant_rng(4, 0))
    logs = np.log([p.budget for p in people])
    assert np.median(logs) == pytest.approx(np.log(2.0), abs=0.03)
    assert logs.std() == pytest.approx(0.4, rel=0.06)
    trials = np.log([model.for_trial(people[0], np.random.default_rng(k)).budget
                     for k in range(3000)])
    assert (trials - math.log(people[0].budget)).std() == pytest.approx(0.3, rel=0.06)
    # the budget takes the 13th normal, unused before: everything else is drawn as it was
    without = PopulationModel().draw_many(5, participant_rng(4, 0))
    assert [replace(p, budget=math.inf) for p in
            PopulationModel(budget_median=2.0, budget_log_sd=0.4).draw_many(
                5, participant_rng(4, 0))] == without
    assert math.isinf(without[0].budget)


def test_unintended_aspect_is_undone_only_with_probability_undo(scene):
    desired = _still(scene, np.array(scene.home))
    opening = _still(scene, np.array(scene.home))  # the robot's plan was right at first
    tilted = np.array(scene.home)
    tilted[5] += 0.6  # then the robot learned to tilt the cup
    for undo, expect_push in ((0.0, False), (1.0, True)):
        person = _person(scene, desired, undo=undo)
        person.act(0.0, _state(scene, np.array(scene.home)), opening)
        assert person.intended == ()
        wrenches = [person.act(t, _state(scene, tilted, t), opening).copy()
                    for t in np.arange(0.01, 0.5, 1e-3)]
        assert bool(np.any(wrenches)) is expect_push


def test_tilt_coupling_presses_the_hand_down_while_turning_the_cup(scene):
    desired = _still(scene, np.array(scene.home))
    tilted = np.array(scene.home)
    tilted[5] += 0.6
    # the hand's height is tolerated (wide margin): any force is the coupling's
    person = _person(scene, desired, tilt_coupling=2.0, position_margin=1.0,
                     attention="sequential")
    last = _drive(person, scene, tilted, 0.3)[-1]
    assert np.linalg.norm(last[3:]) > 1.0 and np.all(last[:2] == 0)
    assert last[2] == pytest.approx(-2.0 * np.linalg.norm(last[3:]), rel=1e-9)


def test_population_draws_onsets_from_its_log_normal():
    model = PopulationModel(onset_median=4.0, onset_log_sd=0.25)
    onsets = np.log([p.onset for p in model.draw_many(4000, participant_rng(1, 0))])
    assert np.median(onsets) == pytest.approx(np.log(4.0), abs=0.02)
    assert onsets.std() == pytest.approx(0.25, rel=0.05)
    shares = [p.attention == "sequential" for p in
              PopulationModel(sequential_share=0.3).draw_many(4000, participant_rng(1, 1))]
    assert np.mean(shares) == pytest.approx(0.3, abs=0.03)


def test_with_noise_effort_exponent_1_the_noise_is_a_share_of_the_persons_own_push():
    # Signal-dependent noise across people: at k = 1 the ratio of a person's full-push noise
    # to their hardest push has the spread of the noise alone (log-sd 0.4), and every
    # person's noise is the k = 0 draw times (their hardest push / the median).
    base = dict(max_force_median=16.0, noise_force_median=4.0, effort_log_sd=0.3,
                noise_log_sd=0.4, noise_torque_median=0.4, max_torque_median=5.0)
    apart = PopulationModel(**base).draw_many(4000, participant_rng(3, 0))
    shared = PopulationModel(**base, noise_effort_exponent=1.0).draw_many(
        4000, participant_rng(3, 0))
    for a, b in zip(apart, shared, strict=True):
        effort = a.max_force / 16.0
        assert b.max_force == a.max_force and b.noise_force == pytest.approx(
            a.noise_force * effort, rel=1e-12)
        assert b.noise_torque == pytest.approx(a.noise_torque * effort, rel=1e-12)
    ratio = np.log([p.noise_force / p.max_force for p in shared])
    assert ratio.std() == pytest.approx(0.4, rel=0.05)
    assert np.median(ratio) == pytest.approx(np.log(4.0 / 16.0), abs=0.03)
    # drawn apart, the ratio spreads by both: sqrt(0.3^2 + 0.4^2) = 0.5
    assert np.log([p.noise_force / p.max_force for p in apart]).std() == pytest.approx(
        0.5, rel=0.05)


def test_population_file_round_trips_and_bad_values_name_file_and_key(tmp_path):
    from study.humans.population import load_population, population_to_toml

    model = PopulationModel(onset_median=3.5, sequential_share=0.6, teaching_median=9.0)
    path = tmp_path / "people.toml"
    path.write_text(population_to_toml(model, comments="fitted by hand"), encoding="utf-8")
    assert load_population(path) == model
    path.write_text("[population]\nundo_mean = 1.5\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"people\.toml: population\.undo_mean = 1\.5"):
        load_population(path)


def test_simulated_person_is_the_same_person_on_every_trial_with_trial_to_trial_variation(scene):
    from study.humans.population import simulated_person

    model = PopulationModel(onset_median=4.0, trial_log_sd=0.2)
    desired = _still(scene, np.array(scene.home))
    people = [simulated_person("noisy", scene, desired, population=model,
                               participant_rng=participant_rng(5, 2),
                               trial_rng=np.random.default_rng(trial)) for trial in range(3)]
    gains = {p.params.force_gain for p in people}
    onsets = {p.params.onset for p in people}
    assert len(gains) == 1 and len(onsets) == 3
    optimal = simulated_person("optimal", scene, desired, population=model,
                               participant_rng=participant_rng(5, 2),
                               trial_rng=np.random.default_rng(0))
    assert optimal.params.noise_force == 0 and optimal.params.onset == people[0].params.onset


# ----------------------------------------------------------------- judging the plan, effort
def _plan_through(scene, first, later, *, switch=2.0, duration=6.0):
    """A plan at ``first`` until ``switch`` s, then at ``later`` (waypoints every 0.5 s)."""
    times = np.arange(0.0, duration + 1e-9, 0.5)
    return Trajectory(waypoints=np.array([first if t < switch else later for t in times]),
                      times=times)


def test_a_person_who_judges_the_plan_pushes_while_the_plan_ahead_is_wrong(scene):
    """The hand is where they want it now, but the plan ahead stays too high: judging the
    plan (lookahead) they push down; judging the hand now, not at all."""
    home, low = np.array(scene.home), _lowered_home(scene)
    desired = _plan_through(scene, home, low)  # they want the hand lowered from 2 s on
    plan = _plan_through(scene, home, home)  # the robot will stay high
    state = _state(scene, home)
    for lookahead, pushes in ((3.0, True), (0.0, False)):
        person = _person(scene, desired, lookahead=lookahead)
        wrenches = np.array([person.act(t, state, plan).copy()
                             for t in np.arange(0.0, 1.0, 1e-3)])
        assert bool(np.any(wrenches[:, 2] < 0)) is pushes
    person = _person(scene, desired, lookahead=3.0)
    error, _, _ = person.plan_errors(1.0, state, plan)
    drop = hand_pose(scene, low)[0][2] - hand_pose(scene, home)[0][2]
    # waypoints in (1, 4] s: 1.5 (right), 2.0-4.0 (5 too high): the mean of 6
    assert error[2] == pytest.approx(drop * 5 / 6, rel=1e-6)
    right = _person(scene, desired, lookahead=3.0)
    assert not np.any([right.act(t, state, desired) for t in np.arange(0.0, 1.0, 1e-3)])


def test_a_new_plan_is_seen_perception_delay_later(scene):
    home, low = np.array(scene.home), _lowered_home(scene)
    desired = _plan_through(scene, low, low)
    wrong, right = _plan_through(scene, home, home), _plan_through(scene, low, low)
    person = _person(scene, desired, lookahead=3.0, perception_delay=0.4)
    state = _state(scene, home)
    for t in np.arange(0.0, 1.0, 1e-3):  # pushing against the wrong plan
        person.act(t, state, wrong)
    assert person.pushing
    # the robot replans right at 1.0 s: they keep seeing the old plan until 1.4 s
    seen = [(t, person.plan_errors(t, state, right)[0][2]) for t in (1.0, 1.2, 1.39)]
    assert all(error < -0.05 for _, error in seen)
    assert person.plan_errors(1.41, state, right)[0][2] == pytest.approx(0.0, abs=1e-12)


def test_a_push_ramps_up_until_the_robot_yields_then_holds(scene):
    home = np.array(scene.home)
    desired = _still(scene, _lowered_home(scene), duration=6.0)
    plan = _still(scene, home, duration=6.0)
    person = _person(scene, desired, ramp_time=1.0, max_force=20.0)
    state = _state(scene, home)
    forces = [np.linalg.norm(person.act(t, state, plan)[:3])
              for t in np.arange(0.0, 0.5, 1e-3)]
    start = np.argmax(np.array(forces) > 0) * 1e-3
    assert start == pytest.approx(0.05, abs=0.012)  # after the reaction delay
    at = {round(t, 3): np.linalg.norm(person.act(t, state, plan)[:3]) for t in (0.5, 0.6)}
    # 20 N x the time since the push started (reaction delay 0.05 s after the first error)
    assert at[0.5] == pytest.approx(20.0 * (0.5 - start), abs=0.25)
    assert at[0.6] - at[0.5] == pytest.approx(2.0, abs=1e-6)
    replanned = _still(scene, home, duration=6.0)  # the robot yields: a new plan
    held = [np.linalg.norm(person.act(t, state, replanned)[:3])
            for t in np.arange(0.61, 1.2, 1e-3)]
    grown = held[int(0.05 / 1e-3)]  # growing for the reaction delay (0.05 s), then held
    assert grown == pytest.approx(held[-1]) and grown > at[0.6]


def test_told_one_aspect_per_push_they_grip_more_and_couple_less():
    person = PersonParameters(grip=0.2, bias=0.04, tilt_coupling=2.0, isolation=0.5)
    told = person.told(True)
    assert told.grip == pytest.approx(0.2 + 0.5 * 0.8)
    assert told.bias == pytest.approx(0.02) and told.tilt_coupling == pytest.approx(1.0)
    assert person.told(False) == person
    assert PersonParameters(grip=0.2, bias=0.04).told(True) == PersonParameters(grip=0.2,
                                                                              bias=0.04)


@pytest.mark.parametrize("isolation_grip", [0.0, 0.25, 1.0])
def test_isolation_grip_is_the_share_of_isolation_that_tightens_the_grip(isolation_grip):
    person = PersonParameters(grip=0.2, bias=0.04, tilt_coupling=2.0, isolation=0.5,
                              isolation_grip=isolation_grip)
    told = person.told(True)
    # the grip closes isolation x isolation_grip of its gap to 1; the couplings always
    # shrink by isolation
    assert told.grip == pytest.approx(0.2 + 0.5 * isolation_grip * 0.8)
    assert told.bias == pytest.approx(0.02) and told.tilt_coupling == pytest.approx(1.0)
    assert told.isolation_grip == isolation_grip
    with pytest.raises(ValueError, match="isolation_grip"):
        PersonParameters(isolation_grip=1.5)


@pytest.mark.parametrize(("strategy", "min_belief", "one_aspect"), [
    ("all_at_once", 0.5, False), ("one_at_a_time", 0.5, True),
    ("one_at_a_time_exact", 0.5, True), ("filtered", 0.5, True),
    ("filtered_agreement", 0.5, True), ("confidence", 0.5, False),
    ("bayesian", 0.5, True), ("bayesian", 0.9, True), ("bayesian", 0.3, False)])
def test_who_is_told_the_robot_learns_one_aspect_per_push(strategy, min_belief, one_aspect):
    # the learners that move at most one weight per push, whose instructions say so; the
    # Bayesian one only when a weight needs a belief of at least 1/2 to move
    from study.robot.learner_factory import updates_one_feature
    from study.robot.learner_parameters import BayesianParameters
    from study.robot.learners import LearnerConfig

    config = LearnerConfig.uniform(("cup", "table"), step_size=1.0, ranges=np.ones(2),
                                   bayesian=BayesianParameters(min_belief=min_belief))
    assert updates_one_feature(strategy, config) is one_aspect
    with pytest.raises(ValueError, match="unknown learning strategy 'sideways'"):
        updates_one_feature("sideways", config)


GRIP_STIFFNESS = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])  # N m / rad


def _yielding_arm(scene):
    """(q, state, motion): a pose, its state, and how the hand moves and turns, (6,), when
    the joints give way to a hand wrench (6,) under ``GRIP_STIFFNESS``."""
    from study.robot.features import hand_kinematics

    q = _lowered_home(scene)
    kin = hand_kinematics(scene, q[None, :])
    jacobian = np.vstack([kin.linear[0], kin.angular[0]])
    return q, _state(scene, q), lambda wrench: jacobian @ ((jacobian.T @ wrench)
                                                           / GRIP_STIFFNESS)


def _gripping(scene, q, grip):
    return SimulatedHuman(scene, _still(scene, q), replace(PersonParameters(), grip=grip),
                          rng=np.random.default_rng(0), stiffness=GRIP_STIFFNESS)


def test_the_grip_cancels_its_share_of_the_hand_rotation_on_the_arm(scene):
    q, state, motion = _yielding_arm(scene)
    force = np.array([0.0, 0.0, -15.0])
    bare = motion(np.r_[force, 0.0, 0.0, 0.0])[3:]
    assert np.linalg.norm(bare) > 1e-4
    for grip in (0.0, 0.4, 1.0):
        torque = _gripping(scene, q, grip).grip_torque(force, state)
        np.testing.assert_allclose(motion(np.r_[force, torque])[3:], (1 - grip) * bare,
                                   atol=1e-12)
    with pytest.raises(ValueError, match="stiffness"):
        SimulatedHuman(scene, _still(scene, q), PersonParameters(),
                       rng=np.random.default_rng(0), stiffness=np.zeros(7))


def test_turning_the_cup_they_hold_their_share_of_the_hand_in_place(scene):
    q, state, motion = _yielding_arm(scene)
    torque = np.array([2.0, -1.0, 0.0])  # about a horizontal axis: righting a cup
    bare = motion(np.r_[0.0, 0.0, 0.0, torque])
    assert np.linalg.norm(bare[:3]) > 1e-5  # a bare torque moves the hand too
    for grip in (0.0, 0.4, 1.0):
        person = _gripping(scene, q, grip)
        held = motion(np.r_[person.grip_force(torque, state), torque])
        np.testing.assert_allclose(held[:3], (1 - grip) * bare[:3], atol=1e-12)
        if grip == 1.0:  # a pure turn, and still a turn the way the torque meant
            assert held[3:] @ torque > 0
        # the Jacobian passed in gives the same push
        np.testing.assert_array_equal(
            person.grip_force(torque, state, jacobian=person.hand_jacobian(state)),
            person.grip_force(torque, state))


def test_push_errors_grow_with_the_push_and_a_push_does_not_overshoot(scene):
    home = np.array(scene.home)
    desired = _still(scene, _lowered_home(scene), duration=6.0)
    noisy = _person(scene, desired, noise_force=4.0, noise_torque=0.4, ramp_time=1.0)
    state, plan = _state(scene, home), _still(scene, home, duration=6.0)
    wrenches = np.array([noisy.act(t, state, plan).copy() for t in np.arange(0.0, 1.0, 1e-3)])
    quiet = _person(scene, desired, ramp_time=1.0)
    clean = np.array([quiet.act(t, state, plan).copy() for t in np.arange(0.0, 1.0, 1e-3)])
    error = np.linalg.norm(wrenches[:, :2] - clean[:, :2], axis=1)
    early, late = error[60:160].mean(), error[800:].mean()
    assert 0 < early < late / 3  # a tenth of the force, a tenth of the error
    # pushed down past their trajectory, the person stops instead of pulling up
    person = _person(scene, _still(scene, _lowered_home(scene), duration=6.0))
    for t in np.arange(0.0, 0.5, 1e-3):
        person.act(t, state, plan)
    assert person.pushing
    below = _lowered_home(scene, drop=0.2)  # the hand now lower than they want
    for t in np.arange(0.5, 1.0, 1e-3):
        if person.act(t, _state(scene, below, t), plan)[2] > 0 or not person.pushing:
            break
    # the push ends (after the reaction delay) without ever pulling the hand up
    assert not person.pushing and person.act(t, _state(scene, below, t), plan)[2] <= 0
    assert t < 0.5 + person.params.reaction_delay + 0.02


def test_with_overshoot_they_push_on_once_the_robot_plans_theta_star(scene):
    """They want the hand lower than theta*'s plan, by ``overshoot`` of how much lower
    theta*'s plan is than the opening plan: on theta*'s plan, a person with overshoot 0 is
    satisfied and one with overshoot 1 pushes down on (what made the recorded people push
    with the table weight at its clip). Only the aspect that was wrong moves."""
    home, low = np.array(scene.home), _lowered_home(scene, drop=0.05)
    desired, opening = _still(scene, low), _still(scene, home)
    drop = hand_pose(scene, low)[0][2] - hand_pose(scene, home)[0][2]  # about -0.05 m
    for overshoot, pushes in ((0.0, False), (1.0, True)):
        person = _person(scene, desired, overshoot=overshoot, position_margin=0.02)
        person.act(0.0, _state(scene, home), opening)  # they see the opening plan first
        assert person.intended == ("height",)
        target, _ = person._desired_at(1.0)
        np.testing.assert_allclose(target, hand_pose(scene, low)[0] + overshoot * (
            hand_pose(scene, low)[0] - hand_pose(scene, home)[0]), atol=1e-9)
        wrenches = _drive(person, scene, low, 1.0, t0=0.01)  # the robot plans theta*
        assert bool(np.any(wrenches[:, 2] < 0)) is pushes
        if pushes:  # the error they push against is overshoot x the drop
            force = wrenches[-1, 2]
            params = person.params
            assert force == pytest.approx(max(params.force_gain * overshoot * drop,
                                              -params.max_force), rel=0.05)
    # the cup's tilt was right on the opening plan, so its target stays theta*'s
    plain, shifted = (_person(scene, desired, overshoot=o) for o in (0.0, 2.0))
    for person in (plain, shifted):
        person.act(0.0, _state(scene, home), opening)
    assert shifted._desired_at(1.0)[1] == plain._desired_at(1.0)[1]
    with pytest.raises(ValueError, match="overshoot"):
        PersonParameters(overshoot=-0.1)
