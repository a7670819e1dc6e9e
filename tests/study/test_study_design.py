"""Protocol loading: the shipped HRI 2018 protocol and the errors bad protocols raise."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from study.design import Condition, load_design, protocol_sha256

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


@pytest.fixture(scope="module")
def design():
    return load_design(PROTOCOL)


def test_hri2018_protocol_is_the_papers_design(design):
    assert design.conditions == (
        Condition("all_at_once", "one_feature"), Condition("all_at_once", "two_feature"),
        Condition("one_at_a_time", "one_feature"), Condition("one_at_a_time", "two_feature"))
    assert design.trials_per_condition == 2
    assert design.learned_features == ("cup", "table")
    # 2.11 per segment of the 20-waypoint plans: the study's balance between efficiency and
    # the learned features (protocol comment)
    assert design.fixed_weights == {"efficiency": pytest.approx(2.11 * 19)}
    assert design.interaction.admittance_scaling == "none"  # the study's mu as it is
    np.testing.assert_array_equal(design.learner.alpha, [2.0, 2.0])
    assert design.learner.clip == (-1.0, 1.0)
    np.testing.assert_array_equal(design.tasks["one_feature"].theta_star, [0.0, 1.0])
    np.testing.assert_array_equal(design.tasks["two_feature"].theta_star, [1.0, 1.0])
    np.testing.assert_array_equal(design.tasks["familiarisation"].theta_star, [1.0, 0.0])
    for task in design.tasks.values():
        np.testing.assert_array_equal(task.theta0, [0.0, 0.0])
        assert task.start.shape == (design.robot.dof,)
        assert (task.goal is None) != (task.goal_position is None)
    assert design.familiarisation.task == "familiarisation"
    assert design.sha256 == protocol_sha256(PROTOCOL)
    assert re.fullmatch(r"[0-9a-f]{64}", design.sha256)
    # Every condition has instructions naming its strategy's behaviour.
    assert "ALL aspects" in design.instructions.for_condition(design.conditions[0])
    assert "ONLY ONE" in design.instructions.for_condition(design.conditions[3])


def test_table1_items_scales_and_reverse_coding(design):
    q = design.questionnaire
    assert q.item_ids == tuple(f"Q{i}" for i in range(1, 11))
    assert (q.scale_min, q.scale_max) == (1, 7)
    scales = {item.id: item.scale for item in q.items}
    assert [scales[f"Q{i}"] for i in range(1, 11)] == (
        ["success"] + ["correct_update"] * 4 + ["undoing"] * 3 + ["undo_ease"] * 2)
    reverse = {item.id for item in q.items if item.reverse}
    assert reverse == {"Q3", "Q5", "Q6", "Q7", "Q8", "Q9"}
    texts = {item.id: item.text for item in q.items}
    assert texts["Q3"] == ("The robot wrongly updated its understanding about aspects of the "
                           "task I did NOT want to change.")
    assert texts["Q10"].startswith("It was easy to re-correct the robot")


def _write(tmp_path: Path, text: str, old: str, new: str) -> Path:
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("old", "new", "key", "value"), [
    ("trials_per_condition = 2", "trials_per_condition = 2\ntrials = 3", "study.trials", "3"),
    ("trials_per_condition = 2", 'trials_per_condition = "two"',
     "study.trials_per_condition", "'two'"),
    ('task = ["one_feature", "two_feature"]', 'task = ["one_feature", "three_feature"]',
     "factors.task", "'three_feature'"),
    ('strategy = ["all_at_once", "one_at_a_time"]', 'strategy = ["all_at_once", "greedy"]',
     "factors.strategy", "'greedy'"),
    ('name = "cup"', 'name = "mug"', "features[1].name", "'mug'"),
    ("alpha = [2.0, 2.0]", "alpha = [2.0, 2.0, 2.0]", "learner.alpha", "[2.0, 2.0, 2.0]"),
    ("theta_star = [0.0, 1.0]", "theta_star = [1.0]", "tasks.one_feature.theta_star",
     "[1.0]"),
    ("theta_star = [1.0, 1.0]", "theta_star = [1.0, 1.5]", "tasks.two_feature.theta_star",
     "[1.0, 1.5]"),
    ("max_joint_speed = [2.0, 2.0, 2.0, 2.0, 2.5, 2.5, 2.5]", "max_joint_speed = [2.0, 2.0]",
     "safety.max_joint_speed", "[2.0, 2.0]"),
    ('task = "familiarisation"', 'task = "practice"', "familiarisation.task", "'practice'"),
    ('name = "panda"', 'name = "ur5"', "robot.name", "'ur5'"),
    ("clip = [-1.0, 1.0]", "clip = [1.0, -1.0]", "learner.clip", "[1.0, -1.0]"),
    ('range_source = "given"', 'range_source = "guess"', "learner.range_source",
     "'guess'"),
    ("one_at_a_time = \"\"\"In this part", "greedy = \"\"\"In this part",
     "instructions.strategy.greedy", "In this part"),
    ("dof = 7", "dof = 7.0", "robot.dof", "7.0"),
])
def test_bad_protocol_names_file_key_and_value(tmp_path, old, new, key, value):
    path = _write(tmp_path, PROTOCOL.read_text(), old, new)
    with pytest.raises(ValueError) as info:
        load_design(path)
    message = str(info.value)
    assert str(path) in message
    assert key in message
    assert value in message


def test_bad_questionnaire_is_reported_with_the_file(tmp_path):
    path = _write(tmp_path, PROTOCOL.read_text(), 'scale = "success"', "scale = 3")
    with pytest.raises(ValueError, match=r"bad\.toml.*questionnaire\.items\[0\]\.scale"):
        load_design(path)


def test_unknown_top_level_table_and_missing_key(tmp_path):
    path = tmp_path / "extra.toml"
    path.write_text(PROTOCOL.read_text() + "\n[robots]\nname = 'x'\n")
    with pytest.raises(ValueError, match=r"extra\.toml: robots = .*unknown key"):
        load_design(path)
    path = _write(tmp_path, PROTOCOL.read_text(), "seed = 2018 ", "# no seed ")
    with pytest.raises(ValueError, match=r"study\.seed = None: missing required key"):
        load_design(path)


def test_not_toml_and_missing_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[study\n")
    with pytest.raises(ValueError, match=r"broken\.toml: not valid TOML"):
        load_design(path)
    with pytest.raises(FileNotFoundError):
        load_design(tmp_path / "absent.toml")


def test_design_is_frozen(design):
    with pytest.raises(AttributeError):
        design.seed = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        design.tasks["one_feature"].theta0[0] = 1.0
    with pytest.raises(TypeError):
        design.tasks["new"] = design.tasks["one_feature"]  # type: ignore[index]


def test_learner_config_matches_protocol(design):
    config = design.learner_config(ranges=np.array([1.5, 0.5]))
    assert config.feature_names == ("cup", "table")
    np.testing.assert_array_equal(config.lower, [-1, -1])
    np.testing.assert_array_equal(config.ranges, [1.5, 0.5])


# Numbers whose sign or size makes no sense for a study, found by a careless user: each is
# refused at load time, naming key and value, before anything is registered or run.
@pytest.mark.parametrize(("old", "new", "key", "value", "problem"), [
    ("torque_thresholds = [8.0, 8.0, 8.0, 2.5, 1.0, 1.0, 1.0]",
     "torque_thresholds = [8.0, -8.0, 8.0, 2.5, 1.0, 1.0, 1.0]",
     "interaction.torque_thresholds", "-8.0", "at least 0"),
    ("admittance_gain = 0.01 ", "admittance_gain = -0.01 ", "interaction.admittance_gain",
     "-0.01", "positive"),
    ("max_interaction_force = 60.0", "max_interaction_force = 1e9",
     "safety.max_interaction_force", "1000000000.0", "at most 150"),
    ("max_interaction_force = 60.0", "max_interaction_force = -60.0",
     "safety.max_interaction_force", "-60.0", "positive"),
    ("watchdog_timeout = 0.1", "watchdog_timeout = 30.0", "safety.watchdog_timeout", "30.0",
     "at most 1"),
    ("max_joint_speed = [2.0, 2.0, 2.0, 2.0, 2.5, 2.5, 2.5]",
     "max_joint_speed = [2.0, 2.0, 2.0, 2.0, 2.5, 2.5, 250.0]", "safety.max_joint_speed",
     "250.0", "at most 10"),
    ("deformation_window = 5", "deformation_window = 40", "interaction.deformation_window",
     "40", "at most 18"),
    ("recording_rate_hz = 100.0", "recording_rate_hz = 5000.0", "robot.recording_rate_hz",
     "5000.0", "at most 1000"),
    ("goal_tolerance = 0.1", "goal_tolerance = -0.1", "planner.goal_tolerance", "-0.1",
     "positive"),
    ("weight = 2.11", "weight = -1.0", "features[0].weight", "-1.0", "at least 0"),
])
def test_implausible_numbers_are_refused_at_load_time(tmp_path, old, new, key, value, problem):
    path = _write(tmp_path, PROTOCOL.read_text(), old, new)
    with pytest.raises(ValueError) as info:
        load_design(path)
    message = str(info.value)
    assert f"{path}: {key} = " in message and value in message and problem in message


def test_a_folder_is_not_a_protocol(tmp_path):
    with pytest.raises(ValueError, match=r"is a folder; give a protocol file"):
        load_design(PROTOCOL.parent)
