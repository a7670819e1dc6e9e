"""The questionnaire after each condition: terminal entry, CSV import, simulated answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from study.design import load_design
from study.questionnaire.administer import (
    CsvRespondent,
    Experience,
    SimulatedRespondent,
    TerminalRespondent,
    TrialExperience,
    read_answers_csv,
)

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


@pytest.fixture(scope="module")
def design():
    return load_design(PROTOCOL)


def _experience(design, dot_final, away, updates=20):
    return Experience(condition=design.conditions[0], trials=(
        TrialExperience(dot_final=dot_final, dot_ideal=2.0, updates=updates,
                        updates_away=away),) * 2)


def test_terminal_reasks_bad_input_and_confirms(design):
    replies = iter(["8", "x", "", "5", *["4"] * 9, "Q2", "0", "7", "y"])
    printed = []
    respondent = TerminalRespondent(input_fn=lambda prompt: next(replies),
                                    print_fn=printed.append)
    answers = respondent.answer(design.questionnaire, _experience(design, 1.0, 0))
    assert answers == {"Q1": 5, "Q2": 7, **{f"Q{i}": 4 for i in range(3, 11)}}
    assert sum("whole number from 1 to 7" in line for line in printed) == 4
    assert any("Q1=5" in line for line in printed)


def test_csv_import_and_errors(tmp_path, design):
    header = "participant_id,strategy,task," + ",".join(f"Q{i}" for i in range(1, 11))
    good = tmp_path / "answers.csv"
    good.write_text(header + "\nP01,all_at_once,one_feature," + ",".join("3" * 10) + "\n")
    table = read_answers_csv(good, design.questionnaire)
    assert table[("P01", "all_at_once", "one_feature")]["Q10"] == 3
    respondent = CsvRespondent(table=table, participant_id="P01")
    assert respondent.answer(design.questionnaire, _experience(design, 1, 0))["Q1"] == 3
    with pytest.raises(ValueError, match="no imported answers for participant P02"):
        CsvRespondent(table=table, participant_id="P02").answer(
            design.questionnaire, _experience(design, 1, 0))
    bad = tmp_path / "bad.csv"
    bad.write_text(header + "\nP01,all_at_once,one_feature," + ",".join("3" * 9) + ",8\n")
    with pytest.raises(ValueError, match=r"bad\.csv: line 2: Q10 = '8'"):
        read_answers_csv(bad, design.questionnaire)
    bad.write_text(header.replace(",Q10", "") + "\n")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['Q10'\]"):
        read_answers_csv(bad, design.questionnaire)


def test_simulated_answers_follow_experience(design):
    q = design.questionnaire
    good = _experience(design, dot_final=1.9, away=1)
    bad = _experience(design, dot_final=0.4, away=12)
    rng = np.random.default_rng(0)
    people = [SimulatedRespondent.draw(rng) for _ in range(40)]

    def scored(experience):
        rows = []
        for person in people:
            answers = person.answer(q, experience, rng=rng)
            rows.append([8 - answers[i.id] if i.reverse else answers[i.id] for i in q.items])
        return np.array(rows, dtype=float)

    good_scores, bad_scores = scored(good), scored(bad)
    assert good_scores.min() >= 1 and good_scores.max() <= 7
    # Every reverse-coded item scored in the scale's direction is higher after a good
    # experience: the reverse flags and the model agree.
    assert np.all(good_scores.mean(axis=0) > bad_scores.mean(axis=0))
    # The correct_update + undoing items (Q2-Q8) hang together: Cronbach's alpha over
    # both experiences is high, as in the paper's Table 1.
    both = np.vstack([good_scores, bad_scores])[:, 1:8]
    k = both.shape[1]
    alpha = k / (k - 1) * (1 - both.var(axis=0, ddof=1).sum() / both.sum(axis=1).var(ddof=1))
    assert alpha > 0.8


def test_simulated_answers_are_reproducible(design):
    person = SimulatedRespondent.draw(np.random.default_rng(4))
    experience = _experience(design, 1.0, 5)
    a = person.answer(design.questionnaire, experience, rng=np.random.default_rng(7))
    b = person.answer(design.questionnaire, experience, rng=np.random.default_rng(7))
    assert a == b
