"""The on-disk layout of recorded sessions and the session manifest that makes resume work.

``<root>/participants.tsv`` lists every participant; ``<root>/sub-<id>/`` holds one MCAP per
trial attempt, ``answers.tsv`` and ``session.json``. Existing data is never overwritten.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import fcntl
import io
import json
import os
import re
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from study import __version__
from study.conditions import Condition
from study.design import StudyDesign
from study.provenance import source_sha256
from study.questionnaire.items import Questionnaire
from study.recording.delimited import read_delimited
from study.recording.format import (
    STATUS_COMPLETE,
    STATUS_IMPORTED,
    STATUS_INCOMPLETE,
    STATUS_RUNNING,
    TRIAL_STATUSES,
)
from study.recording.recovery import has_footer, mark_incomplete, recover_copy
from study.schedule import TrialSlot, schedule_for, schedule_row, trial_plan

SESSION_FORMAT = "phri-session/1"
MANIFEST_NAME = "session.json"
ANSWERS_NAME = "answers.tsv"
PARTICIPANTS_NAME = "participants.tsv"
# flock()ed for a session's life by the one process that runs it; the kernel releases the
# lock when that process ends in any way (SIGKILL included), so a lock is never stale.
LOCK_NAME = ".session.lock"
# BIDS-style sidecars describing every column of participants.tsv and answers.tsv
PARTICIPANTS_SIDECAR_NAME = "participants.json"
ANSWERS_SIDECAR_NAME = "answers.json"

PARTICIPANTS_SIDECAR: dict[str, dict] = {
    "participant_id": {"Description": "Pseudonymous participant label (letters and digits); "
                                      "the participant's folder is sub-<label>"},
    "participant_index": {"Description": "0-based index of the participant in the study; it "
                                         "picks the counterbalancing row and seeds the "
                                         "participant's random draws"},
    "date": {"Description": "Calendar date the participant was registered (YYYY-MM-DD)"},
    "schedule_row": {"Description": "Row of the counterbalancing design (balanced Latin "
                                    "square) giving the order of the conditions"},
    "status": {"Description": "State of the participant's session",
               "Levels": {"in_progress": "trials or questionnaires remain",
                          "complete": "every trial and questionnaire is recorded",
                          "imported": "converted from another lab's recordings"}},
}

ANSWER_SIDECAR: dict[str, dict] = {
    "participant_id": PARTICIPANTS_SIDECAR["participant_id"],
    "position": {"Description": "Place of the condition in the participant's order "
                                "(1-based) after which the questionnaire was answered"},
    "strategy": {"Description": "Learning strategy of the condition (the robot's learner)"},
    "task": {"Description": "Task of the condition (which features start out wrong)"},
    "item": {"Description": "Questionnaire item id, as in the protocol file"},
    "scale": {"Description": "Scale the item belongs to"},
    "reverse": {"Description": "Whether the item is negatively worded (scored 8 - response)",
                "Levels": {"true": "reverse-coded", "false": "scored as answered"}},
    "response": {"Description": "The participant's answer, raw (not reverse-coded), on the "
                                "protocol's 1-7 agreement scale", "Units": "Likert point"},
    "source": {"Description": "How the answer was obtained (typed at the terminal, "
                              "imported from a file, or a simulated participant's model)"},
    "answered_at": {"Description": "When the answer was saved (ISO 8601, UTC)"},
}
PARTICIPANT_COLUMNS = ("participant_id", "participant_index", "date", "schedule_row", "status")
ANSWER_COLUMNS = ("participant_id", "position", "strategy", "task", "item", "scale", "reverse",
                  "response", "source", "answered_at")
_ID_PATTERN = re.compile(r"[A-Za-z0-9]{1,32}")


def check_participant_id(participant_id: str) -> str:
    """Pseudonymous ids are letters and digits only (BIDS ``sub-<label>``), e.g. ``P01``; the
    whole id must match (``"P01\\n"`` is refused, not read as ``P01``)."""
    if not isinstance(participant_id, str) or not _ID_PATTERN.fullmatch(participant_id):
        raise ValueError(f"participant id {participant_id!r}: use 1-32 letters and digits "
                         "(a pseudonym such as P01, never a name)")
    return participant_id


class ParticipantBusy(FileExistsError):
    """Another process holds the participant's session (``Session.locked``)."""


def now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` so that ``path`` holds either the old or the new content, never a
    mix: temp file in the same directory, fsync, os.replace, fsync of the directory."""
    path = Path(path)
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def write_sidecar(path: Path, columns: Mapping[str, dict]) -> None:
    """A JSON sidecar describing a TSV's columns, written atomically unless the same text
    is already there."""
    text = json.dumps(columns, indent=2, ensure_ascii=False) + "\n"
    if not (path.exists() and path.read_text(encoding="utf-8") == text):
        atomic_write_text(path, text)


def _tsv(rows: Sequence[Mapping[str, object]], columns: Sequence[str]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), delimiter="\t",
                            lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: row.get(c, "") for c in columns})
    return buffer.getvalue()


def read_tsv(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle, delimiter="\t"))


@dataclass(frozen=True)
class SessionStore:
    """A ``sessions/`` directory. Safe for several processes at once (one lock file guards
    ``participants.tsv``)."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def participants_path(self) -> Path:
        return self.root / PARTICIPANTS_NAME

    def participant_dir(self, participant_id: str) -> Path:
        return self.root / f"sub-{check_participant_id(participant_id)}"

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        self.root.mkdir(parents=True, exist_ok=True)
        with (self.root / ".participants.lock").open("a") as lock:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock.fileno(), fcntl.LOCK_UN)

    def participants(self) -> list[dict[str, str]]:
        return read_tsv(self.participants_path)

    def next_index(self) -> int:
        """The next free participant index (0-based): one past the largest in the table."""
        indices = [int(row["participant_index"]) for row in self.participants()]
        return max(indices, default=-1) + 1

    def create(self, participant_id: str, *, design: StudyDesign,
               participant_index: int | None = None,
               entropy: Sequence[int] | None = None) -> Session:
        """Register a new participant and write their empty manifest.

        Raises ``FileExistsError`` (and writes nothing) when the id or its folder exists:
        an existing participant's data is never overwritten; use resume instead.
        """
        check_participant_id(participant_id)
        with self._locked():
            rows = self.participants()
            folder = self.participant_dir(participant_id)
            if any(r["participant_id"] == participant_id for r in rows) or folder.exists():
                raise FileExistsError(
                    f"participant {participant_id} already exists in {self.root} "
                    f"({folder}); refusing to overwrite. Continue with "
                    f"`phri session resume {participant_id} --sessions {self.root}`")
            self._refuse_case_twin(participant_id, rows)
            if participant_index is None:
                participant_index = max((int(r["participant_index"]) for r in rows),
                                        default=-1) + 1
            elif any(int(r["participant_index"]) == participant_index for r in rows):
                raise FileExistsError(
                    f"participant index {participant_index} is already used in "
                    f"{self.participants_path}")
            folder.mkdir(parents=True)
            session = Session.new(folder, participant_id=participant_id, design=design,
                                  participant_index=participant_index,
                                  entropy=tuple(entropy if entropy is not None
                                                else (design.seed,)))
            rows.append({"participant_id": participant_id,
                         "participant_index": participant_index,
                         "date": dt.date.today().isoformat(),
                         "schedule_row": schedule_row(design, participant_index),
                         "status": "in_progress"})
            atomic_write_text(self.participants_path, _tsv(rows, PARTICIPANT_COLUMNS))
            self.write_sidecar()
        return session

    def _refuse_case_twin(self, participant_id: str, rows: Sequence[Mapping[str, str]]) -> None:
        """Refuse an id that differs from an existing one only by case (``p01`` beside
        ``P01``): the two are one person to a reader, and one folder on a case-insensitive
        file system."""
        known = [r["participant_id"] for r in rows]
        known += [p.name.removeprefix("sub-") for p in self.root.glob("sub-*") if p.is_dir()]
        twins = sorted({k for k in known if k.casefold() == participant_id.casefold()
                        and k != participant_id})
        if twins:
            raise FileExistsError(
                f"participant id {participant_id!r} differs from the existing {twins[0]!r} "
                f"in {self.root} only by case; use {twins[0]!r} (`phri session resume "
                f"{twins[0]}`) or an id that differs in more than case")

    def write_sidecar(self) -> None:
        """``participants.json`` beside ``participants.tsv`` (rewritten only if it differs)."""
        write_sidecar(self.root / PARTICIPANTS_SIDECAR_NAME, PARTICIPANTS_SIDECAR)

    def open(self, participant_id: str) -> Session:
        """An existing participant's session (for resume); FileNotFoundError otherwise."""
        folder = self.participant_dir(participant_id)
        if not (folder / MANIFEST_NAME).exists():
            raise FileNotFoundError(
                f"no session for participant {participant_id} in {self.root} "
                f"({folder / MANIFEST_NAME} missing); start one with `phri session run`")
        return Session.load(folder)

    def create_imported(self, participant_id: str, *, design: StudyDesign,
                        participant_index: int, order: Sequence[Condition],
                        trials: Sequence[Mapping[str, object]],
                        source: Mapping[str, object]) -> Session:
        """Register a participant whose trials were recorded elsewhere and imported.

        order: the conditions in the order the source says they ran (not our schedule);
        trials: one entry per trial slot in session order, each with strategy, task, k, the
        trial's ``file`` (None when it could not be imported), ``status`` ("complete" or
        "missing"), and any more keys to keep (source files and their SHA-256, problems);
        source: what was imported from where (recorded in the manifest as ``imported``).
        Status "imported" in the manifest and in ``participants.tsv``; refuses (writing
        nothing) an id or folder that exists, as ``create`` does.
        """
        check_participant_id(participant_id)
        with self._locked():
            rows = self.participants()
            folder = self.participant_dir(participant_id)
            if any(r["participant_id"] == participant_id for r in rows) or folder.exists():
                raise FileExistsError(f"participant {participant_id} already exists in "
                                      f"{self.root} ({folder}); refusing to overwrite")
            self._refuse_case_twin(participant_id, rows)
            folder.mkdir(parents=True)
            session = Session.new_imported(folder, participant_id=participant_id,
                                           design=design, participant_index=participant_index,
                                           order=order, trials=trials, source=source)
            rows.append({"participant_id": participant_id,
                         "participant_index": participant_index,
                         "date": dt.date.today().isoformat(), "schedule_row": "",
                         "status": STATUS_IMPORTED})
            atomic_write_text(self.participants_path, _tsv(rows, PARTICIPANT_COLUMNS))
            self.write_sidecar()
        return session

    def set_status(self, participant_id: str, status: str) -> None:
        with self._locked():
            rows = self.participants()
            for row in rows:
                if row["participant_id"] == participant_id:
                    row["status"] = status
            atomic_write_text(self.participants_path, _tsv(rows, PARTICIPANT_COLUMNS))


@dataclass(frozen=True)
class Attempt:
    """One recorded attempt of a trial, as the manifest lists it: trial index and kind
    ("familiarisation" or "experimental"), attempt number, file name, status, seed and the
    summary the runner kept (empty until the attempt ended)."""

    trial_index: int
    kind: str
    attempt: int
    file: str
    status: str
    seed: int | None
    summary: Mapping[str, object]


def read_manifest(folder: Path) -> Session | None:
    """The session in ``folder``, or None when it has no manifest; ValueError (file, field)
    for a manifest that is not valid JSON or not a session manifest."""
    if not (Path(folder) / MANIFEST_NAME).exists():
        return None
    return Session.load(folder)


class Session:
    """One participant's folder and manifest. Every change is written at once (atomically),
    so a crash leaves the manifest describing exactly what is on disk."""

    def __init__(self, folder: Path, manifest: dict) -> None:
        self.folder = Path(folder)
        self.manifest = manifest
        self._lock: io.TextIOWrapper | None = None

    @contextlib.contextmanager
    def locked(self) -> Iterator[Session]:
        """Hold this participant's lock (``flock`` on ``sub-<id>/.session.lock``) for the
        block: one process per participant folder. Raises ``ParticipantBusy`` at once,
        changing nothing, when another process holds it; re-entrant for this object. The
        manifest is read again once the lock is held (another process may have run trials
        since this object loaded it)."""
        if self._lock is not None:
            yield self
            return
        handle = open(self.folder / LOCK_NAME, "a+", encoding="utf-8")
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            handle.close()
            raise ParticipantBusy(
                f"participant {self.participant_id} in {self.folder.parent} is in use by "
                f"{holder}; one process per participant: wait for it to end (or stop it), "
                "then resume") from None
        except BaseException:
            handle.close()
            raise
        try:
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()} (since {now_iso()})\n")
            handle.flush()
            self.manifest = Session.load(self.folder).manifest
            self._lock = handle
            yield self
        finally:
            self._lock = None
            handle.close()  # closing releases the flock

    # ----- creation and loading
    @classmethod
    def new(cls, folder: Path, *, participant_id: str, design: StudyDesign,
            participant_index: int, entropy: tuple[int, ...]) -> Session:
        order = schedule_for(design, participant_index)
        manifest = {
            "format": SESSION_FORMAT,
            "participant_id": participant_id,
            "participant_index": participant_index,
            "schedule_row": schedule_row(design, participant_index),
            "order": [c.name for c in order],
            "protocol": {"source": design.source, "name": design.name,
                         "sha256": design.sha256},
            "software_version": __version__,
            "software_sha256": source_sha256(),
            "entropy": list(entropy),
            "created": now_iso(),
            "updated": now_iso(),
            "status": "in_progress",
            "trials": [_slot_entry(slot) for slot in trial_plan(design, participant_index)],
            "conditions": _condition_entries(order),
        }
        session = cls(folder, manifest)
        session.save()
        return session

    @classmethod
    def new_imported(cls, folder: Path, *, participant_id: str, design: StudyDesign,
                     participant_index: int, order: Sequence[Condition],
                     trials: Sequence[Mapping[str, object]],
                     source: Mapping[str, object]) -> Session:
        """The manifest of an imported session (``SessionStore.create_imported``)."""
        position = {condition: i for i, condition in enumerate(order, start=1)}
        entries = []
        for index, trial in enumerate(trials):
            condition = Condition(strategy=str(trial["strategy"]), task=str(trial["task"]))
            extra = {k: v for k, v in trial.items()
                     if k not in ("strategy", "task", "k", "file", "status")}
            attempts = []
            if trial.get("file"):
                attempts.append({"attempt": 1, "file": trial["file"], "seed": 0,
                                 "status": trial["status"], **extra})
            entries.append({"index": index, "kind": "experimental",
                            "strategy": condition.strategy, "task": condition.task,
                            "position": position[condition], "k": int(trial["k"]),
                            "status": trial["status"], "attempts": attempts})
        manifest = {
            "format": SESSION_FORMAT,
            "participant_id": participant_id,
            "participant_index": participant_index,
            "schedule_row": None,
            "order": [c.name for c in order],
            "protocol": {"source": design.source, "name": design.name, "sha256": design.sha256},
            "software_version": __version__,
            "software_sha256": source_sha256(),
            "entropy": [],
            "created": now_iso(),
            "updated": now_iso(),
            "status": STATUS_IMPORTED,
            "imported": dict(source),
            "trials": entries,
            "conditions": _condition_entries(order),
        }
        session = cls(folder, manifest)
        session.save()
        return session

    @classmethod
    def load(cls, folder: Path) -> Session:
        path = Path(folder) / MANIFEST_NAME
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: manifest is not valid JSON: {error}") from error
        if manifest.get("format") != SESSION_FORMAT:
            raise ValueError(f"{path}: format = {manifest.get('format')!r}: expected "
                             f"{SESSION_FORMAT!r}")
        return cls(Path(folder), manifest)

    def save(self) -> None:
        self.manifest["updated"] = now_iso()
        atomic_write_text(self.folder / MANIFEST_NAME,
                          json.dumps(self.manifest, indent=2, sort_keys=False) + "\n")

    # ----- what the manifest says
    @property
    def participant_id(self) -> str:
        return self.manifest["participant_id"]

    @property
    def participant_index(self) -> int:
        return int(self.manifest["participant_index"])

    @property
    def entropy(self) -> tuple[int, ...]:
        return tuple(int(e) for e in self.manifest["entropy"])

    @property
    def complete(self) -> bool:
        return self.manifest["status"] == "complete"

    def check_protocol(self, design: StudyDesign) -> None:
        """Refuse to continue a session with a different protocol than it started with."""
        recorded = self.manifest["protocol"]["sha256"]
        if recorded != design.sha256:
            raise ValueError(
                f"{self.folder / MANIFEST_NAME}: protocol.sha256 = {recorded!r}: the session "
                f"was started with another protocol than {design.source} "
                f"(sha256 {design.sha256}); resume it with the original protocol file")

    def trial_entry(self, index: int) -> dict:
        return self.manifest["trials"][index]

    def trial_done(self, index: int) -> bool:
        return self.trial_entry(index)["status"] == STATUS_COMPLETE

    def condition_entry(self, position: int) -> dict:
        return self.manifest["conditions"][position - 1]

    def trial_path(self, file_name: str) -> Path:
        return self.folder / file_name

    @property
    def protocol_source(self) -> str:
        """The protocol file the session was started with, as given then."""
        return str(self.manifest["protocol"].get("source", ""))

    @property
    def protocol_sha256(self) -> str:
        return str(self.manifest["protocol"].get("sha256", ""))

    def software_sha256s(self) -> set[str]:
        """Every version of the toolkit's source (``study.provenance.source_sha256``) that
        started this session or one of its attempts (a session resumed after a change of
        the code has two); ``""`` stands for a session or attempt made before it was kept."""
        found = {str(self.manifest.get("software_sha256", ""))}
        for entry in self.manifest["trials"]:
            # attempts that ran here (an imported one has no start: the session's covers it)
            found.update(str(a.get("software_sha256", "")) for a in entry["attempts"]
                         if "started" in a)
        return found

    def attempts(self) -> list[Attempt]:
        """Every attempt of every trial, in trial order."""
        return [Attempt(trial_index=int(entry["index"]), kind=str(entry.get("kind", "")),
                        attempt=int(a["attempt"]), file=str(a.get("file", "")),
                        status=str(a["status"]), seed=a.get("seed"),
                        summary=dict(a.get("summary", {})))
                for entry in self.manifest["trials"] for a in entry["attempts"]]

    def next_attempt(self, index: int) -> int:
        """The number the next attempt of trial ``index`` will get."""
        return len(self.trial_entry(index)["attempts"]) + 1

    def last_complete_summary(self, index: int) -> Mapping[str, object] | None:
        """The summary of trial ``index``'s last complete attempt (None when none is)."""
        complete = [a for a in self.trial_entry(index)["attempts"]
                    if a["status"] == STATUS_COMPLETE and "summary" in a]
        return complete[-1]["summary"] if complete else None

    def recover_torn_attempts(self) -> list[str]:
        """Attempts still 'running' belong to a writer that died: their files are moved
        aside as ``.incomplete.mcap`` (kept, never deleted, with a readable
        ``.recovered.mcap`` copy) and marked incomplete. Returns one line per attempt."""
        notes = []
        for index, attempt in self.running_attempts():
            path = self.trial_path(attempt["file"])
            if not path.exists():
                detail = "the writer died before the file was created"
            elif has_footer(path):
                # Finished by the recorder, but the process died before the manifest said
                # so: kept under its name; the trial is run again so its summary is known.
                detail = "finished file not confirmed in the manifest; trial repeated"
            else:
                moved = mark_incomplete(path)
                attempt["file"] = moved.name
                detail = f"writer died mid-trial; kept as {moved.name}"
                # A finished copy of what was salvaged, for tools that need an MCAP summary
                # (ros2 bag, rosbags); the torn original stays as it is.
                copy = moved.with_name(moved.name.removesuffix(".mcap") + ".recovered.mcap")
                try:
                    recover_copy(moved, copy)
                    attempt["recovered_copy"] = copy.name
                except (OSError, ValueError) as error:
                    detail += f" (no recovered copy: {error})"
            attempt["status"] = STATUS_INCOMPLETE
            attempt["detail"] = detail
            self.trial_entry(index)["status"] = STATUS_INCOMPLETE
            notes.append(f"trial {index} attempt {attempt['attempt']}: {detail}")
        if notes:
            self.save()
        return notes

    # ----- changes (each saved at once)
    def start_attempt(self, slot: TrialSlot, *, seed: int) -> tuple[int, Path]:
        """Register a new attempt of ``slot`` as running; returns (attempt, file path).
        Never reuses a file name: an attempt's file is never overwritten."""
        entry = self.trial_entry(slot.index)
        attempt = len(entry["attempts"]) + 1
        path = self.trial_path(slot.file_name(attempt))
        while path.exists():  # a stray file from a crash before the manifest was written
            attempt += 1
            path = self.trial_path(slot.file_name(attempt))
        entry["attempts"].append({"attempt": attempt, "file": path.name, "seed": seed,
                                  "status": STATUS_RUNNING, "started": now_iso(),
                                  "software_sha256": source_sha256()})
        entry["status"] = STATUS_RUNNING
        self.save()
        return attempt, path

    def finish_attempt(self, index: int, *, status: str, summary: Mapping | None = None,
                       detail: str = "") -> None:
        if status not in TRIAL_STATUSES[1:]:
            raise ValueError(f"attempt status {status!r} must be one of {TRIAL_STATUSES[1:]}")
        entry = self.trial_entry(index)
        attempt = entry["attempts"][-1]
        attempt.update(status=status, ended=now_iso())
        if summary:
            attempt["summary"] = dict(summary)
        if detail:
            attempt["detail"] = detail
        entry["status"] = status
        self.save()

    def running_attempts(self) -> list[tuple[int, dict]]:
        """(trial index, attempt) whose writer died: status still 'running'."""
        return [(entry["index"], attempt) for entry in self.manifest["trials"]
                for attempt in entry["attempts"] if attempt["status"] == STATUS_RUNNING]

    def mark_instructions_shown(self, position: int) -> None:
        self.condition_entry(position)["instructions_shown"] = True
        self.save()

    def save_answers(self, condition: Condition, position: int, answers: Mapping[str, int], *,
                     questionnaire: Questionnaire, source: str) -> None:
        """Append one condition's answers (raw 1-7, not reverse-coded) to ``answers.tsv``
        (rewritten atomically) and mark the questionnaire answered."""
        missing = [i for i in questionnaire.item_ids if i not in answers]
        if missing:
            raise ValueError(f"answers for {condition} lack items {missing}")
        path = self.folder / ANSWERS_NAME
        rows = [r for r in read_tsv(path) if int(r["position"]) != position]
        stamp = now_iso()
        for item in questionnaire.items:
            response = int(answers[item.id])
            if not questionnaire.scale_min <= response <= questionnaire.scale_max:
                raise ValueError(f"answer {item.id} = {response} outside "
                                 f"{questionnaire.scale_min}..{questionnaire.scale_max}")
            rows.append({"participant_id": self.participant_id, "position": position,
                         "strategy": condition.strategy, "task": condition.task,
                         "item": item.id, "scale": item.scale,
                         "reverse": str(item.reverse).lower(), "response": response,
                         "source": source, "answered_at": stamp})
        atomic_write_text(path, _tsv(rows, ANSWER_COLUMNS))
        write_sidecar(self.folder / ANSWERS_SIDECAR_NAME, ANSWER_SIDECAR)
        entry = self.condition_entry(position)
        entry["questionnaire"] = "answered"
        entry["questionnaire_source"] = source
        self.save()

    def mark_complete(self) -> None:
        self.manifest["status"] = "complete"
        self.save()


def _condition_entries(order: Sequence[Condition]) -> list[dict]:
    """The manifest's conditions in the participant's order, nothing done yet."""
    return [{"position": i, "strategy": c.strategy, "task": c.task,
             "instructions_shown": False, "questionnaire": "pending"}
            for i, c in enumerate(order, start=1)]


def _slot_entry(slot: TrialSlot) -> dict:
    return {"index": slot.index, "kind": slot.kind, "strategy": slot.condition.strategy,
            "task": slot.condition.task, "position": slot.position, "k": slot.k,
            "status": "pending", "attempts": []}


def read_answers(folder: Path) -> pd.DataFrame:
    """``answers.tsv`` of one participant as participant, strategy, task, <item ids>."""
    path = Path(folder) / ANSWERS_NAME
    if not path.exists():
        return pd.DataFrame(columns=["participant", "strategy", "task"])
    raw = read_delimited(path, sep="\t", kind="TSV")
    missing = {"participant_id", "strategy", "task", "item", "response"} - set(raw.columns)
    if missing:
        raise ValueError(f"{path}: missing column(s) {sorted(missing)}")
    for row, value in enumerate(raw["response"]):
        if not re.fullmatch(r"-?[0-9]{1,9}", str(value)):  # ASCII digits, no overflow
            raise ValueError(f"{path}: row {row + 2}, column response: {value!r} is not an "
                             "integer")
    raw["response"] = raw["response"].astype(int)
    items = list(dict.fromkeys(raw["item"]))
    wide = raw.pivot_table(index=["participant_id", "strategy", "task"], columns="item",
                           values="response", aggfunc="last").reset_index()
    wide = wide.rename(columns={"participant_id": "participant"})
    wide.columns.name = None
    return wide[["participant", "strategy", "task", *items]]
