"""Questionnaire items from TOML: parsing, scales, and errors naming file, key and value."""

import tomllib

import pytest

from study.questionnaire.items import (
    Questionnaire,
    QuestionnaireItem,
    load_questionnaire,
    parse_questionnaire,
)

GOOD = """
[questionnaire]
scale_max = 5

[[questionnaire.items]]
id = "Q1"
text = "I taught it well."
scale = "success"

[[questionnaire.items]]
id = "Q3"
text = "The robot wrongly updated aspects of the task I did NOT want to change."
scale = "correct_update"
reverse = true

[[questionnaire.items]]
id = "Q2"
text = "It updated what I wanted."
scale = "correct_update"
reverse = false
"""


def test_load_good_file(tmp_path):
    path = tmp_path / "q.toml"
    path.write_text(GOOD)
    q = load_questionnaire(path)
    assert q.item_ids == ("Q1", "Q3", "Q2")
    assert q.scales == ("success", "correct_update")
    assert (q.scale_min, q.scale_max) == (1, 5)
    assert q.items[0] == QuestionnaireItem("Q1", "I taught it well.", "success", False)
    assert q.items[1].reverse is True
    assert [i.id for i in q.scale_items("correct_update")] == ["Q3", "Q2"]
    with pytest.raises(KeyError, match="no scale 'x'"):
        q.scale_items("x")


def test_runner_passes_the_table_with_a_prefix():
    table = tomllib.loads(GOOD)["questionnaire"]
    table["items"][2]["scale"] = 3
    with pytest.raises(ValueError) as error:
        parse_questionnaire(table, source="protocol/hri2018.toml", prefix="study.questionnaire")
    assert str(error.value) == (
        "protocol/hri2018.toml: study.questionnaire.items[2].scale must be a string, got 3"
    )


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t["items"][1].pop("text"), r"x.toml: questionnaire.items\[1\].text is missing"),
        (
            lambda t: t["items"][0].update(reverse="yes"),
            r"questionnaire.items\[0\].reverse must be true or false, got 'yes'",
        ),
        (
            lambda t: t["items"][2].update(id="Q1"),
            r"questionnaire.items\[2\].id 'Q1' repeats questionnaire.items\[0\].id",
        ),
        (
            lambda t: t["items"][0].update(colour="red"),
            r"unknown key\(s\) \['colour'\] in questionnaire.items\[0\]",
        ),
        (
            lambda t: t.update(scale_min=True),
            r"questionnaire.scale_min must be an integer, got True",
        ),
        (lambda t: t.update(scale_min=6), r"scale_min \(6\) must be below scale_max \(5\)"),
        (lambda t: t.update(items=[]), r"questionnaire.items must be a non-empty array"),
        (lambda t: t["items"][0].update(scale=" "), r"items\[0\].scale must not be empty"),
    ],
)
def test_errors_name_key_and_value(edit, message):
    table = tomllib.loads(GOOD)["questionnaire"]
    edit(table)
    with pytest.raises(ValueError, match=message):
        parse_questionnaire({"questionnaire": table}, source="x.toml")


def test_bad_toml_and_missing_table(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[questionnaire\n")
    with pytest.raises(ValueError, match=r"bad\.toml: not valid TOML"):
        load_questionnaire(path)
    with pytest.raises(ValueError, match=r"y.toml: no \[questionnaire\] table"):
        parse_questionnaire({"study": {}}, source="y.toml")
    with pytest.raises(ValueError, match=r"z.toml: no \[questionnaire\] table"):
        parse_questionnaire(None, source="z.toml")


def test_dataclass_invariants():
    with pytest.raises(ValueError, match="duplicate"):
        Questionnaire(items=(QuestionnaireItem("A", "a", "s"), QuestionnaireItem("A", "b", "s")))
    with pytest.raises(ValueError, match="at least one item"):
        Questionnaire(items=())
