"""Learners that infer which feature a push is meant for from more than the one push: a
Bayesian belief carried over the pushes of one correction, and one-at-a-time with
low-pass filtered feature scores, alone or updating only when the push agrees with them
(the two directions of the paper's Section 5.1).

Both keep state from push to push, so ``make_learner`` gives a fresh one per trial; a push
earlier than the previous one (a new trial or run) starts afresh as well. The pure steps
(belief update, credible weights, filter step, the parameter fits) are module functions
over explicit arguments; the classes only hold the state between pushes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from study.robot.learners import (
    LearnerConfig,
    _checked,
    _one_feature_update,
    best_learnable,
    exact_scores,
)
from study.robot.types import WeightUpdate


def _require_ranges(config: LearnerConfig, strategy: str) -> np.ndarray:
    if config.ranges is None:
        raise ValueError(f"{strategy} needs LearnerConfig.ranges (footnote 2 normalisation); "
                         "compute them with study.robot.calibration.calibrate_ranges")
    return config.ranges


def starts_new_correction(last_time: float | None, time: float, gap: float) -> bool:
    """True when a push at ``time`` (s) begins a new correction: there was no push before,
    the previous one was more than ``gap`` s earlier, or it was later (a new trial)."""
    return last_time is None or time < last_time or time - last_time > gap + 1e-9


def intent_scores(delta_phi: np.ndarray, ranges: np.ndarray,
                  jacobian: np.ndarray | None = None) -> np.ndarray:
    """|J_i . dPhi| / |J_i| per feature in range-normalised units, (F,): Eq. 9's scores
    (``study.robot.learners.exact_scores``) with the planner's J(theta_i) when given, and
    with the paper's approximation J(theta_i) ~ e_i, i.e. |dPhi_i| / range_i, otherwise."""
    if jacobian is None:
        return np.abs(np.asarray(delta_phi, dtype=float)) / ranges
    return exact_scores(jacobian, np.asarray(delta_phi, dtype=float), ranges)


def update_belief(log_belief: np.ndarray, scores: np.ndarray, rationality: float,
                  learnable: np.ndarray) -> np.ndarray:
    """Bayes' rule for one push: log b'(i) = log b(i) + log P(dPhi | i) - log Z, with the
    paper's observation model (Eq. 8) P(dPhi | i) ~ exp(beta J(theta_i) . dPhi) read on
    range-normalised features and unit J columns, for either sign of the push (the person
    may want weight i raised or lowered): log P(dPhi | i) = beta scores_i + const.

    log_belief: (F,) log of the belief before the push (-inf for features that cannot be
    meant); scores: (F,) ``intent_scores`` of the push; rationality: beta; learnable: (F,)
    bool, frozen features keep probability 0. Returns the normalised log belief (F,).
    """
    log_posterior = np.where(learnable, log_belief + rationality * np.asarray(scores),
                             -np.inf)
    return log_posterior - _logsumexp(log_posterior)


def uniform_log_belief(learnable: np.ndarray) -> np.ndarray:
    """The prior at the start of a correction: every learnable feature equally likely."""
    return np.where(learnable, -math.log(int(np.count_nonzero(learnable))), -np.inf)


def credible_weights(belief: np.ndarray, min_belief: float) -> np.ndarray:
    """The belief restricted to the features it gives at least ``min_belief`` and
    renormalised over them, (F,); all zeros when no feature reaches it.

    With min_belief -> 0 these are the belief itself (the full expected update); at 1/2 at
    most one feature can take part (the most probable one, when it is more likely meant
    than not), so a feature the push is probably not about is never moved.
    """
    belief = np.asarray(belief, dtype=float)
    kept = np.where(belief >= min_belief, belief, 0.0)
    total = kept.sum()
    return kept / total if total > 0 else kept


def _logsumexp(values: np.ndarray) -> float:
    top = float(np.max(values))
    if not math.isfinite(top):
        return top
    return top + math.log(float(np.sum(np.exp(values - top))))


@dataclass(eq=False)
class BayesianIntent:
    """A belief over which feature the person's correction is meant for (paper Section 5.1:
    "Bayesian inference on the intended feature"), updated by Bayes' rule from each push and
    carried over the pushes of one correction; the weights move by the expected Eq. 10
    update under the credible part of the belief.

    One correction: consecutive pushes at most ``correction_gap`` s apart; at its first
    push the belief is uniform over the learnable features. For a push with
    dPhi = Phi(xi_c) - Phi(xi) and its Eq. 9 scores s_i = |J_i . d| / |J_i| in normalised
    units (d = dPhi / ranges, footnote 2; J(theta_i) from the ``jacobian`` callable when the
    caller gives one, as the trial loop and the 2-D world do, else J(theta_i) ~ e_i and
    s_i = |d_i|):
      b(i) <- b(i) P(dPhi | i) / Z,  P(dPhi | i) ~ exp(beta s_i)     (Eq. 8)
      w = b restricted to {i : b(i) >= min_belief}, renormalised     (``credible_weights``)
      theta_i <- clip(theta_i - alpha_i w_i dPhi_i)                  (Eq. 10 in expectation)
    Each intended feature i has the paper's intended change dPhi_i e_i (Eq. 10's
    projection), so sum_i w_i alpha_i dPhi_i e_i is its expectation under w. With a uniform
    prior the belief after pushes 1..n is b(i) ~ exp(beta sum_k s_k,i): the feature the
    correction so far is most about is the most probable, whatever beta. With min_belief
    1/2 a weight moves only when the push is more likely meant for it than not, by its full
    Eq. 10 step: Eq. 9's decision, made on the whole correction instead of the last push,
    so a noisy push inside a correction does not switch what is learned. (Above 1/2 the
    learner waits for evidence; a push meant for two features at once then never makes one
    of them likely enough.) A push at an earlier time than the previous one starts a new
    correction (a new trial or run).

    Recorded per update: scores = the belief after the push (F,), chosen = the one feature
    that moved (None if none or several).
    """

    config: LearnerConfig
    strategy: str = "bayesian"
    _log_belief: np.ndarray | None = field(default=None, init=False, repr=False)
    _last_time: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        _require_ranges(self.config, self.strategy)

    @property
    def belief(self) -> np.ndarray | None:
        """The current belief (F,), None before the first push."""
        return None if self._log_belief is None else np.exp(self._log_belief)

    def update(self, theta, delta_phi, *, time=0.0, jacobian=None) -> WeightUpdate:
        config = self.config
        theta, delta_phi = _checked(config, theta, delta_phi)
        parameters = config.bayesian
        if self._log_belief is None or starts_new_correction(self._last_time, time,
                                                             parameters.correction_gap):
            self._log_belief = uniform_log_belief(config.learnable)
        self._last_time = float(time)
        scores = intent_scores(delta_phi, config.ranges,
                               None if jacobian is None else jacobian())
        self._log_belief = update_belief(self._log_belief, scores, parameters.rationality,
                                         config.learnable)
        belief = np.exp(self._log_belief)
        weights = credible_weights(belief, parameters.min_belief)
        moved = (weights > 0) & config.learnable
        after = np.array(theta)
        after[moved] = np.clip(theta[moved] - config.step_sizes[moved] * weights[moved]
                               * delta_phi[moved], config.lower[moved], config.upper[moved])
        indices = np.flatnonzero(moved & (delta_phi != 0))
        chosen = int(indices[0]) if len(indices) == 1 else None
        return WeightUpdate(time, self.strategy, theta, after, delta_phi, chosen, belief)


def filter_scores(filtered: np.ndarray | None, scores: np.ndarray, dt: float,
                  time_constant: float) -> np.ndarray:
    """One step of the first-order low-pass filter, (F,): s_f <- s_f + (1 - exp(-dt/tau))
    (s - s_f); the first push (``filtered`` None) initialises it with its own scores.
    dt: s since the previous push (>= 0); a long gap forgets the past almost entirely."""
    scores = np.asarray(scores, dtype=float)
    if filtered is None:
        return scores.copy()
    gain = -math.expm1(-max(dt, 0.0) / time_constant)
    return filtered + gain * (scores - filtered)


@dataclass(eq=False)
class FilteredOneAtATime:
    """One-at-a-time (Eq. 9-10) whose choice of feature follows low-pass filtered scores, so
    that the chosen feature does not switch at the rate of the person's noise (paper
    Section 5.1: "low-pass filtering to prevent high frequency changes in which feature
    gets updated").

    Per push at time t: s = |dPhi| / ranges (Eq. 10's scores); s_f <- s_f + (1 -
    exp(-(t - t_prev) / tau)) (s - s_f) (``filter_scores``); the feature with the largest
    s_f is updated with its own, un-normalised difference, theta_i <- theta_i - alpha_i
    dPhi_i (Eq. 10). The filter starts from the first push's scores; a push earlier than
    the previous one starts it afresh. Recorded: scores = s_f, chosen = that feature.
    """

    config: LearnerConfig
    strategy: str = "filtered"
    _filtered: np.ndarray | None = field(default=None, init=False, repr=False)
    _last_time: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        _require_ranges(self.config, self.strategy)

    def update(self, theta, delta_phi, *, time=0.0, jacobian=None) -> WeightUpdate:
        theta, delta_phi = _checked(self.config, theta, delta_phi)
        if self._last_time is not None and time < self._last_time:
            self._filtered = None
        dt = 0.0 if self._last_time is None else time - self._last_time
        self._filtered = filter_scores(self._filtered,
                                       intent_scores(delta_phi, self.config.ranges), dt,
                                       self.config.filtered.time_constant)
        self._last_time = float(time)
        return _one_feature_update(self.config, self.strategy, theta, delta_phi,
                                   self._filtered.copy(), time)


@dataclass(eq=False)
class FilteredAgreement(FilteredOneAtATime):
    """``FilteredOneAtATime`` that updates only when the filtered scores and the push's own
    scores choose the same feature, and otherwise not at all.

    Per push: s = |dPhi| / ranges and s_f as in ``FilteredOneAtATime``; with
    i = argmax s_f and j = argmax s (learnable features only), theta_i <- clip(theta_i -
    alpha_i dPhi_i) (Eq. 10) when i = j, and theta stays when i != j or the push changes no
    learnable feature.

    Why: the filter keeps a noisy push from switching the chosen feature, but it also keeps
    the previous feature for a while after the person really switches, and hands it that
    push's change of it, which a push on one aspect of the arm makes in the wrong direction
    (the crosstalk of the paper's Fig. 1). Abstaining on disagreement drops both the noisy
    switch and the lagging one. Every update it makes is exactly one-at-a-time's update of
    the same push (same feature, same step), so on the same pushes its updates are a subset
    of one-at-a-time's: it can only leave out updates, never make one that one-at-a-time
    would not. The filter's time constant is ``[learner.filtered]``'s (no parameter of its
    own). Recorded: scores = s_f, chosen = the updated feature (None on disagreement).
    """

    strategy: str = "filtered_agreement"

    def update(self, theta, delta_phi, *, time=0.0, jacobian=None) -> WeightUpdate:
        update = super().update(theta, delta_phi, time=time, jacobian=jacobian)
        instant = intent_scores(update.delta_phi, self.config.ranges)
        own = best_learnable(instant, self.config.learnable)
        # A push that changes no learnable feature chooses none (as one-at-a-time's).
        if update.chosen is None or (update.chosen == own and instant[own] > 0):
            return update
        return WeightUpdate(update.time, update.strategy, update.theta_before,
                            update.theta_before, update.delta_phi, None, update.scores)


# ---------------------------------------------------------------------------- fitting
_PHI_NODES, _PHI_WEIGHTS = np.polynomial.legendre.leggauss(96)


def _log_direction_normaliser(kappa: np.ndarray, n_features: int) -> np.ndarray:
    """log of int over the unit sphere S^(F-1) of exp(kappa |u_i|) du, up to a constant
    that does not depend on kappa, for each kappa (N,) >= 0: with u_i = cos(phi) the
    integral is proportional to int_0^(pi/2) exp(kappa cos phi) sin(phi)^(F-2) dphi
    (Gauss-Legendre, 96 nodes; exact to 1e-12 for kappa up to several hundred)."""
    phi = (_PHI_NODES + 1.0) * math.pi / 4.0  # nodes on [0, pi/2]
    weights = _PHI_WEIGHTS * math.pi / 4.0
    kappa = np.asarray(kappa, dtype=float)[:, None]
    shape = np.sin(phi) ** (n_features - 2)
    integrand = np.exp(kappa * (np.cos(phi) - 1.0)) * shape * weights
    return kappa[:, 0] + np.log(integrand.sum(axis=1))


def fit_rationality(normalised_changes: np.ndarray, intended: np.ndarray, *,
                    bounds: tuple[float, float] = (1e-3, 1e4)) -> float:
    """Maximum likelihood beta of the observation model of ``update_belief`` (with J ~ e_i)
    from pushes whose intended feature is known.

    normalised_changes: (N, F) dPhi / ranges of N pushes (rows of zeros are left out);
    intended: (N,) index of the feature each push was meant for. The model is read as a
    density over the push's direction u = d / |d| at its observed size |d|:
    P(u | i, |d|) = exp(beta |d| |u_i|) / Z_F(beta |d|), so
    log L(beta) = sum_n beta |d_n| |u_n,i_n| - log Z_F(beta |d_n|), maximised over beta in
    ``bounds`` (bounded Brent on log beta).
    """
    changes = np.asarray(normalised_changes, dtype=float)
    intended = np.asarray(intended, dtype=int)
    if changes.ndim != 2 or intended.shape != (changes.shape[0],):
        raise ValueError(f"changes must be (N, F) and intended (N,), got {changes.shape} and "
                         f"{intended.shape}")
    sizes = np.linalg.norm(changes, axis=1)
    keep = sizes > 0
    if not np.any(keep):
        raise ValueError("no push with a non-zero feature change to fit the rationality on")
    sizes, changes, intended = sizes[keep], changes[keep], intended[keep]
    aligned = np.abs(changes[np.arange(len(intended)), intended])  # |d_n,i_n| = |d| |u_i|
    n_features = changes.shape[1]

    def negative_log_likelihood(log_beta: float) -> float:
        beta = math.exp(log_beta)
        return -float(np.sum(beta * aligned - _log_direction_normaliser(beta * sizes,
                                                                         n_features)))

    result = optimize.minimize_scalar(negative_log_likelihood, method="bounded",
                                      bounds=(math.log(bounds[0]), math.log(bounds[1])),
                                      options={"xatol": 1e-10})
    return float(math.exp(result.x))


def prediction_error(times: list[np.ndarray], scores: list[np.ndarray], time_constant: float,
                     *, correction_gap: float | None = None, restart: bool = False
                     ) -> tuple[float, int]:
    """(sum of squared one-step-ahead errors ||s_j - s_f,j-1||^2, number of terms) of the
    filter (``filter_scores``, constant ``time_constant``) over sequences of push ``times``
    (n_k,) and normalised ``scores`` (n_k, F), each sequence's first push left out.

    correction_gap: with a value, pushes more than this many s after the previous one start
    a new correction, whose first push is left out too (only pushes within a correction
    are predicted); restart: the filter also starts afresh at each correction, instead of
    carrying its scores over from the one before."""
    total, count = 0.0, 0
    for t, s in zip(times, scores, strict=True):
        filtered = None
        for j in range(len(t)):
            dt = 0.0 if j == 0 else float(t[j] - t[j - 1])
            new = correction_gap is not None and j > 0 and starts_new_correction(
                float(t[j - 1]), float(t[j]), correction_gap)
            if filtered is not None and not new:
                total += float(np.sum((s[j] - filtered) ** 2))
                count += 1
            if new and restart:
                filtered = None
            filtered = filter_scores(filtered, s[j], dt, time_constant)
    return total, count


def fit_time_constant(times: list[np.ndarray], scores: list[np.ndarray], *,
                      bounds: tuple[float, float] = (0.01, 10.0),
                      correction_gap: float | None = None, restart: bool = False) -> float:
    """The filter time constant tau that best predicts each push's scores from the
    filtered scores of the pushes before it (one-step-ahead least squares, as for
    exponential smoothing), fitted over several sequences (trials).

    times: per sequence (n_k,) push times, non-decreasing; scores: per sequence (n_k, F)
    normalised scores |dPhi| / ranges. Minimises sum_k sum_(j>=1) ||s_j - s_f,j-1||^2,
    s_f,j-1 the filter output after pushes 0..j-1 (``filter_scores``); bounded Brent on
    log tau. correction_gap, restart: which pushes are predicted and whether the filter
    starts afresh at each correction (``prediction_error``).
    """
    if len(times) != len(scores) or not times:
        raise ValueError("need one scores array per times array, and at least one")

    def loss(log_tau: float) -> float:
        return prediction_error(times, scores, math.exp(log_tau),
                                correction_gap=correction_gap, restart=restart)[0]

    result = optimize.minimize_scalar(loss, method="bounded",
                                      bounds=(math.log(bounds[0]), math.log(bounds[1])),
                                      options={"xatol": 1e-6})
    return float(math.exp(result.x))
