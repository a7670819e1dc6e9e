"""A fresh learner by strategy name: the one place that maps ``STRATEGIES`` to classes (the
paper's in ``study.robot.learners``, the ones beyond it in ``intent_learners`` and
``relevance_learner``, which build on ``learners``' configuration and helpers)."""

from __future__ import annotations

from study.robot.intent_learners import BayesianIntent, FilteredAgreement, FilteredOneAtATime
from study.robot.learners import (
    STRATEGIES,
    AllAtOnce,
    Learner,
    LearnerConfig,
    OneAtATime,
    OneAtATimeExact,
)
from study.robot.relevance_learner import ConfidenceLearner

_CLASSES = {"all_at_once": AllAtOnce, "one_at_a_time": OneAtATime,
            "one_at_a_time_exact": OneAtATimeExact, "bayesian": BayesianIntent,
            "filtered": FilteredOneAtATime, "filtered_agreement": FilteredAgreement,
            "confidence": ConfidenceLearner}
assert tuple(_CLASSES) == STRATEGIES
_ONE_FEATURE_PER_PUSH = ("one_at_a_time", "one_at_a_time_exact", "filtered",
                         "filtered_agreement")


def updates_one_feature(strategy: str, config: LearnerConfig) -> bool:
    """Whether ``strategy``'s learner moves at most one weight per push, as its
    instructions tell the participant ("the robot updates ONLY ONE aspect", paper 4.6; the
    protocol's ``[instructions.strategy]``), which changes how people push
    (``study.humans.simulated.PersonParameters.told``): one-at-a-time and its exact and
    filtered variants (``filtered``, ``filtered_agreement``) always; ``bayesian`` when
    ``min_belief`` >= 1/2 (only the feature the correction is more likely about than not
    moves, ties aside); all-at-once and ``confidence`` (every weight, scaled by relevance)
    never."""
    if strategy not in _CLASSES:
        raise ValueError(f"unknown learning strategy {strategy!r}; expected one of {STRATEGIES}")
    if strategy == "bayesian":
        return config.bayesian.min_belief >= 0.5
    return strategy in _ONE_FEATURE_PER_PUSH


def make_learner(strategy: str, config: LearnerConfig) -> Learner:
    """A fresh learner for one of ``STRATEGIES`` (one per trial: some keep state)."""
    if strategy not in _CLASSES:
        raise ValueError(f"unknown learning strategy {strategy!r}; expected one of {STRATEGIES}")
    return _CLASSES[strategy](config)
