"""Held-out validation of the calibrated people (slow, about 3-10 minutes): a 12-participant
simulated study of the default protocol should reproduce at least 9 of the paper's 12
findings and the real study's DotFinal cell means within 0.2 (``phri scorecard``).

The committed population does not yet: over seeds 1-5 it reproduces 7-10 findings (7, 10,
10, 10, 10) and its task-2 one-at-a-time DotFinal cell is 0.31-0.44 below the real one
(README, "Simulated participants against real ones", which traces it to how our arm
responds to a cup correction); on this test's seed 101 it reproduces 7, with that cell at
1.56 against 1.94 and the task-1 one-at-a-time cell at 0.71 against 0.97. The test is a
strict xfail so that it fails loudly once a model passes and the marker must go."""

from __future__ import annotations

from pathlib import Path

import pytest

from analysis.scorecard import score_sessions
from study.design import load_design
from study.simulated_studies import simulate_study

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the calibrated people teach the cup on task 2 too little "
                   "(7-10 of 12 findings over seeds 1-5); see the README")
def test_calibrated_people_reproduce_the_papers_findings(tmp_path):
    out = simulate_study(load_design(PROTOCOL), participants=12, out=tmp_path / "study",
                         seed=101, jobs=2, progress=False)
    score = score_sessions(out)
    assert score.passes(min_findings=9), (score.findings.to_string(),
                                          score.dotfinal.to_string())
