"""A real ``phri session run`` subprocess killed with SIGKILL in the middle of a trial:
everything flushed stays readable, ``phri session resume`` keeps the unfinished file
(marked incomplete) and completes the session with every other trial intact."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader

from study.recording.recovery import has_footer, is_complete

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocol" / "hri2018.toml"


def _phri(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "phri", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def _manifest(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "session.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _salvage(path: Path) -> dict[str, int]:
    """Messages per topic read record by record (no summary needed)."""
    counts: dict[str, int] = {}
    with path.open("rb") as stream:
        reader = NonSeekingReader(stream, validate_crcs=True)
        try:
            for _schema, channel, _message in reader.iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        except Exception:  # the torn end of a killed writer's last chunk
            pass
    return counts


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow  # about 20 s; test_study_simulate.py resumes a terminated study
def test_sigkill_mid_trial_then_resume(tmp_path):
    # A shorter study keeps the test short: one trial per condition, 10 s trials.
    protocol = tmp_path / "crash.toml"
    text = PROTOCOL.read_text()
    for old, new in (("trials_per_condition = 2", "trials_per_condition = 1"),
                     ("horizon = 20.0", "horizon = 10.0")):
        assert old in text
        text = text.replace(old, new)
    protocol.write_text(text)
    sessions = tmp_path / "sessions"
    folder = sessions / "sub-P01"
    child = _phri("session", "run", "--protocol", str(protocol), "--participant", "P01",
                  "--sessions", str(sessions), "--no-console", "--pace", "4",
                  "--max-attempts", "20")
    seen, flushed = None, {}
    try:
        # Kill once an experimental trial's attempt is running and its file already holds
        # more than half a second of samples (read while it is being written).
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and child.poll() is None:
            manifest = _manifest(folder) or {}
            running = [(t["index"], t["attempts"][-1]["file"]) for t in
                       manifest.get("trials", []) if t["index"] >= 1
                       and t["status"] == "running"]
            if running and (folder / running[0][1]).exists():
                counts = _salvage(folder / running[0][1])
                if counts.get("/joint_states", 0) >= 50:
                    seen, flushed = running[0], counts
                    child.send_signal(signal.SIGKILL)
                    break
            time.sleep(0.1)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL, child.stderr.read()
    manifest = _manifest(folder)
    victim = manifest["trials"][seen[0]]
    assert victim["status"] == "running" and victim["attempts"][-1]["file"] == seen[1]
    done_before = {t["attempts"][-1]["file"]: _sha(folder / t["attempts"][-1]["file"])
                   for t in manifest["trials"] if t["status"] == "complete"}
    assert done_before, "the familiarisation trial finished before the kill"

    torn = folder / victim["attempts"][-1]["file"]
    assert torn.exists() and not has_footer(torn)
    salvaged = _salvage(torn)
    # Everything that was readable before the kill is still there (and possibly more).
    assert all(salvaged.get(topic, 0) >= n for topic, n in flushed.items())
    assert salvaged.get("/events", 0) >= 1  # the start event (synced at once)

    resume = _phri("session", "resume", "P01", "--sessions", str(sessions), "--no-console",
                   "--max-attempts", "20")
    out, err = resume.communicate(timeout=120)
    assert resume.returncode == 0, err
    assert "session complete" in out

    manifest = _manifest(folder)
    assert manifest["status"] == "complete"
    entry = manifest["trials"][victim["index"]]
    statuses = [a["status"] for a in entry["attempts"]]
    assert statuses[0] == "incomplete" and statuses[-1] == "complete"
    kept = folder / entry["attempts"][0]["file"]
    assert kept.name.endswith(".incomplete.mcap") and kept.exists()
    assert _salvage(kept) == salvaged  # nothing lost, nothing rewritten
    copy = folder / entry["attempts"][0]["recovered_copy"]
    with copy.open("rb") as stream:  # a finished copy: seekable readers open it
        counts = make_reader(stream).get_summary().statistics.channel_message_counts
    assert sum(counts.values()) == sum(salvaged.values())
    # Every other trial: finished files, the ones from before the crash byte-identical.
    for name, digest in done_before.items():
        assert _sha(folder / name) == digest
    for trial in manifest["trials"]:
        final = folder / trial["attempts"][-1]["file"]
        assert trial["status"] == "complete" and is_complete(final)
        with final.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        assert summary.statistics.channel_message_counts
    answers = (folder / "answers.tsv").read_text().splitlines()
    assert len(answers) == 1 + 10 * 4
