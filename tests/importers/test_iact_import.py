"""The authors' recorded study through the real import path: import into a temporary
folder, read back, compare with the authors' own measures table (metrics_obj.csv)."""

import json
import warnings

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
from iact_data import EXPERIMENTAL, needs_data

from analysis.iact_measures import FINAL_PLAN_MEASURES, IACT_MEASURES, iact_measures_frame
from analysis.load import load_sessions
from study.importers.iact_control import import_iact_control, load_pickle
from study.importers.iact_control import session as import_session
from study.recording.reader import read_recording

pytestmark = needs_data
EXACT = [m for m in IACT_MEASURES if m not in FINAL_PLAN_MEASURES
         and m not in ("Rvel*", "Rcup*", "Rtable*")]
STRATEGY = {"A": "all_at_once", "B": "one_at_a_time"}
TASK = {"T1": "one_feature", "T2": "two_feature"}


def authors_table() -> pd.DataFrame:
    table = pd.read_csv(EXPERIMENTAL / "metrics_obj.csv")
    return table.assign(strategy=table["method"].map(STRATEGY), task=table["task"].map(TASK),
                        task_code=table["task"], k=table["attempt"])


def imported(root, out, participants=None, *, result=None):
    """Import (unless ``result`` is the import already in ``out``), load and measure."""
    if result is None:
        result = import_iact_control(root, out, participants=participants)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = load_sessions(out)
    measures = iact_measures_frame(study.trial_logs)
    measures["k"] = [int(log.meta["extra"]["k"]) for log in study.trial_logs]
    return result, study, measures


def compare(measures: pd.DataFrame) -> pd.DataFrame:
    merged = measures.merge(authors_table(), on=["participant", "strategy", "task", "k"],
                            suffixes=("", "_authors"), validate="one_to_one")
    assert len(merged) == len(measures)
    # the authors' key of each row, as in their file names, names the same trial
    key = (merged["participant"].str.removeprefix("P") + merged["task_code"].str[1]
           + merged["method"] + merged["attempt"].astype(str))
    assert merged["source_trial"].tolist() == key.tolist()
    return merged


@pytest.fixture(scope="module")
def two_participants(iact_root, tmp_path_factory):
    """P0 (doubled force rows) and P8 (single rows), 16 trials."""
    return imported(iact_root, tmp_path_factory.mktemp("iact") / "sessions", (0, 8))


def test_the_21_measures_equal_the_authors_on_two_participants(two_participants):
    _, _, measures = two_participants
    merged = compare(measures)
    assert len(merged) == 16
    for column in EXACT:
        np.testing.assert_allclose(merged[column], merged[f"{column}_authors"], rtol=1e-9,
                                   atol=0, err_msg=column)
    assert len(EXACT) == 21


def test_final_plan_measures_from_the_recorded_last_plan(two_participants):
    # The ideal constants are printed with 12 digits: near-zero differences agree in absolute.
    merged = compare(two_participants[2])
    for column in FINAL_PLAN_MEASURES:
        np.testing.assert_allclose(merged[column], merged[f"{column}_authors"], rtol=1e-9,
                                   atol=1e-9, err_msg=column)


def test_trial_log_keeps_every_update_and_the_counted_samples(two_participants, iact_root):
    _, study, _ = two_participants
    for log in study.trial_logs:
        stem = log.meta["extra"]["source_trial"]
        weights = load_pickle(EXPERIMENTAL / "weights" / f"weights{stem}.p")
        force = load_pickle(EXPERIMENTAL / "force" / f"force{stem}.p")
        np.testing.assert_array_equal(log.update_times, weights[:, 0])
        np.testing.assert_array_equal(log.thetas, weights[:, 1:])
        doubled = log.meta["participant"] == "P0"  # the authors' note: participants 0-7
        assert log.meta["extra"]["force_rows_doubled"] == str(doubled).lower()
        counted = force[0::2] if doubled else force
        np.testing.assert_array_equal(log.interaction_torques, counted[:, 1:])
        assert log.sample_period == 0.1
    # Some trials have two updates within the same 0.1 s: both stay.
    assert any(np.any(np.diff(np.floor(log.update_times * 10)) == 0)
               for log in study.trial_logs)


def test_joint_states_give_the_authors_features_through_pinocchio(two_participants, iact_root):
    _, study, _ = two_participants
    urdf = (iact_root / "src" / "data" / "jaco_dynamics.urdf").read_text()
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    frame = model.getFrameId("j2s7s300_link_7")
    log = study.trial_logs[0]
    recording = read_recording(log.meta["path"], series=("joint_states",))
    assert json.loads(recording.info.extra["joint_offset"])[2] == pytest.approx(np.pi)
    joints = recording.info.joint_names
    states = recording.joint_states
    # the authors' samples at their own times, exactly, among the interpolated ones
    tracked = np.array(json.loads(recording.info.extra["tracked_times"]))
    # (times come back through integer nanoseconds)
    recorded = np.abs(states["t"].to_numpy()[:, None] - tracked[None, :]).min(axis=1) < 1e-9
    assert recorded.sum() == len(tracked) and len(states) > 5 * len(tracked)
    q = states.loc[recorded, [f"q_{j}" for j in joints]].to_numpy()
    cup, table = [], []
    for row in q:
        # Nothing but the URDF: each continuous joint takes (cos, sin) of the stored angle.
        config = pin.neutral(model)
        for name, angle in zip(joints, row, strict=True):
            index = model.joints[model.getJointId(name)].idx_q
            config[index:index + 2] = np.cos(angle), np.sin(angle)
        pin.framesForwardKinematics(model, data, config)
        rotation = data.oMf[frame].rotation
        cup.append(abs(rotation[0, 0]) + abs(rotation[1, 0]))
        table.append(data.oMf[frame].translation[2])
    key = (log.meta["participant"], log.meta["strategy"], log.meta["task"],
           int(recording.info.extra["k"]))
    row = authors_table().set_index(["participant", "strategy", "task", "k"]).loc[key]
    assert np.sum(cup[1:]) == pytest.approx(row["Rcup"], rel=1e-9)
    assert np.sum(table[1:]) == pytest.approx(row["Rtable"], rel=1e-9)


def test_sessions_are_imported_with_sources_and_answers(two_participants):
    result, study, _ = two_participants
    out = result.out
    table = pd.read_csv(out / "participants.tsv", sep="\t", dtype=str)
    assert set(table["status"]) == {"imported"} and list(table["participant_id"]) == ["P0", "P8"]
    manifest = json.loads((out / "sub-P0" / "session.json").read_text())
    assert manifest["status"] == "imported"
    attempt = manifest["trials"][0]["attempts"][0]
    assert set(attempt["source_files"]) == {"weights", "force", "tracked", "replanned",
                                            "deformed"}
    assert all(len(f["sha256"]) == 64 for f in attempt["source_files"].values())
    assert study.questionnaire is not None and len(study.answers) == 8
    subj = pd.read_csv(EXPERIMENTAL / "metrics_subj.csv").query("participant == 'P8'")
    ours = study.answers.query("participant == 'P8'")
    for _, row in subj.iterrows():
        mine = ours[(ours["strategy"] == STRATEGY[row["method"]])
                    & (ours["task"] == TASK[f"T{row['task']}"])].iloc[0]
        assert [mine[f"Q{i}"] for i in range(1, 11)] == [row[f"Q{i}"] for i in range(1, 11)]


def test_reimport_never_overwrites(two_participants, iact_root):
    result, _, _ = two_participants
    before = {p: p.stat().st_mtime_ns for p in result.out.rglob("*") if p.is_file()}
    with pytest.raises(FileExistsError, match="P0 already exists"):
        import_iact_control(iact_root, result.out, participants=(0,))
    after = {p: p.stat().st_mtime_ns for p in result.out.rglob("*") if p.is_file()}
    assert before == after
    # Another participant joins the folder without touching the others.
    import_iact_control(iact_root, result.out, participants=(1,))
    assert all(p.stat().st_mtime_ns == t for p, t in before.items() if p.name != "participants.tsv")
    assert "P1" in (result.out / "participants.tsv").read_text()


def test_a_failed_import_leaves_nothing(iact_root, tmp_path, monkeypatch):
    calls = []
    real = import_session.write_trial

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(import_session, "write_trial", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        import_iact_control(iact_root, tmp_path / "sessions", participants=(0,))
    assert list(tmp_path.iterdir()) == []


def test_all_72_trials_equal_the_authors(iact_root, whole_study):
    result, study, measures = imported(iact_root, whole_study[1], result=whole_study[0])
    merged = compare(measures)
    assert len(merged) == len(authors_table()) == 72
    for column in EXACT:
        np.testing.assert_allclose(merged[column], merged[f"{column}_authors"], rtol=1e-9,
                                   atol=0, err_msg=column)
    for column in FINAL_PLAN_MEASURES:
        np.testing.assert_allclose(merged[column], merged[f"{column}_authors"], rtol=1e-9,
                                   atol=1e-9, err_msg=column)
    # Participants without trial files still bring their answers (48 responses here).
    assert len(study.answers) == 4 * len(result.participants)
