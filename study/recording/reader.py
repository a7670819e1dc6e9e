"""Reads one trial recording back: the ``TrialLog`` every measure is computed from, plus
the time series it holds. A file whose writer died is salvaged record by record and
reported as incomplete; a finished file whose bytes changed since is reported as corrupt."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.records import Channel, Message, Metadata, Schema
from mcap_ros2.decoder import DecoderFactory

from study.recording.format import (
    METADATA_RECOVERY,
    METADATA_RESULT,
    METADATA_TRIAL,
    STATUS_ABORTED,
    STATUS_CORRUPT,
    STATUS_INCOMPLETE,
    TOPIC_CORRECTION,
    TOPIC_CORRECTION_TRAJECTORY,
    TOPIC_EVENTS,
    TOPIC_JOINT_STATES,
    TOPIC_PLAN,
    TOPIC_PLAN_THETA,
    TOPIC_TAU_EXT,
    TOPIC_TAU_THRESHOLDED,
    TOPIC_THETA,
    TOPIC_TRIAL_END,
    TOPIC_UPDATE,
    TOPIC_WRENCH,
    TRIAL_METADATA_DIGEST,
    TrialInfo,
    metadata_digest,
)
from study.recording.recovery import (
    CorruptRecording,
    is_corrupt,
    is_marked_incomplete,
    salvage_records,
)
from study.recording.trial_log import TrialLog
from study.robot.types import Trajectory, WeightUpdate

SERIES = ("theta", "interaction", "joint_states")

# Topics decoded for every trial (the TrialLog needs them); the rest only on request.
_LOG_TOPICS = frozenset({TOPIC_UPDATE, TOPIC_TRIAL_END, TOPIC_EVENTS,
                         TOPIC_TAU_THRESHOLDED})
_SERIES_TOPICS = {"theta": {TOPIC_THETA},
                  "interaction": {TOPIC_WRENCH, TOPIC_TAU_EXT, TOPIC_TAU_THRESHOLDED},
                  "joint_states": {TOPIC_JOINT_STATES},
                  "plans": {TOPIC_PLAN, TOPIC_PLAN_THETA},
                  "corrections": {TOPIC_CORRECTION, TOPIC_CORRECTION_TRAJECTORY}}
_WRENCH_COLUMNS = ("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z")


@dataclass(frozen=True)
class TrialRecording:
    """Everything one trial file holds.

    log: the ``TrialLog`` every measure is computed from (meta: participant, strategy, task,
    trial, status, condition, seed, familiarisation, path);
    status: 'complete', 'aborted', 'incomplete' (writer died or file marked) or 'corrupt'
    (finished by its writer, but a chunk CRC, a message index or the summary CRC fails
    since: ``salvage_error`` says which);
    complete: the writer finished the file and it carries no incomplete marker;
    salvage_error: why reading stopped early (a torn tail) or what is damaged, None for an
    intact file;
    theta: columns t, <features> (one row per /theta sample);
    interaction: t, force_x..torque_z, tau_ext_<joint>..., tau_thresholded_<joint>...;
    joint_states: t, q_<joint>..., dq_<joint>..., tau_<joint>...;
    updates: (t, WeightUpdate); plans: (t, Trajectory, theta (F,));
    corrections: (t, index, delta_q (dof,), corrected Trajectory);
    events: t, kind, detail. Frames not requested with ``series`` are empty.
    metadata: the "trial" metadata record; metadata_records: every metadata record by name
    ("trial", "trial_result", and "recovery" in a ``recover_copy``); abort_reason: why an
    aborted trial stopped.
    """

    path: Path
    info: TrialInfo
    metadata: dict[str, str]
    status: str
    complete: bool
    salvage_error: str | None
    log: TrialLog
    updates: list[tuple[float, WeightUpdate]]
    events: pd.DataFrame
    theta: pd.DataFrame = field(default_factory=pd.DataFrame)
    interaction: pd.DataFrame = field(default_factory=pd.DataFrame)
    joint_states: pd.DataFrame = field(default_factory=pd.DataFrame)
    plans: list[tuple[float, Trajectory, np.ndarray]] = field(default_factory=list)
    corrections: list[tuple[float, int, np.ndarray, Trajectory]] = field(default_factory=list)
    abort_reason: str = ""
    metadata_records: dict[str, dict[str, str]] = field(default_factory=dict)


# -- one file --------------------------------------------------------------------------------


def _seconds(ns: int, start_ns: int) -> float:
    return (ns - start_ns) / 1e9


def _trajectory(msg: object, start_ns: int) -> Trajectory:
    stamp = msg.header.stamp
    base = stamp.sec * 1_000_000_000 + stamp.nanosec - start_ns
    times = [(base + p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec) / 1e9
             for p in msg.points]
    return Trajectory(waypoints=np.array([list(p.positions) for p in msg.points], dtype=float),
                      times=np.array(times))


def _nan_list(values: Sequence[float | None]) -> np.ndarray:
    return np.array([math.nan if v is None else v for v in values], dtype=float)


def _structured(decoded: dict[str, list[tuple[int, object]]], start_ns: int, f: int,
                finished: bool, last_ns: int) -> tuple[list, pd.DataFrame, str, list, float]:
    """The JSON topics: updates, events, and the trial end (status, features, duration)."""
    updates = []
    for ns, msg in decoded[TOPIC_UPDATE]:
        u = json.loads(msg.data)
        updates.append((_seconds(ns, start_ns), WeightUpdate(
            time=u["time"], strategy=u["strategy"], theta_before=u["theta_before"],
            theta_after=u["theta_after"], delta_phi=u["delta_phi"], chosen=u["chosen"],
            scores=np.array(u["scores"], dtype=float))))
    event_rows = []
    for ns, msg in decoded[TOPIC_EVENTS]:
        e = json.loads(msg.data)
        event_rows.append((_seconds(ns, start_ns), e["kind"], e["detail"]))
    events = pd.DataFrame(event_rows, columns=["t", "kind", "detail"])
    end = decoded[TOPIC_TRIAL_END]
    payload: dict = {}
    if end:
        end_ns, end_msg = end[-1]
        payload = json.loads(end_msg.data)
        recorded_status = payload["status"]
        phis = [_nan_list(payload[k]) for k in ("phi_executed", "phi_final_plan", "phi_ideal")]
        duration = _seconds(end_ns, start_ns)
    else:
        recorded_status = STATUS_ABORTED if finished else STATUS_INCOMPLETE
        phis = [np.full(f, np.nan)] * 3
        duration = _seconds(last_ns, start_ns)
    objective = {which: {k: math.nan if v is None else float(v) for k, v in values.items()}
                 for which, values in payload.get("objective_features", {}).items()}
    return updates, events, recorded_status, (*phis, objective), duration


@dataclass(frozen=True)
class _Contents:
    """The records of one file, sorted by kind; messages in file order (the order of the
    sink calls: one writer thread, as a ``MemorySink`` keeps them)."""

    metadata: dict[str, dict[str, str]]
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    messages: list[Message]
    finished: bool
    error: str | None


def _contents(path: Path) -> _Contents:
    try:
        records, finished, error = salvage_records(path)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc}") from exc
    if error is not None and not records:
        if is_corrupt(path, error):  # finished by its writer, yet nothing reads
            raise CorruptRecording(f"{path}: corrupt ({error})")
        raise ValueError(f"{path}: not an MCAP file ({error})")
    contents = _Contents({}, {}, {}, [], finished, error)
    for record in records:
        if isinstance(record, Message):
            contents.messages.append(record)
        # The first copy of each: the summary repeats them, and a damaged summary must not
        # replace what the data section holds.
        elif isinstance(record, Channel):
            contents.channels.setdefault(record.id, record)
        elif isinstance(record, Schema):
            contents.schemas.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            contents.metadata.setdefault(record.name, dict(record.metadata))
    return contents


def _decode(path: Path, contents: _Contents, topics: set[str]
            ) -> dict[str, list[tuple[int, object]]]:
    """(log time ns, decoded message) per topic, for ``topics`` only."""
    factory = DecoderFactory()
    decoded: dict[str, list[tuple[int, object]]] = {topic: [] for topic in topics}
    decoders: dict[int, object] = {}
    for message in contents.messages:
        channel = contents.channels.get(message.channel_id)
        if channel is None or channel.topic not in topics:
            continue
        decode = decoders.get(channel.id)
        if decode is None:
            try:
                decode = factory.decoder_for(channel.message_encoding,
                                             contents.schemas.get(channel.schema_id))
            except Exception as exc:  # a schema that does not parse: name it
                raise ValueError(f"{path}: cannot read the schema of topic {channel.topic}: "
                                 f"{type(exc).__name__}: {exc}") from exc
            if decode is None:
                raise ValueError(f"{path}: cannot decode topic {channel.topic} "
                                 f"({channel.message_encoding})")
            decoders[channel.id] = decode
        try:
            decoded[channel.topic].append((message.log_time, decode(message.data)))
        except Exception as exc:  # a malformed message: name it rather than crash
            raise ValueError(f"{path}: cannot decode a {channel.topic} message at log time "
                             f"{message.log_time}: {type(exc).__name__}: {exc}") from exc
    return decoded


def _metadata_damage(metadata: dict[str, dict[str, str]]) -> str | None:
    """Why the "trial" metadata is not what the writer wrote (the digest the "trial_result"
    record keeps of it differs), or None; files without the digest are not checked."""
    recorded = metadata.get(METADATA_RESULT, {}).get(TRIAL_METADATA_DIGEST)
    if recorded is None or recorded == metadata_digest(metadata.get(METADATA_TRIAL, {})):
        return None
    return (f"CorruptRecording: the trial metadata differs from what its writer recorded "
            f"({TRIAL_METADATA_DIGEST} {recorded[:12]}...)")


def _abort_reason(metadata: dict[str, dict[str, str]], events: pd.DataFrame) -> str:
    """The recorder's own reason, else the last event that is not the start (the trial
    loop reports e.g. a safety stop as an event, then ends the trial as aborted)."""
    reason = metadata.get(METADATA_RESULT, {}).get("reason", "")
    later = events[events["kind"] != "start"]
    if not reason and len(later):
        kind, detail = later.iloc[-1][["kind", "detail"]]
        reason = f"{kind}: {detail}" if detail and kind != "abort" else (detail or kind)
    return reason


def _check_sizes(path: Path, topic: str, messages: list[tuple[int, object]],
                 fields: dict[str, int]) -> None:
    """Every message of ``topic`` has ``fields[name]`` values in each named array (one per
    feature or joint of the trial's metadata): a message of another length is refused
    rather than padded or cut into the table's columns."""
    for ns, message in messages:
        for name, size in fields.items():
            got = len(getattr(message, name))
            if got != size:
                raise ValueError(f"{path}: a {topic} message at log time {ns} has {got} "
                                 f"values in {name}, expected {size}")


def _series(wanted: set[str], decoded: dict[str, list[tuple[int, object]]], info: TrialInfo,
            start_ns: int, finished: bool, path: Path) -> dict[str, object]:
    """The time series requested in ``wanted`` as frames (see ``TrialRecording``)."""
    features, joints = info.feature_names, info.joint_names
    frames: dict[str, object] = {}
    if "theta" in wanted:
        _check_sizes(path, TOPIC_THETA, decoded[TOPIC_THETA], {"data": len(features)})
        frames["theta"] = pd.DataFrame(
            [(_seconds(ns, start_ns), *m.data) for ns, m in decoded[TOPIC_THETA]],
            columns=["t", *features])
    if "interaction" in wanted:
        wrench, ext = decoded[TOPIC_WRENCH], decoded[TOPIC_TAU_EXT]
        tau_thr = decoded[TOPIC_TAU_THRESHOLDED]
        for topic, messages in ((TOPIC_TAU_EXT, ext), (TOPIC_TAU_THRESHOLDED, tau_thr)):
            _check_sizes(path, topic, messages, {"effort": len(joints)})
        counts = (len(wrench), len(ext), len(tau_thr))
        if finished and len(set(counts)) > 1:
            raise ValueError(f"{path}: interaction topics have different sample counts "
                             f"{counts}")
        n = min(counts)  # a torn tail can cut between the three messages of one sample
        rows = [(_seconds(ns, start_ns), w.wrench.force.x, w.wrench.force.y, w.wrench.force.z,
                 w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z, *e.effort, *h.effort)
                for (ns, w), (_, e), (_, h) in zip(wrench[:n], ext[:n], tau_thr[:n],
                                                     strict=True)]
        frames["interaction"] = pd.DataFrame(rows, columns=[
            "t", *_WRENCH_COLUMNS, *(f"tau_ext_{j}" for j in joints),
            *(f"tau_thresholded_{j}" for j in joints)])
    if "joint_states" in wanted:
        _check_sizes(path, TOPIC_JOINT_STATES, decoded[TOPIC_JOINT_STATES],
                     dict.fromkeys(("position", "velocity", "effort"), len(joints)))
        frames["joint_states"] = pd.DataFrame(
            [(_seconds(ns, start_ns), *m.position, *m.velocity, *m.effort)
             for ns, m in decoded[TOPIC_JOINT_STATES]],
            columns=["t", *(f"q_{j}" for j in joints), *(f"dq_{j}" for j in joints),
                     *(f"tau_{j}" for j in joints)])
    if "plans" in wanted:
        thetas = {ns: np.array(m.data) for ns, m in decoded[TOPIC_PLAN_THETA]}
        frames["plans"] = [(_seconds(ns, start_ns), _trajectory(m, start_ns),
                            thetas.get(ns, np.full(len(features), np.nan)))
                           for ns, m in decoded[TOPIC_PLAN]]
    if "corrections" in wanted:
        corrected = decoded[TOPIC_CORRECTION_TRAJECTORY]
        frames["corrections"] = [
            (_seconds(ns, start_ns), int(c["index"]), np.array(c["delta_q"], dtype=float),
             _trajectory(traj, start_ns))
            for (ns, m), (_, traj) in zip(decoded[TOPIC_CORRECTION], corrected, strict=True)
            for c in [json.loads(m.data)]]
    return frames


def read_recording(path: str | Path, *, series: Iterable[str] = SERIES) -> TrialRecording:
    """Read one trial file (finished or salvaged). ``series``: which of "theta",
    "interaction", "joint_states", "plans", "corrections" to decode besides the log.

    A file is untrusted input: whatever its records hold, the result is a recording or a
    ``ValueError`` naming the file (``CorruptRecording`` when its bytes changed since its
    writer finished it), never another exception."""
    path = Path(path)
    wanted = set(series)
    unknown = wanted - set(_SERIES_TOPICS)
    if unknown:
        raise ValueError(f"unknown series {sorted(unknown)}; choose from {list(_SERIES_TOPICS)}")
    try:
        return _read_recording(path, wanted)
    except CorruptRecording:
        raise
    except Exception as exc:  # a record of the wrong shape, wherever it is decoded
        if isinstance(exc, ValueError) and str(path) in str(exc):
            raise
        raise ValueError(f"{path}: a record does not read as a trial recording "
                         f"({type(exc).__name__}: {exc})") from exc


def _read_recording(path: Path, wanted: set[str]) -> TrialRecording:
    contents = _contents(path)
    if METADATA_TRIAL not in contents.metadata:
        raise ValueError(f"{path}: no '{METADATA_TRIAL}' metadata record: not a phri-study "
                         "trial recording")
    meta = contents.metadata[METADATA_TRIAL]
    try:
        info = TrialInfo.from_metadata(meta)
        start_ns = int(meta["start_time_ns"])
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{path}: trial metadata: {exc}") from exc
    decoded = _decode(path, contents, set(_LOG_TOPICS).union(
        *(_SERIES_TOPICS[s] for s in wanted)))
    f = len(info.feature_names)
    try:
        updates, events, recorded_status, phis, duration = _structured(
            decoded, start_ns, f, contents.finished,
            max((m.log_time for m in contents.messages), default=start_ns))
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: a JSON record lacks or mistypes {exc}") from exc
    error = contents.error or _metadata_damage(contents.metadata)
    complete = (error is None and contents.finished and not is_marked_incomplete(path)
                and METADATA_RECOVERY not in contents.metadata)
    status = (recorded_status if complete
              else STATUS_CORRUPT if is_corrupt(path, error) else STATUS_INCOMPLETE)
    tau_thr = decoded[TOPIC_TAU_THRESHOLDED]
    log = TrialLog(
        feature_names=info.feature_names, theta_star=info.theta_star, theta0=info.theta0,
        update_times=np.array([u.time for _, u in updates]),  # the learner's own clock
        thetas=np.array([u.theta_after for _, u in updates]).reshape(-1, f),
        interaction_times=np.array([_seconds(ns, start_ns) for ns, _ in tau_thr]),
        interaction_torques=np.array([list(m.effort) for _, m in tau_thr],
                                     dtype=float).reshape(-1, len(info.joint_names)),
        sample_period=info.sample_period, phi_executed=phis[0], phi_final_plan=phis[1],
        phi_ideal=phis[2], duration=duration,
        meta={"participant": info.participant, "strategy": info.strategy, "task": info.task,
              "trial": info.trial, "status": status, "condition": info.condition,
              "seed": info.seed, "familiarisation": info.familiarisation, "path": str(path),
              "protocol_sha256": info.protocol_sha256,
              "package_version": meta.get("package_version", ""),
              # {"executed" | "final_plan" | "ideal": {feature: value}}, fixed features
              # included, when the recorder was given them (imported trials); else {}
              "objective_features": phis[3],
              "extra": dict(info.extra)},  # the trial metadata beyond TrialInfo's keys
    )
    return TrialRecording(
        path=path, info=info, metadata=meta, status=status, complete=complete,
        salvage_error=error, log=log, updates=updates, events=events,
        abort_reason=_abort_reason(contents.metadata, events) if status == STATUS_ABORTED
        else "", metadata_records=contents.metadata,
        **_series(wanted, decoded, info, start_ns, contents.finished, path))


def read_trial(path: str | Path) -> TrialLog:
    """The ``TrialLog`` of one trial file; a salvaged file has meta['status'] 'incomplete'."""
    return read_recording(path, series=()).log


