"""Feature ranges for the footnote-2 normalisation, over the Planner protocol."""

from dataclasses import dataclass

import numpy as np
import pytest

from study.robot.calibration import calibrate_ranges, product_grid
from study.robot.types import Plan, Trajectory


@dataclass
class LinearPlanner:
    """A planner whose optimal features are Phi = M theta + c (a real QP has this form
    while no bound is active), recording how it was called."""

    matrix: np.ndarray
    offset: np.ndarray
    converged: bool = True
    feature_names: tuple[str, ...] = ("cup", "table")

    def __post_init__(self):
        self.warm_starts = []

    def plan(self, theta, *, warm_start=None):
        self.warm_starts.append(warm_start)
        trajectory = Trajectory(np.zeros((2, 1)) + theta.sum(), np.array([0.0, 1.0]))
        features = self.matrix @ theta + self.offset
        return Plan(theta, trajectory, features, 0.0, self.converged, 1)

    def feature_jacobian(self, plan):
        return self.matrix


def test_product_grid_is_the_study_grid():
    grid = product_grid(2)
    assert grid.shape == (25, 2)
    assert {tuple(row) for row in grid} == {
        (a, b) for a in (-1, -0.5, 0, 0.5, 1) for b in (-1, -0.5, 0, 0.5, 1)
    }


def test_ranges_by_hand():
    planner = LinearPlanner(np.array([[-2.0, 0.5], [0.0, -1.0]]), np.array([3.0, 1.0]))
    ranges = calibrate_ranges(planner, weight_grid=product_grid(2))
    # cup = -2 a + 0.5 b + 3 over [-1, 1]^2 spans 2 * (2 + 0.5); table = -b + 1 spans 2.
    np.testing.assert_allclose(ranges, [5.0, 2.0])
    assert planner.warm_starts[0] is None and all(w is not None for w in planner.warm_starts[1:])


def test_flat_feature_cannot_be_normalised():
    planner = LinearPlanner(np.array([[-1.0, 0.0], [0.0, 0.0]]), np.zeros(2))
    with pytest.raises(ValueError, match="table"):
        calibrate_ranges(planner, weight_grid=product_grid(2))


def test_unconverged_plans_are_refused():
    planner = LinearPlanner(-np.eye(2), np.zeros(2), converged=False)
    with pytest.raises(ValueError, match="converge"):
        calibrate_ranges(planner, weight_grid=product_grid(2))


@pytest.mark.parametrize("grid", [np.zeros((4, 3)), np.zeros((1, 2)), np.zeros(2)])
def test_bad_grid_is_rejected(grid):
    with pytest.raises(ValueError, match="weight_grid"):
        calibrate_ranges(LinearPlanner(-np.eye(2), np.zeros(2)), weight_grid=grid)


def test_product_grid_takes_any_sequence_of_values():
    np.testing.assert_array_equal(
        product_grid(2, values=np.array([0.0, 1.0])), [[0, 0], [0, 1], [1, 0], [1, 1]]
    )
    with pytest.raises(ValueError, match="one value"):
        product_grid(2, values=())
