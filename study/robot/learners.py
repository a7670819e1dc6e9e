"""Weight updates from one observed feature difference (paper Eq. 7-10, and beyond).

One ``Learner`` protocol; the paper's three strategies live here, the ones beyond the paper
in ``study.robot.intent_learners`` (Bayesian intended feature, low-pass filtered) and
``study.robot.relevance_learner`` (Bobu et al.'s confidence). Each step returns a
``WeightUpdate`` record. The caller supplies delta_phi = Phi(xi_c) - Phi(xi) (the corrected
minus the current trajectory's learned features), the push's time and, for the principled
strategy, the feature Jacobian. ``study.robot.learner_factory.make_learner`` gives a fresh
learner per trial: the strategies beyond the paper keep state from push to push.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from study.robot.learner_parameters import (
    BayesianParameters,
    ConfidenceParameters,
    FilterParameters,
)
from study.robot.types import WeightUpdate

PAPER_STRATEGIES = ("all_at_once", "one_at_a_time", "one_at_a_time_exact")
# Beyond the paper: its Section 5.1 (Bayesian inference on the intended feature, low-pass
# filtering, also updating only when a push agrees with the filter) and its group's
# follow-up (Bobu et al., CoRL 2018).
NEW_STRATEGIES = ("bayesian", "filtered", "filtered_agreement", "confidence")
STRATEGIES = PAPER_STRATEGIES + NEW_STRATEGIES


def _vector(value: object, name: str, size: int, dtype: type = float) -> np.ndarray:
    array = np.array(value, dtype=dtype)  # a private, read-only copy
    if array.shape != (size,):
        raise ValueError(f"LearnerConfig.{name} must have shape ({size},), got {array.shape}")
    if dtype is float and not np.all(np.isfinite(array)):
        raise ValueError(f"LearnerConfig.{name} contains non-finite values: {array}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)  # arrays: compare by identity
class LearnerConfig:
    """What every strategy needs; all arrays are (F,) in ``feature_names`` order.

    step_sizes: alpha_i > 0 of Eq. 7 / 10 (the study: 2.0). lower, upper: clipping bounds
    of the learned weights (the study: [-1, 1]). learnable: False for features whose weight
    is never changed. ranges: > 0, each feature's largest attainable difference over optimal
    trajectories (paper footnote 2, see ``study.robot.calibration``); required by the
    one-at-a-time strategies' normalisation (and the ones beyond the paper), optional for
    the exact one. bayesian, filtered, confidence: the parameters of those strategies
    (``study.robot.learner_parameters``), unused by the others.
    """

    feature_names: tuple[str, ...]
    step_sizes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    learnable: np.ndarray
    ranges: np.ndarray | None = None
    bayesian: BayesianParameters = field(default_factory=BayesianParameters)
    filtered: FilterParameters = field(default_factory=FilterParameters)
    confidence: ConfidenceParameters = field(default_factory=ConfidenceParameters)

    def __post_init__(self) -> None:
        names = tuple(self.feature_names)
        if not names or len(set(names)) != len(names):
            raise ValueError(f"LearnerConfig.feature_names must be unique and non-empty: {names}")
        size = len(names)
        object.__setattr__(self, "feature_names", names)
        for name in ("step_sizes", "lower", "upper"):
            object.__setattr__(self, name, _vector(getattr(self, name), name, size))
        learnable = np.array(self.learnable)
        if learnable.dtype != bool:
            raise ValueError(f"LearnerConfig.learnable must be booleans, got {learnable.dtype}")
        object.__setattr__(self, "learnable", _vector(learnable, "learnable", size, bool))
        if np.any(self.step_sizes <= 0):
            raise ValueError(f"LearnerConfig.step_sizes must be > 0, got {self.step_sizes}")
        if np.any(self.lower > self.upper):
            raise ValueError(
                f"LearnerConfig.lower {self.lower} exceeds upper {self.upper} somewhere"
            )
        if self.ranges is not None:
            ranges = _vector(self.ranges, "ranges", size)
            if np.any(ranges <= 0):
                raise ValueError(f"LearnerConfig.ranges must be > 0, got {ranges}")
            object.__setattr__(self, "ranges", ranges)

    @property
    def n_features(self) -> int:
        return len(self.feature_names)

    @classmethod
    def uniform(
        cls,
        feature_names: tuple[str, ...],
        *,
        step_size: float,
        bound: float = 1.0,
        ranges: np.ndarray | None = None,
        frozen: tuple[str, ...] = (),
        **parameters: object,
    ) -> LearnerConfig:
        """One alpha (``step_size``) for all features, weights clipped to [-bound, bound];
        ``parameters``: bayesian=, filtered=, confidence= records."""
        unknown = set(frozen) - set(feature_names)
        if unknown:
            raise ValueError(f"frozen features {sorted(unknown)} not in {feature_names}")
        size = len(feature_names)
        return cls(
            feature_names=tuple(feature_names),
            step_sizes=np.full(size, step_size),
            lower=np.full(size, -bound),
            upper=np.full(size, bound),
            learnable=np.array([name not in frozen for name in feature_names]),
            ranges=ranges,
            **parameters,
        )


class Learner(Protocol):
    """One learning step: theta (F,) and delta_phi (F,) in, a ``WeightUpdate`` out.

    ``jacobian`` returns J (F, F) with J[:, i] = d Phi(xi*(theta)) / d theta_i (Eq. 8); it is
    called only by strategies that need it, so callers can pass an expensive closure.
    """

    strategy: str

    def update(
        self,
        theta: np.ndarray,
        delta_phi: np.ndarray,
        *,
        time: float = 0.0,
        jacobian: Callable[[], np.ndarray] | None = None,
    ) -> WeightUpdate: ...


def _checked(config: LearnerConfig, theta: np.ndarray, delta_phi: np.ndarray):
    theta = np.asarray(theta, dtype=float)
    delta_phi = np.asarray(delta_phi, dtype=float)
    size = config.n_features
    for name, value in (("theta", theta), ("delta_phi", delta_phi)):
        if value.shape != (size,):
            raise ValueError(f"{name} must have shape ({size},), got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} contains non-finite values: {value}")
    return theta, delta_phi


def _step(config: LearnerConfig, theta: np.ndarray, change: np.ndarray) -> np.ndarray:
    """theta - alpha * change, clipped to the bounds; frozen weights are left exactly as is."""
    stepped = np.clip(theta - config.step_sizes * change, config.lower, config.upper)
    return np.where(config.learnable, stepped, theta)


@dataclass(frozen=True)
class AllAtOnce:
    """Eq. 7: theta_i <- theta_i - alpha_i (Phi_i(xi_c) - Phi_i(xi)) for every learnable i."""

    config: LearnerConfig
    strategy: str = "all_at_once"

    def update(self, theta, delta_phi, *, time=0.0, jacobian=None) -> WeightUpdate:
        theta, delta_phi = _checked(self.config, theta, delta_phi)
        return WeightUpdate(
            time=time,
            strategy=self.strategy,
            theta_before=theta,
            theta_after=_step(self.config, theta, delta_phi),
            delta_phi=delta_phi,
        )


def best_learnable(scores: np.ndarray, learnable: np.ndarray) -> int:
    """The index Eq. 9 chooses from ``scores``: the largest among learnable features (the
    first on a tie, as ``np.argmax``)."""
    return int(np.argmax(np.where(learnable, scores, -np.inf)))


def _one_feature_update(
    config: LearnerConfig,
    strategy: str,
    theta: np.ndarray,
    delta_phi: np.ndarray,
    scores: np.ndarray,
    time: float,
) -> WeightUpdate:
    """Eq. 10: update only the best-scoring learnable feature with its own, un-normalised
    difference. Frozen features are never chosen; when no learnable feature scores above
    zero (nothing changed) no feature is chosen and theta stays."""
    chosen = best_learnable(scores, config.learnable)
    if not (config.learnable[chosen] and scores[chosen] > 0):
        return WeightUpdate(time, strategy, theta, theta, delta_phi, None, scores)
    # Only the chosen entry is stepped and clipped, so no other weight can move (not even
    # one that started outside the bounds).
    after = np.array(theta)
    after[chosen] = np.clip(
        theta[chosen] - config.step_sizes[chosen] * delta_phi[chosen],
        config.lower[chosen],
        config.upper[chosen],
    )
    return WeightUpdate(time, strategy, theta, after, delta_phi, chosen, scores)


@dataclass(frozen=True)
class OneAtATime:
    """Eq. 9-10 with J(theta_i) ~ e_i: the feature whose difference, divided by its range
    (footnote 2), is largest in absolute value is the only one updated."""

    config: LearnerConfig
    strategy: str = "one_at_a_time"

    def __post_init__(self) -> None:
        if self.config.ranges is None:
            raise ValueError(
                "one_at_a_time needs LearnerConfig.ranges (footnote 2 normalisation); "
                "compute them with study.robot.calibration.calibrate_ranges"
            )

    def update(self, theta, delta_phi, *, time=0.0, jacobian=None) -> WeightUpdate:
        theta, delta_phi = _checked(self.config, theta, delta_phi)
        scores = np.abs(delta_phi) / self.config.ranges
        return _one_feature_update(self.config, self.strategy, theta, delta_phi, scores, time)


def exact_scores(
    jacobian: np.ndarray, delta_phi: np.ndarray, ranges: np.ndarray | None = None
) -> np.ndarray:
    """Eq. 9 scores |J_i . dPhi| / ||J_i|| in range-normalised feature units, (F,).

    jacobian: (F, F), column i = d Phi / d theta_i; delta_phi: (F,); ranges: (F,) or None
    (no normalisation).

    Why the absolute value: Eq. 8 models a correction meant to change weight i as noisy
    along J_i. In cost form J_ii < 0 (raising theta_i lowers Phi_i), so a push that wants
    theta_i *raised* gives J_i . dPhi > 0, but one that wants it *lowered* (undoing an
    earlier update) gives dPhi ~ -J_i and a negative dot product; a signed argmax would
    then pick some other feature. The human may push the weight either way, so the
    likelihood is maximised over the sign too: P(dPhi | i) = max_s exp(s J_i . dPhi).
    Why the normalisation: Eq. 8 compares directions, so each column is scaled to unit
    length (after dividing feature i by its range, as footnote 2 does for Eq. 10). With a
    diagonal J this reduces exactly to Eq. 10's |dPhi_i| / range_i, the paper's heuristic.
    A feature insensitive to its own weight (zero column) scores 0.
    """
    jacobian = np.asarray(jacobian, dtype=float)
    size = delta_phi.shape[0]
    if jacobian.shape != (size, size):
        raise ValueError(f"jacobian must have shape ({size}, {size}), got {jacobian.shape}")
    if not np.all(np.isfinite(jacobian)):
        raise ValueError("jacobian contains non-finite values")
    scale = np.ones(size) if ranges is None else np.asarray(ranges, dtype=float)
    normalised_j = jacobian / scale[:, None]  # d(Phi / range) / d theta, column per weight
    normalised_phi = delta_phi / scale
    norms = np.linalg.norm(normalised_j, axis=0)
    dots = np.abs(normalised_j.T @ normalised_phi)
    return np.divide(dots, norms, out=np.zeros(size), where=norms > 0)


@dataclass(frozen=True)
class OneAtATimeExact:
    """Eq. 8-9 with the true J(theta_i) = d Phi(xi*(theta)) / d theta_i, then Eq. 10's
    update projected onto the chosen feature. J comes from the ``jacobian`` callable (the
    planner's implicit differentiation, or F + 1 re-plans)."""

    config: LearnerConfig
    strategy: str = "one_at_a_time_exact"

    def update(self, theta, delta_phi, *, time=0.0, jacobian=None) -> WeightUpdate:
        theta, delta_phi = _checked(self.config, theta, delta_phi)
        if jacobian is None:
            raise ValueError("one_at_a_time_exact needs the jacobian callable (Eq. 8)")
        scores = exact_scores(jacobian(), delta_phi, self.config.ranges)
        return _one_feature_update(self.config, self.strategy, theta, delta_phi, scores, time)
