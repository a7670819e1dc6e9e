"""Simulated people of the paper's Section 3: an optimal and a noisy corrector.

Both push the robot towards their own desired configuration xi_H*(t) when it is further
than ``margin`` from it; the noisy one errs, systematically towards their own body (-x).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class PlanarHuman(Protocol):
    """Decides the correction delta_q (2,) at one step, or None (no interaction)."""

    margin: float

    def correction(
        self, position: np.ndarray, desired: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray | None: ...


def _intended(margin: float, position: np.ndarray, desired: np.ndarray) -> np.ndarray | None:
    intended = np.asarray(desired, dtype=float) - np.asarray(position, dtype=float)
    return intended if np.linalg.norm(intended) > margin else None


def _check_non_negative(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{owner}.{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class OptimalHuman:
    """Moves the robot exactly onto xi_H*(t) whenever it is more than ``margin`` away."""

    margin: float = 0.3

    def __post_init__(self) -> None:
        _check_non_negative("OptimalHuman", margin=self.margin)

    def correction(self, position, desired, rng) -> np.ndarray | None:
        return _intended(self.margin, position, desired)


@dataclass(frozen=True)
class NoisyHuman:
    """Gaussian around the optimal action with a bias in x towards the body.

    With intended action d = xi_H*(t) - q (only when ||d|| > margin):
    delta_q ~ N(d + (-bias * ||d||, 0), (noise * ||d||)^2 I). Bias and noise scale with the
    size of the correction (signal-dependent, as in human motor noise): the harder the
    person pulls the robot down to the table, the more they also pull it towards
    themselves, which is the paper's "accidentally pulls the robot closer to their body
    when attempting to significantly correct the vertical table feature".
    """

    margin: float = 0.3
    noise: float = 0.15
    bias: float = 0.5

    def __post_init__(self) -> None:
        _check_non_negative("NoisyHuman", margin=self.margin, noise=self.noise, bias=self.bias)

    def correction(self, position, desired, rng) -> np.ndarray | None:
        intended = _intended(self.margin, position, desired)
        if intended is None:
            return None
        size = float(np.linalg.norm(intended))
        mean = intended + np.array([-self.bias * size, 0.0])
        return mean + rng.normal(0.0, self.noise * size, size=2)
