"""Fuzzing what the analysis reads from a sessions folder: trial recordings (MCAP) and
``answers.tsv``. Random mutations of real files give a result or a ValueError naming the
file, never another exception:

- the bytes of a finished recording (flips, cuts, inserted and repeated ranges), which the
  chunk CRCs mostly catch;
- its records, rewritten into a valid MCAP (so every CRC holds): message payloads cut,
  flipped or replaced (JSON of any shape on the JSON topics), metadata values and keys,
  schemas and channels changed, which reaches every decoder behind the CRCs;
- the cells and lines of answers.tsv.

Fast by default (derandomised, for CI); ``pytest -m slow`` runs many more random cases.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from study.recording.cdr import encode_string
from study.recording.reader import SERIES, TrialRecording, read_recording
from study.recording.recovery import copy_records, salvage_records
from study.recording.sessions import read_answers

FAST = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])
MANY = settings(max_examples=3000, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])
ALL_SERIES = (*SERIES, "plans", "corrections")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
from report_sessions import record_sessions  # noqa: E402  (real sessions, fast)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[bytes, list, str]:
    """A real trial file (bytes and records) and a real answers.tsv (text)."""
    root = tmp_path_factory.mktemp("sessions")
    record_sessions(root, participants=1)
    trial = sorted((root / "sub-P01").glob("trial-01_*.mcap"))[0]
    records, finished, error = salvage_records(trial)
    assert finished and error is None
    return trial.read_bytes(), records, (root / "sub-P01" / "answers.tsv").read_text()


def _read_or_refuse(path: Path) -> None:
    try:
        recording = read_recording(path, series=ALL_SERIES)
    except (ValueError, FileNotFoundError) as error:
        assert str(path) in str(error), error
        event("refused")
        return
    assert isinstance(recording, TrialRecording)
    event(f"read: {recording.status}")


# -- bytes -------------------------------------------------------------------------------------


@st.composite
def byte_mutations(draw, size: int) -> list[tuple[str, int, int, bytes]]:
    return draw(st.lists(st.tuples(
        st.sampled_from(["flip", "cut", "truncate", "insert", "repeat"]),
        st.integers(0, size - 1), st.integers(1, 64), st.binary(min_size=1, max_size=16)),
        min_size=1, max_size=3))


def _apply_bytes(data: bytes, mutations) -> bytes:
    raw = bytearray(data)
    for action, position, length, payload in mutations:
        position = min(position, max(len(raw) - 1, 0))
        if action == "flip" and raw:
            raw[position] ^= payload[0] or 0xFF
        elif action == "cut":
            del raw[position:position + length]
        elif action == "truncate":
            del raw[position:]
        elif action == "insert":
            raw[position:position] = payload
        else:
            raw[position:position] = raw[position:position + length]
    return bytes(raw)


def _check_bytes(recorded, tmp_path_factory, data) -> None:
    original, _, _ = recorded
    mutations = data.draw(byte_mutations(len(original)))
    path = tmp_path_factory.mktemp("mcap") / "trial.mcap"
    path.write_bytes(_apply_bytes(original, mutations))
    _read_or_refuse(path)


@FAST
@given(data=st.data())
def test_mutated_recording_bytes(recorded, tmp_path_factory, data):
    _check_bytes(recorded, tmp_path_factory, data)


# -- records behind valid CRCs -----------------------------------------------------------------

json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(),
              st.text(max_size=6)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(
                                ["kind", "detail", "status", "time", "theta_before",
                                 "theta_after", "scores", "chosen", "strategy", "delta_phi",
                                 "phi_executed", "phi_final_plan", "phi_ideal", "index",
                                 "delta_q", "objective_features", "x"]), inner, max_size=6)),
    max_leaves=10)


@st.composite
def payloads(draw, data: bytes) -> bytes:
    action = draw(st.sampled_from(["cut", "flip", "random", "json", "empty"]))
    if action == "cut":
        return data[:draw(st.integers(0, max(len(data) - 1, 0)))]
    if action == "flip" and data:
        position = draw(st.integers(0, len(data) - 1))
        return data[:position] + bytes([data[position] ^ draw(st.integers(1, 255))]) \
            + data[position + 1:]
    if action == "json":
        return encode_string(json.dumps(draw(json_values)))
    if action == "empty":
        return b""
    return draw(st.binary(max_size=64))


@st.composite
def record_mutations(draw, records: list) -> list:
    records = list(records)
    indices = [i for i, r in enumerate(records)
               if isinstance(r, Message | Metadata | Schema | Channel)]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.sampled_from(indices))
        record = records[i]
        if isinstance(record, Message):
            records[i] = Message(channel_id=record.channel_id, sequence=record.sequence,
                                 log_time=draw(st.sampled_from(
                                     [record.log_time, 0, 2**63 - 1, record.log_time + 1])),
                                 publish_time=record.publish_time,
                                 data=draw(payloads(record.data)))
        elif isinstance(record, Metadata):
            values = dict(record.metadata)
            key = draw(st.sampled_from(sorted(values) or ["x"]))
            if draw(st.booleans()):
                values.pop(key, None)
            else:
                values[key] = draw(st.one_of(st.text(max_size=8), json_values.map(json.dumps)))
            records[i] = Metadata(name=record.name, metadata=values)
        elif isinstance(record, Schema):
            records[i] = Schema(id=record.id, name=record.name, encoding=record.encoding,
                                data=draw(payloads(record.data)))
        else:
            records[i] = Channel(id=record.id, schema_id=draw(st.sampled_from(
                [record.schema_id, 0, 999])), topic=record.topic,
                message_encoding=draw(st.sampled_from([record.message_encoding, "json", ""])),
                metadata=dict(record.metadata))
    if draw(st.booleans()):  # a record dropped altogether
        del records[draw(st.sampled_from(indices))]
    return records


def _write_records(path: Path, records: list) -> None:
    """A valid MCAP (every CRC right) holding ``records``."""
    with path.open("wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="fuzz")
        copy_records(writer, records)
        writer.finish()


def _check_records(recorded, tmp_path_factory, data) -> None:
    _, records, _ = recorded
    path = tmp_path_factory.mktemp("mcap") / "trial.mcap"
    _write_records(path, data.draw(record_mutations(records)))
    _read_or_refuse(path)


def test_an_unmutated_rewrite_reads_as_the_original(recorded, tmp_path):
    _, records, _ = recorded
    path = tmp_path / "same.mcap"
    _write_records(path, records)
    recording = read_recording(path)
    assert recording.status == "complete" and len(recording.log.thetas) > 0


def test_a_joint_state_of_the_wrong_width_is_refused(recorded, tmp_path):
    # a well-formed JointState with 6 positions in a 7-joint trial: refused with its topic
    # and log time, not padded with NaN into the table (what pandas does, and deprecates)
    from study.recording.cdr import encode_joint_state
    from study.recording.format import TOPIC_JOINT_STATES

    _, records, _ = recorded
    channel = next(r.id for r in records
                   if isinstance(r, Channel) and r.topic == TOPIC_JOINT_STATES)
    k = next(i for i, r in enumerate(records)
             if isinstance(r, Message) and r.channel_id == channel)
    message = records[k]
    names = [f"j{i}" for i in range(7)]
    bad = encode_joint_state(message.log_time, "", names, [0.0] * 6, [0.0] * 7, [0.0] * 7)
    path = tmp_path / "narrow.mcap"
    _write_records(path, [*records[:k], Message(
        channel_id=channel, sequence=message.sequence, log_time=message.log_time,
        publish_time=message.publish_time, data=bad), *records[k + 1:]])
    with pytest.raises(ValueError, match=f"{path}: a {TOPIC_JOINT_STATES} message at log "
                                         f"time {message.log_time} has 6 values in "
                                         "position, expected 7"):
        read_recording(path, series=ALL_SERIES)


@FAST
@given(data=st.data())
def test_mutated_recording_records(recorded, tmp_path_factory, data):
    _check_records(recorded, tmp_path_factory, data)


# -- answers.tsv -------------------------------------------------------------------------------

tsv_cells = st.one_of(st.sampled_from(["", "8", "-1", "3.5", "x", "P02", "Q11", "true", "\t",
                                       "1\n2", '"', "all_at_once", "one_feature"]),
                      st.text(max_size=5))


@st.composite
def mutated_answers(draw, text: str) -> str:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        if not lines:
            break
        row = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["cell", "cell", "drop", "copy", "truncate"]))
        fields = lines[row].split("\t")
        if action == "cell":
            fields[draw(st.integers(0, len(fields) - 1))] = draw(tsv_cells)
            lines[row] = "\t".join(fields)
        elif action == "drop" and len(lines) > 1:
            del lines[row]
        elif action == "copy":
            lines.insert(row, lines[row])
        elif action == "truncate":
            lines = lines[:row]
    return "\n".join(lines) + "\n"


def _check_answers(recorded, tmp_path_factory, data) -> None:
    _, _, text = recorded
    folder = tmp_path_factory.mktemp("sub-P01")
    path = folder / "answers.tsv"
    path.write_bytes(data.draw(mutated_answers(text)).encode("utf-8", "surrogatepass"))
    try:
        answers = read_answers(folder)
    except ValueError as error:
        assert str(path) in str(error), error
        event("refused")
        return
    assert isinstance(answers, pd.DataFrame)
    event("read")


@FAST
@given(data=st.data())
def test_mutated_answers_tsv(recorded, tmp_path_factory, data):
    _check_answers(recorded, tmp_path_factory, data)


# -- many more, behind the slow marker ---------------------------------------------------------


@pytest.mark.slow
@MANY
@given(data=st.data())
def test_mutated_recording_bytes_many(recorded, tmp_path_factory, data):
    _check_bytes(recorded, tmp_path_factory, data)


@pytest.mark.slow
@MANY
@given(data=st.data())
def test_mutated_recording_records_many(recorded, tmp_path_factory, data):
    _check_records(recorded, tmp_path_factory, data)


@pytest.mark.slow
@MANY
@given(data=st.data())
def test_mutated_answers_tsv_many(recorded, tmp_path_factory, data):
    _check_answers(recorded, tmp_path_factory, data)
