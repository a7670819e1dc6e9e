"""The Bayesian intended-feature learner and filtered one-at-a-time (alone and updating on
agreement) against hand-computed
updates, their invariants, and the parameter fits against data drawn from known values."""

import math

import numpy as np
import pytest
import scipy.special
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from study.robot.intent_learners import (
    _log_direction_normaliser,
    credible_weights,
    filter_scores,
    fit_rationality,
    fit_time_constant,
    prediction_error,
    starts_new_correction,
)
from study.robot.learner_factory import make_learner
from study.robot.learner_parameters import BayesianParameters, FilterParameters
from study.robot.learners import LearnerConfig

RANGES = np.array([1.876, 0.692])  # the study's cup and table ranges


def _config(**parameters) -> LearnerConfig:
    return LearnerConfig.uniform(("cup", "table"), step_size=2.0, ranges=RANGES, **parameters)


def _bayesian(beta=10.0, gap=0.6, min_belief=2 / 3):
    return make_learner("bayesian", _config(bayesian=BayesianParameters(
        rationality=beta, correction_gap=gap, min_belief=min_belief)))


def test_bayesian_by_hand():
    learner = _bayesian()
    theta = np.array([0.1, 0.2])
    # Push 1: d = (0.03 / 1.876, -0.05 / 0.692); b(table) = 1 / (1 + exp(-10 (|d_t| - |d_c|))).
    d_cup, d_table = 0.03 / 1.876, 0.05 / 0.692
    first = learner.update(theta, np.array([0.03, -0.05]), time=1.0)
    b_table = 1.0 / (1.0 + math.exp(-10.0 * (d_table - d_cup)))
    assert b_table == pytest.approx(0.63706, abs=1e-5)
    np.testing.assert_allclose(first.scores, [1 - b_table, b_table], rtol=1e-12)
    # below 2/3: an ambiguous push moves nothing
    np.testing.assert_array_equal(first.theta_after, theta)
    assert first.chosen is None
    # Push 2, 0.1 s later (same correction): the evidence adds up, 10 (2 |d_t| - |d_c|).
    second = learner.update(theta, np.array([0.0, -0.05]), time=1.1)
    b_table = 1.0 / (1.0 + math.exp(-10.0 * (2 * d_table - d_cup)))
    assert b_table == pytest.approx(0.78333, abs=1e-5)
    np.testing.assert_allclose(second.scores, [1 - b_table, b_table], rtol=1e-12)
    # credible set {table}, renormalised to 1: Eq. 10's full step, 0.2 - 2 * (-0.05)
    np.testing.assert_allclose(second.theta_after, [0.1, 0.3], rtol=1e-12)
    assert second.chosen == 1 and second.strategy == "bayesian" and second.time == 1.1
    # Push 3, 0.9 s later: a new correction starts from the uniform prior.
    third = learner.update(theta, np.array([0.03, -0.05]), time=2.0)
    np.testing.assert_allclose(third.scores, first.scores, rtol=1e-12)


def test_bayesian_default_decides_on_the_correction_not_the_push():
    # min_belief 1/2 (the protocol's): the first push moves its most probable feature; a
    # later push of the same correction that changed the cup more is still read as table.
    learner = _bayesian(beta=10.0, min_belief=0.5)
    first = learner.update(np.zeros(2), np.array([0.03, -0.05]), time=0.0)
    np.testing.assert_allclose(first.theta_after, [0.0, 0.1])
    noisy = np.array([0.05, -0.01])  # |0.05| / 1.876 > |0.01| / 0.692: cup alone
    second = learner.update(first.theta_after, noisy, time=0.1)
    assert second.scores[1] > 0.5 and second.chosen == 1
    np.testing.assert_allclose(second.theta_after, [0.0, 0.12])
    assert make_learner("one_at_a_time", _config()).update(np.zeros(2), noisy).chosen == 0


def test_bayesian_uses_the_planners_jacobian_when_given():
    # Eq. 8 with J(theta_i): in normalised units J's table column is (-0.9, -0.5) (raising
    # the table weight also tilts the cup), the cup column (-1, 0). A push along the table
    # column changes the cup more (0.9 > 0.5), yet it is a table push: s = (0.9, 1.03) c.
    normalised = np.array([[-1.0, -0.9], [0.0, -0.5]])  # rows features, columns weights
    jacobian = normalised * RANGES[:, None]
    delta = -jacobian[:, 1] * 0.05  # along the table column
    with_j = _bayesian(beta=10.0, min_belief=0.5).update(np.zeros(2), delta,
                                                          jacobian=lambda: jacobian)
    without = _bayesian(beta=10.0, min_belief=0.5).update(np.zeros(2), delta)
    assert with_j.chosen == 1 and without.chosen == 0
    from study.robot.learners import exact_scores

    scores = exact_scores(jacobian, delta, RANGES)
    expected = 1.0 / (1.0 + math.exp(-10.0 * (scores[1] - scores[0])))
    assert with_j.scores[1] == pytest.approx(expected, rel=1e-12)


def test_bayesian_full_expectation_when_every_feature_counts():
    # min_belief tiny: the update is the belief-weighted Eq. 10 step of every feature.
    learner = _bayesian(beta=10.0, min_belief=1e-9)
    delta = np.array([0.03, -0.05])
    update = learner.update(np.zeros(2), delta, time=0.0)
    b = update.scores
    np.testing.assert_allclose(update.theta_after, -2.0 * b * delta, rtol=1e-12)
    assert update.chosen is None  # both moved


def test_a_push_back_in_time_starts_a_new_correction():
    learner = _bayesian()
    learner.update(np.zeros(2), np.array([0.0, -0.05]), time=5.0)
    again = learner.update(np.zeros(2), np.array([0.03, -0.05]), time=0.5)
    fresh = _bayesian().update(np.zeros(2), np.array([0.03, -0.05]), time=0.5)
    np.testing.assert_allclose(again.scores, fresh.scores, rtol=1e-12)


def test_each_learner_from_make_learner_is_fresh():
    config = _config()
    a, b = make_learner("bayesian", config), make_learner("bayesian", config)
    a.update(np.zeros(2), np.array([0.0, -0.05]), time=0.0)
    assert b.belief is None and a.belief is not None


def test_correction_boundaries():
    assert starts_new_correction(None, 0.0, 0.6)
    assert not starts_new_correction(1.0, 1.6, 0.6)
    assert starts_new_correction(1.0, 1.61, 0.6)
    assert starts_new_correction(1.0, 0.9, 0.6)


def test_credible_weights():
    np.testing.assert_allclose(credible_weights(np.array([0.2, 0.8]), 2 / 3), [0.0, 1.0])
    np.testing.assert_allclose(credible_weights(np.array([0.4, 0.6]), 2 / 3), [0.0, 0.0])
    np.testing.assert_allclose(credible_weights(np.array([0.1, 0.3, 0.6]), 0.25),
                               [0.0, 1 / 3, 2 / 3])


def test_ranges_are_required():
    config = LearnerConfig.uniform(("cup", "table"), step_size=2.0)
    for strategy in ("bayesian", "filtered", "confidence"):
        with pytest.raises(ValueError, match="ranges"):
            make_learner(strategy, config)


def test_filtered_by_hand():
    learner = make_learner("filtered", _config(filtered=FilterParameters(time_constant=0.5)))
    first = learner.update(np.zeros(2), np.array([0.03, -0.05]), time=0.0)
    s1 = np.array([0.03, 0.05]) / RANGES
    np.testing.assert_allclose(first.scores, s1)
    assert first.chosen == 1
    # Cup changed most now (0.08 / 1.876 > 0.01 / 0.692), but the filter, 0.1 s later with
    # gain 1 - exp(-0.2), still says table: one-at-a-time would switch, this does not.
    delta = np.array([0.08, -0.01])
    second = learner.update(first.theta_after, delta, time=0.1)
    gain = 1.0 - math.exp(-0.1 / 0.5)
    expected = s1 + gain * (np.abs(delta) / RANGES - s1)
    np.testing.assert_allclose(second.scores, expected, rtol=1e-12)
    assert second.chosen == 1
    np.testing.assert_allclose(second.theta_after, [0.0, 0.1 + 0.02])
    oat = make_learner("one_at_a_time", _config()).update(first.theta_after, delta)
    assert oat.chosen == 0


def test_filtered_agreement_by_hand():
    """The pushes of ``test_filtered_by_hand``: where the filter (table) and the push
    (cup) disagree, nothing is learned; a third push that agrees updates as Eq. 10."""
    config = _config(filtered=FilterParameters(time_constant=0.5))
    learner = make_learner("filtered_agreement", config)
    first = learner.update(np.zeros(2), np.array([0.03, -0.05]), time=0.0)
    assert first.chosen == 1
    np.testing.assert_allclose(first.theta_after, [0.0, 0.1])
    delta = np.array([0.08, -0.01])
    second = learner.update(first.theta_after, delta, time=0.1)
    s1 = np.array([0.03, 0.05]) / RANGES
    gain = 1.0 - math.exp(-0.1 / 0.5)
    np.testing.assert_allclose(second.scores, s1 + gain * (np.abs(delta) / RANGES - s1),
                               rtol=1e-12)  # the filter still moves
    assert second.chosen is None
    np.testing.assert_array_equal(second.theta_after, first.theta_after)
    third = learner.update(second.theta_after, np.array([0.0, -0.02]), time=0.2)
    assert third.chosen == 1
    np.testing.assert_allclose(third.theta_after, [0.0, 0.1 + 0.04])


@settings(max_examples=150, deadline=None)
@given(pushes=st.lists(st.tuples(arrays(float, 2, elements=st.floats(-2, 2, allow_nan=False)),
                                 st.floats(0.0, 1.0)), min_size=1, max_size=10),
       tau=st.floats(0.05, 5.0))
def test_filtered_agreement_makes_only_one_at_a_time_s_updates(pushes, tau):
    """On any pushes, each update is either exactly one-at-a-time's update of that push from
    the same weights (feature and step) or none; and it is filtered's whenever the push's
    own choice is filtered's choice."""
    config = _config(filtered=FilterParameters(time_constant=tau))
    agreeing = make_learner("filtered_agreement", config)
    filtered = make_learner("filtered", config)
    oat = make_learner("one_at_a_time", config)
    theta, time = np.array([0.2, -0.3]), 0.0
    for delta, dt in pushes:
        time += dt
        mine = agreeing.update(theta, delta, time=time)
        theirs = oat.update(theta, delta, time=time)
        other = filtered.update(theta, delta, time=time)
        np.testing.assert_array_equal(mine.scores, other.scores)
        if mine.chosen is None:
            np.testing.assert_array_equal(mine.theta_after, theta)
        else:
            assert mine.chosen == theirs.chosen == other.chosen
            np.testing.assert_array_equal(mine.theta_after, theirs.theta_after)
        if theirs.chosen is not None and theirs.chosen == other.chosen:
            assert mine.chosen == other.chosen
        theta = mine.theta_after


def test_filter_forgets_after_a_long_gap():
    old = np.array([1.0, 0.0])
    new = np.array([0.0, 1.0])
    np.testing.assert_allclose(filter_scores(old, new, 100.0, 0.3), new, atol=1e-12)
    np.testing.assert_allclose(filter_scores(old, new, 0.0, 0.3), old)
    np.testing.assert_allclose(filter_scores(None, new, 0.0, 0.3), new)


weights = arrays(float, 3, elements=st.floats(-1, 1, allow_nan=False))
differences = arrays(float, 3, elements=st.floats(-2, 2, allow_nan=False))


@settings(max_examples=150, deadline=None)
@given(pushes=st.lists(st.tuples(differences, st.floats(0.0, 1.0)), min_size=1, max_size=8),
       theta=weights, frozen=st.lists(st.booleans(), min_size=3, max_size=3),
       min_belief=st.floats(0.51, 1.0), beta=st.floats(0.1, 100.0))
def test_bayesian_properties(pushes, theta, frozen, min_belief, beta):
    if all(frozen):
        frozen[0] = False
    config = LearnerConfig(
        feature_names=("a", "b", "c"), step_sizes=np.full(3, 2.0), lower=-np.ones(3),
        upper=np.ones(3), learnable=~np.array(frozen), ranges=np.array([1.0, 2.0, 0.5]),
        bayesian=BayesianParameters(rationality=beta, min_belief=min_belief))
    learner = make_learner("bayesian", config)
    time = 0.0
    for delta, dt in pushes:
        time += dt
        update = learner.update(theta, delta, time=time)
        assert update.scores.sum() == pytest.approx(1.0)
        assert np.all(update.scores[frozen] == 0.0)
        np.testing.assert_array_equal(update.theta_after[frozen], theta[frozen])
        moved = np.flatnonzero(update.theta_after != theta)
        assert len(moved) <= 1  # min_belief > 1/2: at most one weight per push
        for i in moved:
            assert update.scores[i] >= min_belief
            assert update.theta_after[i] == pytest.approx(np.clip(theta[i] - 2 * delta[i], -1, 1))
        theta = update.theta_after


def test_direction_normaliser_matches_the_closed_form_in_two_dimensions():
    # int_0^(2 pi) exp(k |cos phi|) dphi = 2 pi (I0(k) + L0(k)); differences remove constants
    kappas = np.array([0.01, 0.5, 3.0, 20.0, 80.0])
    ours = _log_direction_normaliser(kappas, 2)
    closed = np.log(scipy.special.i0(kappas) + scipy.special.modstruve(0, kappas))
    np.testing.assert_allclose(ours - ours[0], closed - closed[0], rtol=1e-10, atol=1e-10)


def test_rationality_fit_recovers_the_true_value():
    rng = np.random.default_rng(3)
    beta, n = 40.0, 4000
    sizes = rng.uniform(0.02, 0.2, size=n)
    # rejection sampling of phi from exp(beta r |cos phi|) on the circle
    phis = np.empty(n)
    for k, r in enumerate(sizes):
        while True:
            phi = rng.uniform(0, 2 * np.pi)
            if rng.uniform() < math.exp(beta * r * (abs(math.cos(phi)) - 1)):
                phis[k] = phi
                break
    changes = np.column_stack([sizes * np.cos(phis), sizes * np.sin(phis)])
    fitted = fit_rationality(changes, np.zeros(n, dtype=int))
    assert fitted == pytest.approx(beta, rel=0.1)


def test_time_constant_fit_recovers_the_optimal_smoother():
    # A local level (random walk + noise) is predicted best by exponential smoothing with
    # the steady-state Kalman gain K = (-q + sqrt(q^2 + 4 q)) / 2, q = var(walk) / var(noise).
    rng = np.random.default_rng(5)
    q, dt = 0.1, 0.1
    times, scores = [], []
    for _ in range(20):
        level = np.cumsum(rng.normal(0.0, math.sqrt(q), size=400))
        scores.append((level + rng.normal(0.0, 1.0, size=400))[:, None])
        times.append(np.arange(400) * dt)
    gain = (-q + math.sqrt(q * q + 4 * q)) / 2
    expected = -dt / math.log(1 - gain)
    assert fit_time_constant(times, scores) == pytest.approx(expected, rel=0.1)


def test_prediction_error_by_hand_with_and_without_corrections():
    # scores 1, 0, 1, 0 at 0, 0.1, 1.0, 1.1 s; tau = 0.1 s; a new correction after 0.5 s
    times, scores = [np.array([0.0, 0.1, 1.0, 1.1])], [np.array([[1.0], [0.0], [1.0], [0.0]])]
    after_first = math.exp(-1.0)  # 1 + (1 - e^-1) (0 - 1)
    before_last = after_first + (1 - math.exp(-9.0)) * (1 - after_first)
    total, count = prediction_error(times, scores, 0.1)
    assert count == 3
    assert total == pytest.approx(1 + (1 - after_first) ** 2 + before_last**2, rel=1e-12)
    total, count = prediction_error(times, scores, 0.1, correction_gap=0.5)
    assert (count, total) == (2, pytest.approx(1 + before_last**2, rel=1e-12))
    # restarted at the new correction, the filter holds that correction's first score, 1
    total, count = prediction_error(times, scores, 0.1, correction_gap=0.5, restart=True)
    assert (count, total) == (2, pytest.approx(2.0, rel=1e-12))


def test_a_filter_restarted_at_each_correction_fits_as_the_corrections_apart():
    rng = np.random.default_rng(11)
    times, scores, pieces_t, pieces_s = [], [], [], []
    for _ in range(6):
        bursts = [start + 0.1 * np.arange(rng.integers(3, 9)) for start in (0.0, 3.0, 7.0)]
        level = [rng.normal(0.0, 1.0, size=(b.size, 2)) + rng.normal(0.0, 2.0, size=2)
                 for b in bursts]
        times.append(np.concatenate(bursts))
        scores.append(np.vstack(level))
        pieces_t += bursts
        pieces_s += level
    together = fit_time_constant(times, scores, correction_gap=0.6, restart=True)
    assert together == pytest.approx(fit_time_constant(pieces_t, pieces_s), rel=1e-6)
    # carried over (a slow filter remembers the earlier corrections), the same pushes are
    # predicted, from other filter states
    carried = prediction_error(times, scores, 5.0, correction_gap=0.6)
    restarted = prediction_error(times, scores, 5.0, correction_gap=0.6, restart=True)
    assert carried[1] == restarted[1] == sum(t.size - 3 for t in times)
    assert carried[0] != pytest.approx(restarted[0], rel=1e-3)
