"""The learner-comparison protocols: the HRI 2018 study key by key but for the strategy
levels and the learners' own tables; their [learner.*] tables reach the learners; bad
values name the key; 6 and 12 conditions are counterbalanced."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from study.design import (
    comparison_differences,
    load_design,
    parse_design,
    protocol_differences,
)
from study.robot.learner_factory import make_learner
from study.robot.learner_parameters import PUBLISHED_RELEVANCE
from study.robot.learners import NEW_STRATEGIES
from study.schedule import study_balance, williams_square

PROTOCOLS = Path(__file__).resolve().parents[2] / "protocol"
BASE = PROTOCOLS / "hri2018.toml"
LEARNERS = PROTOCOLS / "hri2018-learners.toml"
ALL_LEARNERS = PROTOCOLS / "hri2018-all-learners.toml"


def _raw(path: Path) -> dict:
    return tomllib.loads(path.read_text(encoding="utf-8"))


@pytest.mark.parametrize("path", [LEARNERS, ALL_LEARNERS], ids=lambda p: p.name)
def test_comparison_protocols_are_the_base_study_but_for_the_strategies(path):
    # When the base protocol changes (for example to name a calibrated population), this
    # fails until the comparison protocols change with it: they must run on the same people.
    assert comparison_differences(BASE, path) == []
    design = load_design(path)
    base = load_design(BASE)
    assert design.factors["strategy"][:2] == ("all_at_once", "one_at_a_time")
    assert set(design.factors["strategy"][2:]) <= {"one_at_a_time_exact", *NEW_STRATEGIES}
    for strategy in design.factors["strategy"]:
        assert base.instructions.strategy.get(strategy, design.instructions.strategy[strategy]) \
            == design.instructions.strategy[strategy]
        assert design.instructions.strategy[strategy]  # every level tells the person how


def test_learner_tables_reach_the_learners():
    design = load_design(LEARNERS)
    assert design.factors["strategy"] == ("all_at_once", "one_at_a_time", "filtered_agreement")
    config = design.learner_config(ranges=np.array([30.0, 20.0]))
    assert config.bayesian.rationality == 6.6
    assert config.bayesian.correction_gap == 0.6
    assert config.bayesian.min_belief == 0.5
    assert config.filtered.time_constant == 1.9
    assert config.confidence.relevance["cup"] == PUBLISHED_RELEVANCE["cup"]
    assert config.confidence.relevance["table"] == PUBLISHED_RELEVANCE["table"]
    for strategy in design.factors["strategy"]:
        assert make_learner(strategy, config).strategy == strategy


def _with_learner(extra: dict) -> dict:
    data = _raw(LEARNERS)
    data["learner"] = {**data["learner"], **extra}
    return data


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"bayesian": {"rationality": -1.0}}, "learner.bayesian.rationality"),
        ({"bayesian": {"min_belief": 1.5}}, "learner.bayesian.min_belief"),
        ({"bayesian": {"gap": 0.5}}, "learner.bayesian.gap = 0.5: unknown key"),
        ({"filtered": {"time_constant": 0}}, "learner.filtered.time_constant"),
        ({"confidence": {"prior_relevant": 1.0}}, "learner.confidence.prior_relevant"),
        ({"confidence": {"relevance": {"person": {}}}},
         "learner.confidence.relevance.person"),
        ({"confidence": {"relevance": {"cup": {"relevant": {"df": 2.0, "scale": 0.1},
                                               "irrelevant": {"df": 2.0}}}}},
         "learner.confidence.relevance.cup.irrelevant.scale"),
    ],
)
def test_bad_learner_values_name_the_key(extra, message):
    with pytest.raises(ValueError, match="hri2018-learners.toml: " + message.replace(".", r"\.")):
        parse_design(_with_learner(extra), source=str(LEARNERS.name))


def test_confidence_needs_a_model_for_every_learned_feature():
    data = _raw(ALL_LEARNERS)
    data["features"] = [*data["features"], {"name": "person", "learned": True}]
    for task in data["tasks"].values():
        task["theta0"] = [*task["theta0"], 0.0]
        task["theta_star"] = [*task["theta_star"], 0.0]
    data["learner"]["alpha"] = [2.0, 2.0, 2.0]
    data["learner"]["ranges"] = [1.876, 0.692, 1.0]
    data["interaction"]["reference_ranges"] = [1.876, 0.692, 1.0]
    with pytest.raises(ValueError, match=r"learner\.confidence.*person"):
        parse_design(data, source="all.toml")


@pytest.mark.parametrize(("path", "conditions"), [(LEARNERS, 6), (ALL_LEARNERS, 14)],
                         ids=lambda v: getattr(v, "name", str(v)))
def test_k_strategy_designs_are_counterbalanced(path, conditions):
    design = load_design(path)
    assert len(design.conditions) == conditions
    rows = len(williams_square(conditions))
    assert rows == conditions  # even: one square
    participants = design.participants
    balance = study_balance(design, participants)
    assert balance.complete_squares and participants % rows == 0
    assert balance.positions_balanced and balance.carryover_balanced
    # every participant meets every condition once, trials_per_condition times in a row
    assert np.all(balance.position_counts.sum(axis=1) == participants)


def test_protocol_differences_find_every_changed_key(tmp_path):
    base = _raw(BASE)
    other = _raw(BASE)
    other["interaction"]["admittance_gain"] = 0.02
    other["people"] = {"population": "fitted.toml"}
    other["instructions"]["strategy"]["one_at_a_time"] = "changed"
    other["factors"]["strategy"] = ["all_at_once", "bayesian"]
    assert protocol_differences(base, other) == [
        "factors.strategy", "instructions.strategy.one_at_a_time",
        "interaction.admittance_gain", "people"]
    # A comparison protocol that names another population, or changes the people's
    # instructions for a paper strategy, is not the same study any more.
    text = LEARNERS.read_text(encoding="utf-8")
    changed = tmp_path / "changed.toml"
    changed.write_text(text + '\n[people]\npopulation = "other.toml"\n', encoding="utf-8")
    assert comparison_differences(BASE, changed) == ["people"]
    changed.write_text(text.replace("the robot updates ALL aspects", "the robot learns ALL"),
                       encoding="utf-8")
    assert comparison_differences(BASE, changed) == ["instructions.strategy.all_at_once"]
