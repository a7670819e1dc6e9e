"""The study report: from real recorded sessions (scripted trials through the real runner,
recorder and loader) to ``index.html`` whose every link and image resolves inside the report
folder, with the study, the exclusions and the statistics the tables' CSVs hold."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")

import json
import warnings
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from figures_synthetic import ITEMS, measures, reliability, scale_scores, theta_series, tukey
from report_sessions import PROTOCOL, record_sessions

from analysis.figures.paper import StudyFrames, write_paper_figures
from analysis.report import (
    ReportContent,
    StudyInfo,
    render_report,
    study_info_from_sessions,
)
from analysis.tables import apa_sentence
from phri import main

# Participant index 1's slot 3 (its 2nd experimental trial) is aborted once and repeated.
ABORTED = frozenset({(1, 3)})


class PageParser(HTMLParser):
    """Collects what a report page references and which tables it has."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.links: list[str] = []
        self.tables: list[str] = []
        self.tags: set[str] = set()
        self.ids: set[str] = set()
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        self.tags.add(tag)
        if "id" in attributes:
            self.ids.add(attributes["id"])
        if tag == "img":
            self.images.append(attributes["src"])
        elif tag == "a":
            self.links.append(attributes["href"])
        elif tag == "table":
            self.tables.append(attributes.get("class", ""))
        elif tag == "link":
            self.links.append(attributes.get("href", ""))

    def handle_data(self, data):
        self.text.append(data)


# every figure of the paper that ``phri figures --paper`` writes
PAPER_FIGURES = (
    "fig2_sim2d_optimal",
    "fig3_sim2d_noisy",
    "fig5_final_weights",
    "fig6_dot_over_time",
    "fig7_away_undoing",
    "table1_questionnaire",
)


def parse(page: Path) -> PageParser:
    parser = PageParser()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def assert_self_contained(page: Path) -> PageParser:
    """Every image and link is relative and resolves to a file inside the report folder;
    no scripts, no external stylesheets, fonts or URLs."""
    parsed = parse(page)
    root = page.parent.resolve()
    for reference in parsed.images + parsed.links:
        if reference.startswith("#"):
            assert reference[1:] in parsed.ids, reference
            continue
        assert "://" not in reference and not reference.startswith("/"), reference
        target = (page.parent / reference).resolve()
        assert target.is_file(), f"{reference} does not resolve"
        assert root in target.parents, f"{reference} leaves the report folder"
    source = page.read_text(encoding="utf-8")
    assert "script" not in parsed.tags and "<script" not in source
    for remote in ("@import", "url(", "http://", "https://", "//fonts"):
        assert remote not in source, remote
    return parsed


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, object]:
    root = tmp_path_factory.mktemp("sessions")
    design = record_sessions(root, participants=4, abort_on=ABORTED)
    return root, design


@pytest.fixture(scope="module")
def report(recorded, tmp_path_factory) -> Path:
    """The report written by ``phri report SESSIONS --out DIR`` (the command under test)."""
    root, _ = recorded
    work = tmp_path_factory.mktemp("report")
    # --out relative to the working directory, as a researcher types it
    cwd = os.getcwd()
    os.chdir(work)
    try:
        # The loader's warning about the aborted attempt reaches the terminal, not only the page.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert main(["report", str(root), "--out", "reports/out"]) == 0
    finally:
        os.chdir(cwd)
    assert any("aborted: experimenter" in str(w.message) for w in caught)
    return work / "reports" / "out" / "index.html"


def test_report_from_sessions_is_self_contained_and_complete(report):
    parsed = assert_self_contained(report)
    assert {"anova", "tukey", "reliability", "table1", "participants", "excluded"} <= set(
        parsed.tables
    )
    names = {Path(src).stem for src in parsed.images}
    assert names == {
        "fig5_final_weights",
        "fig6_dot_over_time",
        "fig7_away_undoing",
        "table1_questionnaire",
    }
    linked = {Path(href).name for href in parsed.links}
    for table in ("anova", "tukey", "reliability"):
        assert {f"{table}.csv", f"{table}.md", f"{table}.tex"} <= linked
    assert {"stats.md", "measures.csv", "fig5_final_weights.pdf"} <= linked


def test_report_states_protocol_participants_schedule_and_exclusions(recorded, report):
    root, design = recorded
    text = " ".join(parse(report).text)
    assert design.sha256 in text and design.name in text
    for participant in ("P01", "P02", "P03", "P04"):
        assert participant in text
    manifest = json.loads((root / "sub-P03" / "session.json").read_text())
    assert " → ".join(manifest["order"]) in text  # the participant's counterbalanced order
    # The aborted attempt is listed with its file and why; familiarisation is explained.
    assert "aborted: experimenter pressed a" in text
    assert "sub-P02/trial-03_" in text
    assert "familiarisation trial(s)" in text
    assert "InteractionTime has no variance" in text  # the statistics' warnings are notes too


def test_report_statistics_equal_the_csv_tables(report):
    tables = report.parent / "tables"
    anova = pd.read_csv(tables / "anova.csv")
    text = " ".join(parse(report).text)
    assert len(anova) > 0 and set(anova["df2"]) >= {25.0}  # 32 trials - 4 cells - 3 blocks
    for _, row in anova.iterrows():
        assert apa_sentence(row) in text
    measures_csv = pd.read_csv(tables / "measures.csv")
    assert len(measures_csv) == 4 * 4 * 2  # the aborted attempt was repeated, not counted twice
    dot = anova[(anova.measure == "DotFinal") & (anova.effect == "strategy")].iloc[0]
    assert f"{dot['F']:.2f}" in text


def test_render_report_refuses_to_link_a_missing_file(tmp_path):
    content = ReportContent(
        study=StudyInfo(protocol_name="p", protocol_sha256="0" * 64),
        figures={"fig5_final_weights": (tmp_path / "nope.png",)},
    )
    with pytest.raises(FileNotFoundError, match=r"nope\.png"):
        render_report(content, tmp_path)


def test_render_report_from_synthetic_frames_escapes_text(tmp_path):
    rng = np.random.default_rng(3)
    frames = StudyFrames(
        measures=measures(rng),
        theta_series=theta_series(rng, participants=2),  # not drawn: keeps the test fast
        scale_scores=scale_scores(rng),
        tukey=tukey(),
        reliability=reliability(),
        items=ITEMS,
    )
    figures = write_paper_figures(
        StudyFrames(measures=frames.measures, items=frames.items, reliability=reliability()),
        tmp_path / "figures",
    )
    csv = tmp_path / "elsewhere" / "anova.csv"  # outside the report: copied in
    csv.parent.mkdir()
    csv.write_text("measure\n")
    anova = pd.DataFrame(
        [
            {
                "measure": "DotFinal<b>",
                "effect": "strategy",
                "df1": 1.0,
                "df2": 81.0,
                "F": 29.864,
                "p": 2e-7,
                "np2": 0.269,
                "test": "block_lm_type3",
            }
        ]
    )
    page = render_report(
        ReportContent(
            study=StudyInfo(
                protocol_name="study & <co>",
                protocol_sha256="ab" * 32,
                excluded=pd.DataFrame(
                    [{"participant": "P01", "trial": 2, "reason": "aborted: <esc>"}]
                ),
            ),
            figures=figures,
            anova=anova,
            tukey=tukey(),
            reliability=reliability(),
            apa=[apa_sentence(anova.iloc[0])],
            table_files={"ANOVA (CSV)": csv},
            items=ITEMS,
        ),
        tmp_path / "report",
    )
    parsed = assert_self_contained(page)
    assert (tmp_path / "report" / "tables" / "anova.csv").read_text() == "measure\n"
    assert (tmp_path / "report" / "figures" / "fig5_final_weights.png").is_file()
    source = page.read_text(encoding="utf-8")
    assert "study &amp; &lt;co&gt;" in source and "<co>" not in source
    assert "DotFinal&lt;b&gt;" in source and "aborted: &lt;esc&gt;" in source
    assert "F(1, 81) = 29.86, p &lt; .001, partial eta squared = .27" in source
    assert '<tr class="sig"><td>DotFinal&lt;b&gt;</td>' in source
    assert parsed.tables.count("tukey") == 1


def test_study_info_refuses_mixed_protocols(tmp_path):
    for pid, sha in (("P01", "a" * 64), ("P02", "b" * 64)):
        folder = tmp_path / f"sub-{pid}"
        folder.mkdir()
        manifest = {"participant_id": pid, "protocol": {"name": "x", "sha256": sha}}
        (folder / "session.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="different protocols"):
        study_info_from_sessions(tmp_path)


def test_phri_report_names_a_missing_sessions_folder(tmp_path, capsys):
    assert main(["report", str(tmp_path / "absent"), "--out", str(tmp_path / "r")]) == 2
    assert "absent" in capsys.readouterr().err


def test_phri_figures_needs_paper_or_sessions(tmp_path, capsys):
    assert main(["figures", "--out", str(tmp_path)]) == 2
    assert "--paper" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:left out:UserWarning")
@pytest.mark.filterwarnings("ignore:InteractionTime has no variance:UserWarning")
def test_phri_figures_from_sessions_prints_every_figure(recorded, tmp_path, capsys):
    root, _ = recorded
    assert main(["figures", str(root), "--out", str(tmp_path / "f")]) == 0
    out = capsys.readouterr().out
    for name in ("fig5_final_weights", "fig6_dot_over_time", "fig7_away_undoing"):
        assert str(tmp_path / "f" / f"{name}.png") in out
        assert (tmp_path / "f" / f"{name}.pdf").is_file()


def test_paper_sim2d_figures_are_written(tmp_path):
    from phri.figures import _sim2d_figure

    png, pdf = _sim2d_figure(tmp_path, "noisy", 3, 0)
    assert png == tmp_path / "fig3_sim2d_noisy.png" and png.read_bytes()[:4] == b"\x89PNG"
    assert pdf.read_bytes()[:5] == b"%PDF-"


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_phri_figures_paper_regenerates_every_figure(tmp_path, capsys):
    """The whole command on a small simulated study (MuJoCo arm, simulated participants)."""
    out = tmp_path / "paper"
    args = ["figures", "--paper", "--out", str(out), "--participants", "2", "--sim2d-runs", "5"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    for name in PAPER_FIGURES:
        for suffix in (".png", ".pdf"):
            assert str(out / "figures" / f"{name}{suffix}") in printed
            assert (out / "figures" / f"{name}{suffix}").is_file()
    assert_self_contained(out / "index.html")
    # Again: the complete simulated sessions are kept, not re-simulated.
    before = sorted(p.stat().st_mtime_ns for p in (out / "sessions").rglob("*.mcap"))
    assert main(args) == 0
    assert sorted(p.stat().st_mtime_ns for p in (out / "sessions").rglob("*.mcap")) == before


def _protocol_changed_since(recorded, tmp_path) -> Path:
    """A copy of the recorded sessions whose protocol file changed since recording (as far
    as their manifests know)."""
    import shutil

    root, _ = recorded
    copy = tmp_path / "sessions"
    shutil.copytree(root, copy)
    for manifest_path in copy.glob("sub-*/session.json"):
        manifest = json.loads(manifest_path.read_text())
        manifest["protocol"]["sha256"] = "f" * 64  # as if the protocol file changed since
        manifest_path.write_text(json.dumps(manifest))
    return copy


def test_unscored_questionnaire_is_said(recorded, tmp_path):
    """When the protocol named by the sessions has changed since recording, the loader does
    not trust its questionnaire: the report says so, drops Table 1 and the scale, and
    removes the Table 1 of an earlier run."""
    copy, out = _protocol_changed_since(recorded, tmp_path), tmp_path / "report"
    from study.outputs import OUTPUTS_MANIFEST

    table1 = out / "figures" / "table1_questionnaire.png"  # as an earlier, scored run left it
    table1.parent.mkdir(parents=True)
    table1.write_bytes(b"an earlier run's Table 1")
    (out / OUTPUTS_MANIFEST).write_text(json.dumps(
        {"files": ["figures/table1_questionnaire.png"]}), encoding="utf-8")
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        assert main(["report", str(copy), "--out", str(out)]) == 0
    text = " ".join(parse(out / "index.html").text)
    assert "not scored" in text and "--protocol" in text
    assert "table1" not in parse(out / "index.html").tables
    assert not table1.exists()  # the Table 1 of the earlier run no longer lies around


@pytest.mark.slow  # about 15 s, a second report
def test_the_protocol_option_scores_an_unscored_questionnaire(recorded, tmp_path):
    copy, out = _protocol_changed_since(recorded, tmp_path), tmp_path / "report"
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        assert main(["report", str(copy), "--out", str(out), "--protocol", str(PROTOCOL)]) == 0
    parsed = assert_self_contained(out / "index.html")
    assert "table1" in parsed.tables and "reliability" in parsed.tables
    assert (out / "figures" / "table1_questionnaire.png").is_file()


@pytest.mark.slow  # about 30 s; test_figures.py writes every paper figure
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_phri_figures_paper_prints_every_figure_of_the_paper(tmp_path, capsys, monkeypatch):
    """The command's wiring, with the scripted recorder standing in for the MuJoCo study
    (the real simulation runs in the slow test below)."""
    import study.simulated_studies

    calls = []

    def stand_in(design, *, participants, out, seed, jobs, **_):
        calls.append((participants, seed, jobs))
        if not any(Path(out).glob("sub-*")):
            record_sessions(Path(out), participants=participants)
        return Path(out)

    monkeypatch.setattr(study.simulated_studies, "simulate_study", stand_in)
    out = tmp_path / "paper"
    args = ["figures", "--paper", "--out", str(out), "--participants", "3", "--sim2d-runs", "3"]
    assert main(args) == 0
    assert calls == [(3, 0, 2)]
    printed = capsys.readouterr().out
    for name in PAPER_FIGURES:
        for suffix in (".png", ".pdf"):
            assert f"  {out / 'figures' / name}{suffix}\n" in printed
    assert f"report: {out / 'index.html'}" in printed
    parsed = assert_self_contained(out / "index.html")
    assert {"fig2_sim2d_optimal", "fig3_sim2d_noisy"} <= {Path(s).stem for s in parsed.images}


def test_phri_figures_paper_reports_a_stopped_simulation_in_one_line(tmp_path, capsys, monkeypatch):
    import study.simulated_studies
    from study.runner import SessionStopped

    def stops(design, **_):
        raise SessionStopped("participant P01: trial 1 was attempted 5 times")

    monkeypatch.setattr(study.simulated_studies, "simulate_study", stops)
    assert main(["figures", "--paper", "--out", str(tmp_path), "--participants", "2"]) == 1
    assert "simulated study stopped: participant P01" in capsys.readouterr().err
