"""The Section 3 results: identical learners for the optimal human, and for the noisy
human one-at-a-time learns (almost) nothing about the human feature, takes a shorter
path and needs fewer interactions than all-at-once."""

import numpy as np
import pytest
import scipy.stats

from study.planar.experiment import (
    SimulationSettings,
    mean_ci,
    run_study,
    summarise,
)
from study.planar.humans import NoisyHuman, OptimalHuman


@pytest.fixture(scope="module")
def noisy():
    return run_study(NoisyHuman(), runs=100, seed=0)


@pytest.fixture(scope="module")
def optimal():
    return run_study(OptimalHuman(), runs=5, seed=0)


def test_optimal_human_gives_identical_results(optimal):
    reference = optimal.runs["all_at_once"]
    for strategy in ("one_at_a_time", "one_at_a_time_exact"):
        for a, b in zip(reference, optimal.runs[strategy], strict=True):
            np.testing.assert_array_equal(a.thetas, b.thetas)
            np.testing.assert_array_equal(a.interacted, b.interacted)
    run = reference[0]
    assert np.all(run.thetas[:, 1] == 0.0)  # the human weight is never touched
    assert run.thetas[-1, 0] == pytest.approx(0.5, abs=0.05)  # close to theta* = 0.5
    assert 0 < run.interaction_steps < 10
    # After the corrections the robot is within the margin of the desired trajectory.
    last = np.flatnonzero(run.interacted).max()
    gaps = np.linalg.norm(run.positions - optimal.desired.waypoints, axis=1)
    assert np.all(gaps[last + 1 :] <= OptimalHuman().margin)


def test_noisy_human_one_at_a_time_avoids_unintended_learning(noisy):
    aao = summarise(noisy.runs["all_at_once"])
    oat = summarise(noisy.runs["one_at_a_time"])
    human = 1  # ("table", "human")
    assert oat.path_length_per_feature[human] < 0.02
    assert oat.path_length_per_feature[human] < 0.2 * aao.path_length_per_feature[human]
    assert aao.path_length_per_feature_ci[human][0] > 0.1  # all-at-once really does learn it
    assert oat.path_length < aao.path_length
    assert oat.interaction_steps < aao.interaction_steps - 1
    assert oat.path_length_of_mean < aao.path_length_of_mean
    # Both end near theta* in the table weight.
    assert aao.theta_final[0] == pytest.approx(0.5, abs=0.05)
    assert oat.theta_final[0] == pytest.approx(0.5, abs=0.05)


def test_exact_coincides_with_the_heuristic_in_the_planar_world(noisy):
    # x and y separate, so J is diagonal and Eq. 9 with |.| and unit columns is Eq. 10.
    for a, b in zip(noisy.runs["one_at_a_time"], noisy.runs["one_at_a_time_exact"], strict=True):
        np.testing.assert_allclose(a.thetas, b.thetas, atol=1e-12)


def test_run_invariants(noisy):
    window = SimulationSettings().window
    for run in noisy.runs["one_at_a_time"][:20]:
        np.testing.assert_array_equal(run.thetas[0], [0.0, 0.0])
        assert not run.interacted[0] and not run.interacted[-1]  # fixed start and goal
        learned_at = [int(u.time) for u in run.updates]
        # Learning happens only at pushes whose window fits before the goal.
        assert set(learned_at) == {
            t for t in np.flatnonzero(run.interacted) if t + window <= len(run.interacted) - 1
        }
        for update in run.updates:
            assert np.count_nonzero(update.theta_after != update.theta_before) <= 1
        assert run.path_length == pytest.approx(
            np.linalg.norm(np.diff(run.thetas, axis=0), axis=1).sum()
        )


def test_study_is_reproducible_from_the_seed():
    a = run_study(NoisyHuman(), runs=3, seed=11, strategies=("all_at_once",))
    b = run_study(NoisyHuman(), runs=3, seed=11, strategies=("all_at_once",))
    c = run_study(NoisyHuman(), runs=3, seed=12, strategies=("all_at_once",))
    for x, y in zip(a.runs["all_at_once"], b.runs["all_at_once"], strict=True):
        np.testing.assert_array_equal(x.thetas, y.thetas)
    assert not np.array_equal(a.runs["all_at_once"][0].thetas, c.runs["all_at_once"][0].thetas)


def test_mean_ci_is_the_t_interval():
    samples = np.array([1.0, 2.0, 4.0, 7.0])
    mean, ci = mean_ci(samples)
    low, high = scipy.stats.t.interval(0.95, 3, loc=3.5, scale=scipy.stats.sem(samples))
    assert mean == 3.5
    np.testing.assert_allclose(ci, [low, high])
    np.testing.assert_array_equal(mean_ci(np.array([2.0]))[1], [2.0, 2.0])


def test_bad_study_input():
    with pytest.raises(ValueError, match="runs"):
        run_study(OptimalHuman(), runs=0, seed=0)
    with pytest.raises(ValueError, match="theta_star"):
        SimulationSettings(theta_star=np.zeros(3))
    with pytest.raises(ValueError, match="one strategy"):
        r = run_study(OptimalHuman(), runs=1, seed=0)
        summarise(r.runs["all_at_once"] + r.runs["one_at_a_time"])


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize(
    "human",
    [NoisyHuman(), NoisyHuman(noise=0.3, bias=0.25), NoisyHuman(noise=0.05, bias=0.75),
     NoisyHuman(margin=0.5)],
)
def test_noisy_result_holds_for_other_seeds_and_people(seed, human):
    result = run_study(human, runs=100, seed=seed, strategies=("all_at_once", "one_at_a_time"))
    aao = summarise(result.runs["all_at_once"])
    oat = summarise(result.runs["one_at_a_time"])
    assert oat.path_length_per_feature[1] < 0.2 * aao.path_length_per_feature[1]
    assert oat.path_length < aao.path_length
    assert oat.interaction_steps < aao.interaction_steps


@pytest.mark.parametrize("learner", ["bayesian", "filtered_agreement"])
@pytest.mark.parametrize("seed", [0, 2, 9])
def test_bayesian_learns_no_more_human_weight_and_no_longer_path(seed, learner):
    # The check, on a few seeds: with the noisy person the Bayesian learner's
    # human-weight path is at most one-at-a-time's and its mean path no longer (README
    # "In the 2-D world" reports 60 seeds, and where the paper's mean-path measure
    # differs); so are filtered_agreement's, whose updates are one-at-a-time's or none.
    result = run_study(NoisyHuman(), runs=100, seed=seed,
                       strategies=("one_at_a_time", learner))
    oat = summarise(result.runs["one_at_a_time"])
    bayes = summarise(result.runs[learner])
    assert bayes.path_length_per_feature[1] <= oat.path_length_per_feature[1]
    assert bayes.path_length <= oat.path_length


def test_learners_beyond_the_paper_with_the_optimal_person():
    # Pushes exactly towards the desired trajectory are pure table pushes: every learner
    # that reads the push as meant for one feature, and the confidence learner (relevance
    # 1 for a push explained by the table alone), learn exactly what all-at-once learns.
    result = run_study(OptimalHuman(), runs=3, seed=0)
    for strategy in ("bayesian", "filtered", "filtered_agreement", "confidence"):
        for a, b in zip(result.runs["all_at_once"], result.runs[strategy], strict=True):
            np.testing.assert_allclose(a.thetas, b.thetas, atol=1e-12)
