"""Simulated people of Section 3: when they push, and with what distribution."""

import numpy as np
import pytest

from study.planar.humans import NoisyHuman, OptimalHuman

RNG = np.random.default_rng(0)


def test_optimal_human_pushes_exactly_onto_the_desired_point_outside_the_margin():
    human = OptimalHuman(margin=0.3)
    assert human.correction(np.array([1.0, 1.0]), np.array([1.0, 1.29]), RNG) is None
    np.testing.assert_allclose(
        human.correction(np.array([1.0, 1.0]), np.array([1.2, 0.6]), RNG), [0.2, -0.4]
    )


def test_noisy_human_is_biased_towards_the_body_and_scaled_by_the_push():
    human = NoisyHuman(margin=0.3, noise=0.15, bias=0.5)
    rng = np.random.default_rng(7)
    position, desired = np.array([4.0, 4.0]), np.array([4.0, 2.0])  # pull down by 2
    samples = np.array([human.correction(position, desired, rng) for _ in range(20000)])
    # mean = (0, -2) + (-0.5 * 2, 0); std = 0.15 * 2 per axis, independent.
    np.testing.assert_allclose(samples.mean(axis=0), [-1.0, -2.0], atol=0.01)
    np.testing.assert_allclose(samples.std(axis=0), [0.3, 0.3], rtol=0.03)
    assert abs(np.corrcoef(samples.T)[0, 1]) < 0.03
    assert human.correction(position, position + 0.1, rng) is None


def test_noisy_human_is_reproducible_from_the_seed():
    human = NoisyHuman()
    draws = [
        human.correction(np.zeros(2), np.array([0.0, -1.0]), np.random.default_rng(3))
        for _ in range(2)
    ]
    np.testing.assert_array_equal(draws[0], draws[1])


@pytest.mark.parametrize("kwargs", [{"margin": -0.1}, {"noise": np.nan}, {"bias": -1.0}])
def test_bad_parameters_are_rejected(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        NoisyHuman(**kwargs)
