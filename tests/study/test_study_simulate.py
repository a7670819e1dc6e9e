"""Simulated studies through the real runner, arm, recorder: parallel workers give the same
recorded numbers as one worker, and another seed gives other numbers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from study.design import load_design
from study.recording.sessions import read_tsv
from study.simulated_studies import simulate_study

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocol" / "hri2018.toml"


def _short_protocol(tmp_path: Path) -> Path:
    """The study shortened for a test: one trial per condition, an 8 s horizon, no
    familiarisation trial."""
    text = PROTOCOL.read_text()
    for old, new in (("trials_per_condition = 2", "trials_per_condition = 1"),
                     ("horizon = 20.0", "horizon = 8.0"),
                     ("trials = 1", "trials = 0")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def _numbers(out: Path) -> dict[str, object]:
    """Every recorded number that must not depend on scheduling: per trial file, the theta
    stream, the update payloads and the trial end; the answers; the manifests' seeds."""
    numbers: dict[str, object] = {}
    for path in sorted(out.glob("sub-*/*.mcap")):
        topics = ("/theta", "/update", "/trial_end")
        rows = []
        with path.open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages(topics=topics):
                rows.append((channel.topic, message.log_time,
                             list(msg.data) if channel.topic == "/theta" else msg.data))
        start = rows[0][1] if rows else 0
        numbers[f"{path.parent.name}/{path.name}"] = [(t, n - start, d) for t, n, d in rows]
    for path in sorted(out.glob("sub-*/answers.tsv")):
        numbers[str(path.relative_to(out))] = [(r["position"], r["item"], r["response"])
                                               for r in read_tsv(path)]
    for path in sorted(out.glob("sub-*/session.json")):
        manifest = json.loads(path.read_text())
        numbers[str(path.relative_to(out))] = [
            (t["index"], [(a["seed"], a["status"]) for a in t["attempts"]])
            for t in manifest["trials"]]
    return numbers


@pytest.fixture(scope="module")
def short_design(tmp_path_factory):
    return load_design(_short_protocol(tmp_path_factory.mktemp("protocol")))


def test_parallel_study_is_reproducible(tmp_path, short_design):
    # Two worker processes against one in-process run: the numbers must not depend on
    # which process ran which participant, nor in which order.
    a = simulate_study(short_design, participants=2, out=tmp_path / "a", seed=3, jobs=2,
                       progress=False, max_attempts=20)
    b = simulate_study(short_design, participants=2, out=tmp_path / "b", seed=3, jobs=1,
                       progress=False, max_attempts=20)
    numbers_a, numbers_b = _numbers(a), _numbers(b)
    assert len([k for k in numbers_a if k.endswith(".mcap")]) >= 8
    assert numbers_a == numbers_b
    rows = read_tsv(a / "participants.tsv")
    assert sorted((r["participant_id"], r["status"]) for r in rows) == [
        ("P01", "complete"), ("P02", "complete")]
    # Running again into the same folder keeps the finished sessions untouched.
    before = {p: p.stat().st_mtime_ns for p in a.rglob("*.mcap")}
    simulate_study(short_design, participants=2, out=a, seed=3, jobs=1, progress=False)
    assert {p: p.stat().st_mtime_ns for p in a.rglob("*.mcap")} == before
    # ... and refuses to mix seeds in one folder.
    with pytest.raises(ValueError, match="entropy"):
        simulate_study(short_design, participants=1, out=a, seed=4, jobs=1, progress=False)
    # Another seed gives the same participant other numbers (so the equality above is not
    # that of a run that ignores its seed).
    c = simulate_study(short_design, participants=1, out=tmp_path / "c", seed=4, jobs=1,
                       progress=False, max_attempts=20)
    first = {k: v for k, v in numbers_a.items() if k.startswith("sub-P01")}
    other = {k: v for k, v in _numbers(c).items() if k.startswith("sub-P01")}
    assert first.keys() == other.keys() and first != other


def _children(pid: int) -> set[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # gone meanwhile
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow  # about 40 s; test_session_faults.py's SIGTERM test covers one session
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_a_terminated_parallel_study_leaves_no_worker_and_resumes(tmp_path):
    # `kill` on `phri simulate --jobs 2`: its workers stop too (before, they went on
    # writing into the study on their own, and a worker took the next participant), every
    # trial file is finished as complete or aborted, and the same command afterwards
    # completes the study.
    protocol, out = _short_protocol(tmp_path), tmp_path / "study"
    command = [str(Path(sys.executable).with_name("phri")), "simulate", "--protocol",
               str(protocol), "--participants", "3", "--seed", "5", "--jobs", "2",
               "--out", str(out), "--no-progress"]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    workers: set[int] = set()
    while not list(out.glob("sub-*/*.mcap")) and time.monotonic() < deadline:
        workers |= _children(run.pid)
        time.sleep(0.05)
    assert run.poll() is None, "the study ended before a trial was recorded"
    workers |= _children(run.pid)
    run.send_signal(signal.SIGTERM)
    _, stderr = run.communicate(timeout=300)
    assert run.returncode == 143 and "resume" in stderr
    time.sleep(1.0)
    assert workers and not [pid for pid in workers if _alive(pid)]
    attempts = {manifest.parent.name: [a["status"] for t in json.loads(
        manifest.read_text())["trials"] for a in t["attempts"]]
        for manifest in out.glob("sub-*/session.json")}
    statuses = [status for each in attempts.values() for status in each]
    # the running trials were stopped (not left to finish) and closed as aborted, and the
    # third participant, queued for a worker, never started
    assert set(statuses) <= {"complete", "aborted"} and "aborted" in statuses, attempts
    assert not attempts.get("sub-P03"), attempts
    subprocess.run(command, env=env, check=True, capture_output=True, timeout=600)
    rows = read_tsv(out / "participants.tsv")
    assert sorted((r["participant_id"], r["status"]) for r in rows) == [
        ("P01", "complete"), ("P02", "complete"), ("P03", "complete")]
