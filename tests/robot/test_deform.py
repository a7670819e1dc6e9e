"""Correction propagation (Eq. 3): the study's H, the window convention, the end rule."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from study.robot.deform import deform, propagation_vector
from study.robot.types import Trajectory


def _line(n: int, dof: int) -> Trajectory:
    waypoints = np.linspace(0.0, 1.0, n)[:, None] * np.arange(1, dof + 1)[None, :]
    return Trajectory(waypoints, np.arange(n, dtype=float))


def test_propagation_vector_matches_the_study():
    np.testing.assert_allclose(
        propagation_vector(5), [1.003, 1.338, 1.204, 0.803, 0.334], atol=6e-4
    )


@pytest.mark.parametrize("n", [1, 2, 5, 9])
def test_propagation_vector_solves_r_h_proportional_to_e1(n):
    # R = A^T A with A the (n + 2) x n (1, -2, 1) stencil matrix, built here independently.
    a = np.zeros((n + 2, n))
    for j in range(n):
        a[j, j], a[j + 1, j], a[j + 2, j] = 1.0, -2.0, 1.0
    h = propagation_vector(n)
    r_h = a.T @ a @ h
    assert np.linalg.norm(h) == pytest.approx(np.sqrt(n))
    assert r_h[0] > 0
    np.testing.assert_allclose(r_h[1:], 0.0, atol=1e-12)


def test_propagation_vector_is_cached_and_read_only():
    assert propagation_vector(5) is propagation_vector(5)
    with pytest.raises(ValueError):
        propagation_vector(5)[0] = 2.0


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_bad_window_is_rejected(bad):
    with pytest.raises(ValueError, match="window"):
        propagation_vector(bad)


def test_deform_shifts_the_next_window_waypoints_only():
    trajectory = _line(12, 2)
    delta = np.array([0.5, -1.0])
    corrected = deform(trajectory, 3, delta, window=5)
    shift = corrected.waypoints - trajectory.waypoints
    np.testing.assert_array_equal(shift[:4], 0.0)  # up to and including the current one
    np.testing.assert_allclose(shift[4:9], propagation_vector(5)[:, None] * delta[None, :])
    np.testing.assert_array_equal(shift[9:], 0.0)
    np.testing.assert_array_equal(corrected.times, trajectory.times)


def test_deform_returns_none_when_the_window_runs_past_the_end():
    trajectory = _line(11, 2)  # last index 10
    assert deform(trajectory, 5, np.ones(2), window=5) is not None  # touches index 10
    assert deform(trajectory, 6, np.ones(2), window=5) is None
    assert deform(trajectory, 10, np.ones(2), window=5) is None
    assert deform(trajectory, 8, np.ones(2), window=2) is not None


def test_deform_rejects_bad_input():
    trajectory = _line(11, 2)
    with pytest.raises(ValueError, match="delta_q"):
        deform(trajectory, 1, np.ones(3))
    with pytest.raises(ValueError, match="non-finite"):
        deform(trajectory, 1, np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="index"):
        deform(trajectory, 11, np.ones(2))
    with pytest.raises(ValueError, match="index"):
        deform(trajectory, -1, np.ones(2))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(8, 30),
    dof=st.integers(1, 7),
    window=st.integers(1, 7),
    data=st.data(),
)
def test_deform_is_linear_in_delta_q_and_local(n, dof, window, data):
    trajectory = _line(n, dof)
    index = data.draw(st.integers(0, n - 1))
    finite = st.floats(-10, 10, allow_nan=False)
    a = data.draw(arrays(float, dof, elements=finite))
    b = data.draw(arrays(float, dof, elements=finite))
    da, db, dab = (deform(trajectory, index, d, window=window) for d in (a, b, a + b))
    if index + window > n - 1:
        assert da is None and db is None and dab is None
        return
    base = trajectory.waypoints
    # Linear (superposition) and zero outside the window.
    np.testing.assert_allclose(
        dab.waypoints - base, (da.waypoints - base) + (db.waypoints - base), atol=1e-9
    )
    outside = np.ones(n, dtype=bool)
    outside[index + 1 : index + 1 + window] = False
    np.testing.assert_array_equal(da.waypoints[outside], base[outside])
    # Summed over the window, each coordinate moves by sum(H) times its delta.
    np.testing.assert_allclose(
        (da.waypoints - base).sum(axis=0), propagation_vector(window).sum() * a, atol=1e-9
    )
