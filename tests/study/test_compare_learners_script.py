"""scripts/compare_learners.py keeps an existing study only if it was run with the protocol
file it is given: a study of another version is refused, and left as it was."""

from __future__ import annotations

import sys
from pathlib import Path

from study.design import load_design
from study.provenance import source_sha256
from study.recording.sessions import Session

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocol" / "hri2018-learners.toml"


def _study(folder: Path, sha256s: list[str]) -> None:
    design = load_design(PROTOCOL)
    folder.mkdir(parents=True)
    (folder / "participants.tsv").write_text("participant_id\n")
    for index, sha256 in enumerate(sha256s):
        sub = folder / f"sub-P{index + 1:02d}"
        sub.mkdir()
        session = Session.new(sub, participant_id=f"P{index + 1:02d}", design=design,
                              participant_index=index, entropy=(0, index))
        session.manifest["protocol"]["sha256"] = sha256
        session.save()


def test_stale_sessions_names_the_participants_run_with_another_protocol(tmp_path,
                                                                          load_script):
    module = load_script("compare_learners")
    current = load_design(PROTOCOL).sha256
    _study(tmp_path / "s", [current, "0" * 64, current])
    stale = module._stale_sessions(tmp_path / "s", current)
    assert stale == [str(tmp_path / "s" / "sub-P02" / "session.json")]
    assert module._stale_sessions(tmp_path / "s", "0" * 64) == [
        str(tmp_path / "s" / f"sub-P0{i}" / "session.json") for i in (1, 3)]


def test_a_study_of_another_protocol_version_is_refused_and_kept(tmp_path, monkeypatch,
                                                                  capsys, load_script):
    module = load_script("compare_learners")
    monkeypatch.setattr(module, "ROOT", tmp_path)
    sessions = tmp_path / "sessions" / f"{load_design(PROTOCOL).name}-seed7"
    _study(sessions, ["0" * 64])
    before = sorted(p.relative_to(sessions) for p in sessions.rglob("*"))
    calls = []
    monkeypatch.setattr(module, "_phri", lambda *args: calls.append(args))
    monkeypatch.setattr(sys, "argv", ["compare_learners.py", "--seed", "7",
                                      "--protocol", str(PROTOCOL)])
    assert module.main() == 2
    assert calls == []  # neither simulated nor analysed
    assert "another version" in capsys.readouterr().err
    assert sorted(p.relative_to(sessions) for p in sessions.rglob("*")) == before


def test_a_study_run_by_other_code_is_stale(tmp_path, load_script):
    module = load_script("compare_learners")
    current = load_design(PROTOCOL).sha256
    _study(tmp_path / "s", [current, current, current])
    assert module._stale_sessions(tmp_path / "s", current) == []
    # P02 was started before a change of the code; P03 resumed after one (an attempt)
    second = Session.load(tmp_path / "s" / "sub-P02")
    second.manifest["software_sha256"] = "1" * 64
    second.save()
    third = Session.load(tmp_path / "s" / "sub-P03")
    third.manifest["trials"][0]["attempts"].append(
        {"attempt": 1, "file": "x.mcap", "seed": 1, "status": "complete",
         "started": "2026-01-01T00:00:00+00:00", "software_sha256": "2" * 64})
    third.save()
    assert module._stale_sessions(tmp_path / "s", current) == [
        str(tmp_path / "s" / f"sub-P0{i}" / "session.json") for i in (2, 3)]
    assert third.software_sha256s() == {source_sha256(), "2" * 64}


def test_the_source_fingerprint_follows_the_code(tmp_path, monkeypatch):
    import study.provenance as provenance

    fake = tmp_path / "study"
    (fake / "humans").mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "humans" / "people.toml").write_text("a = 1\n")

    class Spec:
        origin = str(fake / "__init__.py")

    monkeypatch.setattr(provenance, "PACKAGES", ("study",))
    monkeypatch.setattr(provenance.importlib.util, "find_spec", lambda name: Spec)

    def fingerprint() -> str:
        provenance.source_sha256.cache_clear()
        return provenance.source_sha256()

    try:
        first = fingerprint()
        (fake / "notes.txt").write_text("not source")
        assert fingerprint() == first
        (fake / "humans" / "people.toml").write_text("a = 2\n")  # a population's number
        second = fingerprint()
        assert second != first
        (fake / "humans" / "people.toml").rename(fake / "people.toml")  # same bytes, moved
        assert fingerprint() not in (first, second)
    finally:
        provenance.source_sha256.cache_clear()
