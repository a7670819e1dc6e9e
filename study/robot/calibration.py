"""Feature ranges for one-at-a-time's normalisation (paper footnote 2).

Each learned feature is divided by the largest difference it attains between optimal
trajectories planned offline over a grid of weights; works with any ``Planner``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from study.robot.types import Planner


def product_grid(
    n_features: int, *, values: Sequence[float] | np.ndarray = (-1.0, -0.5, 0.0, 0.5, 1.0)
) -> np.ndarray:
    """Every combination of ``values`` for ``n_features`` weights, (len(values)^F, F).

    The default is the study's 5 x 5 grid {-1, -0.5, 0, 0.5, 1}^2 for two features.
    """
    values = tuple(float(v) for v in np.asarray(values, dtype=float).ravel())  # any sequence
    if n_features < 1 or len(values) == 0:
        raise ValueError("a weight grid needs at least one feature and one value")
    return np.array(list(itertools.product(values, repeat=n_features)), dtype=float)


def calibrate_ranges(planner: Planner, *, weight_grid: np.ndarray) -> np.ndarray:
    """range_i = max_g Phi_i(xi*(theta_g)) - min_g Phi_i(xi*(theta_g)); (F,).

    planner: plans xi*(theta) and reports the learned features of it; weight_grid: (G, F)
    weight vectors in ``planner.feature_names`` order (e.g. ``product_grid(2)`` above). Plans
    are warm-started from the previous one. Raises ValueError if a feature does not vary
    over the grid (it could not be normalised) or a plan did not converge.
    """
    grid = np.asarray(weight_grid, dtype=float)
    n_features = len(planner.feature_names)
    if grid.ndim != 2 or grid.shape[1] != n_features or grid.shape[0] < 2:
        raise ValueError(
            f"weight_grid must have shape (G >= 2, {n_features}) for features "
            f"{planner.feature_names}, got {grid.shape}"
        )
    if not np.all(np.isfinite(grid)):
        raise ValueError("weight_grid contains non-finite values")
    features = np.empty_like(grid)
    previous = None
    for row, theta in enumerate(grid):
        plan = planner.plan(theta, warm_start=previous)
        if not plan.converged:
            raise ValueError(f"calibration plan for theta={theta} did not converge")
        features[row] = plan.features
        previous = plan.trajectory
    ranges = features.max(axis=0) - features.min(axis=0)
    flat = [name for name, r in zip(planner.feature_names, ranges, strict=True) if r <= 0]
    if flat:
        raise ValueError(f"features {flat} do not change over the weight grid; cannot normalise")
    return ranges
