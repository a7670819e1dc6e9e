"""What a careless or hostile user found, replayed against the commands: each fault gets one
clear line (exit 2) or the right result, and no command leaves a mix of new and old files
or writes derived tables among recorded data."""

from __future__ import annotations

import hashlib
import html.parser
import json
import math
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from phri import main
from study.design import load_design
from study.outputs import OUTPUTS_MANIFEST
from study.recording.sessions import LOCK_NAME, SessionStore

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
from report_sessions import record_sessions

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocol" / "hri2018.toml"
R_DIR = ROOT / "tests" / "analysis" / "r"


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file's SHA-256; a participant's lock file names the process that last held
    the lock (a command that takes it before refusing bad input rewrites that line)."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != LOCK_NAME}


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(scope="module")
def two_participants(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("two") / "sessions"
    record_sessions(root, participants=2)
    return root


@pytest.fixture(scope="module")
def one_participant(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("one") / "sessions"
    record_sessions(root, participants=1)
    return root


# -- 1. df = inf from the mixed model, and half-written outputs --------------------------------


def test_three_trials_missing_give_rs_finite_df_and_the_tables(tmp_path):
    """R's lmerTest on the same data (objective_singular.csv, a boundary fit): df 41."""
    out = tmp_path / "tables"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["stats", "--trials", str(R_DIR / "objective_singular.csv"),
                     "--out", str(out)]) == 0
    reference = pd.read_csv(R_DIR / "anova_ref.csv")
    reference = reference[(reference.dataset == "objective_singular")
                          & (reference.method == "mixed")].set_index("effect")
    anova = pd.read_csv(out / "anova.csv").set_index("effect")
    assert (anova["test"] == "lmer_satterthwaite").all()
    np.testing.assert_allclose(anova["df2"], reference.loc[anova.index, "df2"], rtol=1e-6)
    np.testing.assert_allclose(anova["F"], reference.loc[anova.index, "F"], rtol=1e-6)
    tukey = pd.read_csv(out / "tukey.csv")
    assert np.isfinite(tukey["df"]).all() and np.allclose(tukey["df"], 41.0)
    assert "F(1, 41) = " in (out / "stats.md").read_text()


def test_a_failing_run_leaves_the_earlier_outputs_as_they_were(tmp_path, monkeypatch, capsys):
    import analysis.tables

    out = tmp_path / "tables"
    out.mkdir()
    (out / "notes.txt").write_text("the lab's own file")
    full = ["stats", "--trials", str(R_DIR / "objective.csv"), "--likert",
            str(R_DIR / "likert.csv"), "--questionnaire", str(R_DIR / "questionnaire.toml"),
            "--out", str(out)]
    assert main(full) == 0
    before = _snapshot(out)
    assert {"anova.csv", "tukey.tex", "scale_scores.csv", OUTPUTS_MANIFEST} <= set(before)

    def overflow(frame, *, caption=None):  # the writer failing halfway, as it once did
        if caption == "tukey":
            raise ValueError("cannot convert float infinity to integer")
        return "ok\n"

    monkeypatch.setattr(analysis.tables, "to_latex", overflow)
    assert main(["stats", "--trials", str(R_DIR / "objective_unbalanced.csv"),
                 "--out", str(out)]) == 2
    assert _snapshot(out) == before  # not one new file beside the old ones
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tables"]  # no staging left
    monkeypatch.undo()
    capsys.readouterr()
    # A successful run without answers: the earlier run's questionnaire tables are gone,
    # the lab's own file stays.
    assert main([*full[:3], "--out", str(out)]) == 0
    now = _snapshot(out)
    assert "scale_scores.csv" not in now and "reliability.csv" in now
    assert now["notes.txt"] == before["notes.txt"]
    listed = json.loads((out / OUTPUTS_MANIFEST).read_text())["files"]
    assert set(listed) == set(now) - {"notes.txt", OUTPUTS_MANIFEST}


def test_the_table_writer_renders_an_infinite_df():
    from analysis.tables import StudyTables, format_df, to_markdown

    assert format_df(math.inf) == "inf" and format_df(81.0) == "81"
    row = {"measure": "m", "effect": "strategy", "df1": 1.0, "df2": math.inf, "F": 2.0,
           "p": 0.2, "np2": 0.0, "test": "lmer_satterthwaite"}
    assert "| inf |" in to_markdown(pd.DataFrame([row]))
    assert StudyTables(pd.DataFrame([row]), pd.DataFrame(), pd.DataFrame()).no_statistics == ""


# -- 3. implausible protocol numbers: refused before anything is registered --------------------


@pytest.mark.parametrize(("old", "new", "key"), [
    ("torque_thresholds = [8.0, 8.0, 8.0, 2.5, 1.0, 1.0, 1.0]",
     "torque_thresholds = [8.0, 8.0, 8.0, -2.5, 1.0, 1.0, 1.0]", "interaction.torque_thresholds"),
    ("admittance_gain = 0.01 ", "admittance_gain = -0.01 ", "interaction.admittance_gain"),
    ("max_interaction_force = 60.0", "max_interaction_force = 1e9",
     "safety.max_interaction_force"),
])
def test_a_bad_number_is_refused_and_nothing_registered(tmp_path, capsys, old, new, key):
    text = PROTOCOL.read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new))
    assert main(["protocol", "check", str(bad)]) == 2
    _one_line_error(capsys, f"{bad}: {key} = ")
    sessions = tmp_path / "sessions"
    assert main(["session", "run", "--protocol", str(bad), "--participant", "P01",
                 "--sessions", str(sessions), "--no-console"]) == 2
    _one_line_error(capsys, key)
    assert not sessions.exists()  # no participant, no participants.tsv, no folder


# -- 4. a 1e5 N push: the tripping sample, the limit and the count are recorded ----------------


def test_a_huge_push_is_recorded_with_its_force_and_counted(tmp_path, monkeypatch):
    import study.assembly
    from study.questionnaire.administer import SimulatedRespondent
    from study.recording.reader import read_recording
    from study.runner import SessionStopped, run_session

    class Shove:  # the simulated person's hand, 1e5 N downwards from 0.2 s on
        def act(self, t, state, plan):
            return np.array([0.0, 0.0, -1e5, 0, 0, 0]) if t >= 0.2 else None

    monkeypatch.setattr(study.assembly, "simulated_person", lambda *_, **__: Shove())
    design = load_design(PROTOCOL)
    backends = study.assembly.make_backends(design, human="simulated:noisy")
    store = SessionStore(tmp_path)
    session = store.create("P01", design=design)
    with pytest.raises(SessionStopped):
        run_session(design, session, backends=backends, max_attempts=1, store=store,
                    respondent=SimulatedRespondent.draw(np.random.default_rng(0)))
    attempt = session.manifest["trials"][0]["attempts"][0]
    summary = attempt["summary"]
    assert attempt["status"] == "aborted" and summary["safety_stops"] == 1
    limit = design.safety.max_interaction_force
    recording = read_recording(session.folder / attempt["file"])
    force = np.linalg.norm(recording.interaction[["force_x", "force_y", "force_z"]], axis=1)
    assert summary["peak_force_n"] == pytest.approx(force.max()) and force.max() > limit
    assert force[-1] == force.max()  # the sample that tripped the limit is the last one
    # In the first millisecond of the shove the arm is already faster than its joint speed
    # limit, which trips in the same cycle as the force: the limit and its value are named.
    (detail,) = recording.events.loc[recording.events["kind"] == "safety_stop", "detail"]
    assert re.fullmatch(r"(force|velocity|torque)_limit: .+ > [0-9.]+ (N|rad/s|N m)", detail)


# -- 7. a folder where a protocol file goes -----------------------------------------------------


def _commands_with_a_folder_protocol(tmp_path: Path, sessions: Path) -> list[list[str]]:
    folder = str(PROTOCOL.parent)
    return [
        ["protocol", "check", folder],
        ["schedule", "--protocol", folder],
        ["session", "run", "--protocol", folder, "--participant", "P09",
         "--sessions", str(sessions)],
        ["session", "resume", "P01", "--protocol", folder, "--sessions", str(sessions)],
        ["simulate", "--protocol", folder, "--out", str(tmp_path / "sim")],
        ["trial", "--protocol", folder],
        ["figures", "--paper", "--protocol", folder, "--out", str(tmp_path / "paper")],
        ["report", str(sessions), "--protocol", folder, "--out", str(tmp_path / "report")],
        ["import", "iact-control", str(tmp_path), "--protocol", folder,
         "--out", str(tmp_path / "imported")],
        ["stats", "--likert", str(R_DIR / "likert.csv"), "--questionnaire", folder,
         "--out", str(tmp_path / "stats")],
    ]


def test_a_folder_given_as_protocol_is_one_line_everywhere(tmp_path, capsys, two_participants):
    before = _snapshot(two_participants)
    for args in _commands_with_a_folder_protocol(tmp_path, two_participants):
        assert main(args) == 2, args
        _one_line_error(capsys, "is a folder")
    assert _snapshot(two_participants) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no output folder was made


# -- 9. a relative --out for phri figures --paper ----------------------------------------------


class _Links(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.targets: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.targets += [value for name, value in attrs if name in ("href", "src")
                         and value and not value.startswith("#")]


@pytest.mark.slow  # about 25 s; test_report.py writes the paper figures too
def test_figures_paper_with_a_relative_out(tmp_path, monkeypatch, capsys):
    import study.simulated_studies

    def stand_in(design, *, participants, out, seed, jobs, **_):  # the recorder, fast
        if not any(Path(out).glob("sub-*")):
            record_sessions(Path(out), participants=participants)
        return Path(out)

    monkeypatch.setattr(study.simulated_studies, "simulate_study", stand_in)
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["figures", "--paper", "--out", "reports/paper", "--participants", "2",
                     "--sim2d-runs", "2", "--protocol", str(PROTOCOL)]) == 0
    printed = capsys.readouterr().out
    page = tmp_path / "reports" / "paper" / "index.html"
    assert f"report: {Path('reports/paper/index.html')}" in printed
    assert "  reports/paper/figures/fig5_final_weights.png" in printed
    links = _Links()
    links.feed(page.read_text())
    assert links.targets and not any("reports/paper" in t for t in links.targets)
    for target in links.targets:
        assert (page.parent / target).is_file(), target
    names = {Path(t).name for t in links.targets}
    assert {"fig2_sim2d_optimal.png", "fig5_final_weights.png", "anova.csv"} <= names


# -- 10. the first pilot: one participant ------------------------------------------------------


def test_analyze_one_participant_writes_measures_and_says_why_no_statistics(
        one_participant, tmp_path, capsys):
    out = tmp_path / "tables"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["analyze", str(one_participant), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    why = [line for line in printed if "no statistics yet" in line]
    assert len(why) == 1 and "at least 2 participants" in why[0] and "(P01)" in why[0]
    assert len(pd.read_csv(out / "metrics.csv")) == 8
    assert (out / "theta_series.csv").is_file() and (out / "scale_scores.csv").is_file()
    assert not (out / "anova.csv").exists()  # no empty table that looks like a result
    assert "No statistics yet: " in (out / "stats.md").read_text()


def test_report_one_participant_has_the_figures_and_says_why(one_participant, tmp_path, capsys):
    out = tmp_path / "report"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["report", str(one_participant), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("no statistics yet") == 1
    for name in ("fig5_final_weights", "fig6_dot_over_time", "fig7_away_undoing"):
        assert (out / "figures" / f"{name}.png").is_file()
    assert (out / "tables" / "measures.csv").is_file()
    assert "No statistics yet: the statistics need at least 2" in (out / "index.html").read_text()


def test_stats_one_participant_csv(tmp_path, capsys):
    trials = pd.read_csv(R_DIR / "objective.csv")
    one = tmp_path / "one.csv"
    trials[trials.participant == "P01"].to_csv(one, index=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["stats", "--trials", str(one), "--out", str(tmp_path / "t")]) == 0
    assert "no statistics yet" in capsys.readouterr().out


# -- 11. derived outputs never among recorded data ---------------------------------------------


def _writers(out: str, sessions: Path) -> list[list[str]]:
    return [
        ["stats", "--trials", str(R_DIR / "objective.csv"), "--out", out],
        ["analyze", str(sessions), "--out", out],
        ["report", str(sessions), "--out", out],
        ["figures", str(sessions), "--out", out],
        ["figures", "--paper", "--out", out, "--protocol", str(PROTOCOL)],
        ["sim2d", "--human", "noisy", "--runs", "1", "--figures", out],
        ["sim2d", "--human", "noisy", "--runs", "1", "--json", f"{out}/sim2d.json"],
        ["power", "--trials", str(R_DIR / "objective.csv"), "--measure", "DotFinal",
         "--participants", "4", "--simulations", "10", "--out", out],
        ["export", "bids", str(sessions), "--out", f"{out}/bids"],
    ]


@pytest.mark.parametrize("inside", ["", "sub-P01", "sub-P01/tables", "tables"])
def test_out_inside_recorded_data_is_refused(two_participants, capsys, inside):
    out = str(two_participants / inside) if inside else str(two_participants)
    before = _snapshot(two_participants)
    for args in _writers(out, two_participants):
        assert main(args) == 2, args
        _one_line_error(capsys, "recorded data and derived outputs never share a folder")
    assert _snapshot(two_participants) == before
