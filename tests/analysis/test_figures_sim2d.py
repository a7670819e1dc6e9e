"""The planar simulation's Fig. 2 / 3 functions: given Axes are used, shapes are checked,
ellipses contain the stated share of points."""

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from analysis.figures.sim2d import confidence_ellipse, plot_positions, plot_weights


def test_plot_functions_draw_on_the_given_axes():
    rng = np.random.default_rng(0)
    positions = {"all_at_once": rng.normal(size=(20, 11, 2)) + 3}
    thetas = {"all_at_once": rng.normal(size=(20, 11, 2)),
              "one_at_a_time": np.zeros((20, 11, 2))}
    ax = Figure().add_subplot()
    assert plot_positions(positions, np.ones((11, 2)), ax=ax) is ax
    assert sum(isinstance(p, Ellipse) for p in ax.patches) == 11  # one ellipse per step
    ax2 = Figure().add_subplot()
    assert plot_weights(thetas, feature_names=("table", "human"),
                        theta_star=np.array([0.5, 0.0]), ax=ax2) is ax2


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="positions"):
        plot_positions({"all_at_once": np.zeros((3, 11))}, np.zeros((11, 2)))


def test_ellipse_covers_about_95_percent_of_a_gaussian():
    rng = np.random.default_rng(1)
    points = rng.multivariate_normal([1.0, 2.0], [[2.0, 1.2], [1.2, 1.0]], size=20000)
    ellipse = confidence_ellipse(points)
    # The ellipse's outline in data coordinates.
    path = ellipse.get_path().transformed(ellipse.get_patch_transform())
    share = path.contains_points(points).mean()
    assert share == pytest.approx(0.95, abs=0.01)
    assert confidence_ellipse(np.ones((10, 2))) is None
