"""``phri session run --human interactive`` and ``--arm franka``: the session runner wired to
a person at MuJoCo's viewer (driven headless here) and to the Franka adapter (its connection
replaced), and the refusal of combinations that cannot work."""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from phri import main
from study.arms.franka import FrankaArm
from study.assembly import make_backends
from study.design import load_design
from study.humans.interactive import HeadlessViewer, InteractiveHuman, PhysicalHuman
from study.questionnaire.administer import SimulatedRespondent
from study.recording.sessions import SessionStore
from study.runner import TrialContext, run_session, trial_seed
from study.schedule import trial_plan

PROTOCOL = Path(__file__).resolve().parents[2] / "protocol" / "hri2018.toml"


def _protocol(tmp_path: Path, *replacements: tuple[str, str]) -> Path:
    """The study made quick for a test: one trial per condition, a 6 s horizon, no
    familiarisation trial (the protocol's feature ranges are the authors', so nothing is
    calibrated)."""
    text = PROTOCOL.read_text()
    for old, new in (("trials_per_condition = 2", "trials_per_condition = 1"),
                     ("horizon = 20.0", "horizon = 6.0"), ("trials = 1", "trials = 0"),
                     *replacements):
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "quick.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    return load_design(_protocol(tmp_path_factory.mktemp("protocol")))


def _contexts(design, participant_index: int = 0) -> list[TrialContext]:
    entropy = (design.seed, 0)
    return [TrialContext(design=design, participant_id="P01",
                         participant_index=participant_index, entropy=entropy, slot=slot,
                         attempt=1, seed=trial_seed(entropy, participant_index, slot.index))
            for slot in trial_plan(design, participant_index)]


class _Sink:
    """Keeps what a trial reports."""

    def __init__(self):
        self.updates, self.ends, self.events = [], [], []

    def update(self, t, update):
        self.updates.append(update)

    def trial_end(self, t, **kwargs):
        self.ends.append(kwargs)

    def event(self, t, kind, detail=""):
        self.events.append((kind, detail))

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


# ----------------------------------------------------------------- refusals
@pytest.mark.parametrize(("options", "expected"), [
    ({"arm": "franka", "human": "simulated:noisy"}, "--arm franka --human 'simulated:noisy'"),
    ({"arm": "franka", "human": "interactive"}, "--arm franka --human 'interactive'"),
    ({"arm": "ur5"}, "--arm 'ur5'"),
    ({"arm": "mujoco", "human": "real"}, "--human real needs --arm franka"),
    ({"arm": "mujoco", "human": "someone"}, "--human 'someone'"),
    ({"arm": "mujoco", "robot_ip": "172.16.0.2"}, "--robot-ip '172.16.0.2' is for --arm franka"),
    ({"arm": "mujoco", "human": "interactive", "pace": 1.0}, "--pace 1.0"),
])
def test_bad_combinations_are_refused_naming_option_and_value(design, options, expected):
    with contextlib.ExitStack() as resources, pytest.raises(ValueError) as error:
        make_backends(design, resources=resources, **options)
    assert expected in str(error.value)


def test_the_cli_refuses_a_simulated_person_on_the_franka(tmp_path, capsys):
    code = main(["session", "run", "--protocol", str(PROTOCOL), "--participant", "P01",
                 "--sessions", str(tmp_path), "--arm", "franka", "--human", "simulated:noisy"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--arm franka --human 'simulated:noisy'" in err and "--human real" in err
    assert "Traceback" not in err
    assert SessionStore(tmp_path).participants() == []
    code = main(["session", "run", "--protocol", str(PROTOCOL), "--participant", "P01",
                 "--sessions", str(tmp_path), "--arm", "franka", "--robot-ip", "robot.lab"])
    assert code == 2
    assert "--robot-ip 'robot.lab'" in capsys.readouterr().err


# ----------------------------------------------------------------- the Franka
@pytest.fixture
def no_connection(monkeypatch):
    """FrankaArm without a robot: construction records the arm instead of connecting."""
    arms: list[FrankaArm] = []
    monkeypatch.setattr(FrankaArm, "_connect", lambda self: arms.append(self))
    return arms


def test_franka_session_arm_has_the_protocols_limits(design, no_connection):
    interval = sys.getswitchinterval()
    with contextlib.ExitStack() as resources:
        make_backends(design, arm="franka", human="real", robot_ip="172.16.0.2",
                      resources=resources)
        (arm,) = no_connection
        config = arm.config
        assert config.robot_ip == "172.16.0.2" and config.realtime  # hardware: RT kernel
        np.testing.assert_array_equal(config.torque_limits, design.safety.max_joint_torque)
        np.testing.assert_array_equal(config.velocity_limits, design.safety.max_joint_speed)
        assert config.force_limit == design.safety.max_interaction_force == 60.0
        assert config.watchdog_timeout == design.safety.watchdog_timeout == 0.1
        caps = arm.capabilities
        assert caps.force_limit == 60.0 and caps.watchdog_timeout == 0.1
    assert sys.getswitchinterval() == interval  # closed with the session (close() restores)
    with contextlib.ExitStack() as resources:
        make_backends(design, arm="franka", human="real", resources=resources)
        assert no_connection[1].config.robot_ip == "127.0.0.1"
        assert not no_connection[1].config.realtime  # franky-sim on a desk kernel


def test_franka_safety_beyond_the_robots_is_refused(tmp_path, no_connection):
    fast = load_design(_protocol(tmp_path, ("max_joint_speed = [2.0, 2.0, 2.0, 2.0, 2.5",
                                            "max_joint_speed = [3.0, 2.0, 2.0, 2.0, 2.5")))
    with contextlib.ExitStack() as resources, pytest.raises(ValueError) as error:
        make_backends(fast, arm="franka", human="real", resources=resources)
    assert "quick.toml" in str(error.value) and "velocity_limits" in str(error.value)
    assert not no_connection


def test_franka_trials_share_one_arm_move_to_start_and_learn_concurrently(
        design, no_connection, monkeypatch):
    import study.arms.franka as franka_module
    import study.trial as trial_module

    moves, trials, closed = [], [], []
    monkeypatch.setattr(franka_module, "prepare_for_trial",
                        lambda arm, start: moves.append((arm, np.array(start))))
    monkeypatch.setattr(trial_module, "run_trial",
                        lambda spec, **parts: trials.append((spec, parts)) or "result")
    monkeypatch.setattr(FrankaArm, "close", lambda self: closed.append(self))
    presses = iter([False, True])
    with contextlib.ExitStack() as resources:
        backends = make_backends(design, arm="franka", human="real", resources=resources)
        contexts = _contexts(design)[:2]
        for ctx in contexts:
            assert backends.run_trial(ctx, _Sink(), lambda: next(presses)) == "result"
        assert not closed  # one connection for the whole session, not one per trial
    (arm,) = no_connection
    assert closed == [arm]
    assert [m[0] for m in moves] == [arm, arm]
    for (_, start), ctx in zip(moves, contexts, strict=True):
        np.testing.assert_array_equal(start, ctx.task.start)
    for (spec, parts), ctx in zip(trials, contexts, strict=True):
        assert spec.concurrent_learning and spec.task.name == ctx.condition.task
        assert spec.strategy == ctx.condition.strategy and spec.control_rate == 1000.0
        assert parts["arm"] is arm and isinstance(parts["human"], PhysicalHuman)
        assert parts["ideal_plan"] is not None
    # the person's abort check is the console's
    human = trials[0][1]["human"]
    assert not human.should_abort() and human.should_abort()


def test_an_unreachable_franka_aborts_the_trial_on_record(design, no_connection,
                                                          monkeypatch):
    import study.arms.franka as franka_module

    def unreachable(arm, start):
        raise ConnectionError("the Franka at 127.0.0.1 is unreachable")

    monkeypatch.setattr(franka_module, "prepare_for_trial", unreachable)
    sink = _Sink()
    with contextlib.ExitStack() as resources:
        backends = make_backends(design, arm="franka", human="real", resources=resources)
        assert backends.run_trial(_contexts(design)[0], sink, lambda: False) is None
    assert sink.events == [("arm_unavailable",
                            "ConnectionError: the Franka at 127.0.0.1 is unreachable")]
    assert [end["status"] for end in sink.ends] == ["aborted"]


# ----------------------------------------------------------------- a person at the viewer
class _ScriptedMouse(HeadlessViewer):
    """A participant's mouse in every trial: from 1 s to 2.5 s of trial time they hold the cup
    about 4 cm below where it is (press, drag, at every sync), then let go."""

    def sync(self) -> None:
        t = self.data.time
        if 1.0 <= t < 2.5:
            self.cam.lookat[:] = self.data.xpos[self.model.body("cup").id]
            if self.select_at(0.5, 0.5) > 0:
                self.begin_push()
                self.drag(0.0, 0.04)
        elif self.perturb.active:
            self.end_push()
        super().sync()


@pytest.fixture
def headless_viewer(monkeypatch):
    """``InteractiveHuman.open`` on the headless mouse instead of a window; no pacing."""
    opened: list[InteractiveHuman] = []

    def open_headless(cls, arm, scene, **options):
        viewer = _ScriptedMouse(scene.mj_model, arm.data, lookat=arm.read().ee_position)
        opened.append(cls(scene, arm.data, viewer, realtime=False))
        return opened[-1]

    monkeypatch.setattr(InteractiveHuman, "open", classmethod(open_headless))
    return opened


def _recorded_updates(path: Path) -> list[float]:
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [message.log_time for _, _, message, _ in
                reader.iter_decoded_messages(topics=["/update"])]


def test_interactive_session_learns_from_the_mouse_push(tmp_path, design, headless_viewer):
    store = SessionStore(tmp_path)
    session = store.create("P01", design=design, participant_index=0)
    with contextlib.ExitStack() as resources:
        backends = make_backends(design, arm="mujoco", human="interactive",
                                 resources=resources)
        (person,) = headless_viewer
        outcome = run_session(design, session, backends=backends,
                              respondent=SimulatedRespondent.draw(np.random.default_rng(1)),
                              store=store)
        assert person.viewer.is_running()
    assert not person.viewer.is_running()  # the viewer closes with the session
    assert outcome.complete and outcome.trials_run == 4
    manifest = json.loads((session.folder / "session.json").read_text())
    for trial in manifest["trials"]:
        (attempt,) = trial["attempts"]
        summary = attempt["summary"]
        assert attempt["status"] == "complete", attempt
        # every trial learned from the push, not only the first (each trial starts a fresh
        # sync schedule on the session's viewer)
        assert summary["updates"] >= 1, trial
        assert summary["peak_force_n"] > 5.0
        theta0 = dict(zip(design.learned_features, design.tasks[trial["task"]].theta0,
                          strict=True))
        moved = {name: summary["theta_final"][name] - theta0[name] for name in theta0}
        assert max(map(abs, moved.values())) > 0.2, trial
        if trial["strategy"] == "one_at_a_time":
            # pushed down -> lower table feature -> the table weight grows (Eq. 10), alone
            assert moved["table"] > 0.2 and moved["cup"] == 0.0, trial
        assert _recorded_updates(session.trial_path(attempt["file"]))


def test_closing_the_viewer_aborts_the_trial(design, headless_viewer):
    with contextlib.ExitStack() as resources:
        backends = make_backends(design, arm="mujoco", human="interactive",
                                 resources=resources)
        headless_viewer[0].viewer.close()  # the participant closed the window
        sink = _Sink()
        result = backends.run_trial(_contexts(design)[0], sink, lambda: False)
    assert result.status == "aborted" and result.duration < 0.5
    assert [end["status"] for end in sink.ends] == ["aborted"]


# ----------------------------------------------------------------- the Franka, end to end
class _Hand(_Sink):
    """A simulated person's hand on franky-sim, as a trial sink: 15 N down on the hand from
    1 s to 3 s of trial time (into the simulator's data.xfrc_applied; on hardware the
    participant pushes); keeps what the trial reports like ``_Sink``."""

    def __init__(self, sim):
        super().__init__()
        self.sim = sim
        self.pushed = False

    def joint_state(self, t, q, dq, tau):
        pushing = 1.0 <= t < 3.0
        self.sim.push(np.array([0.0, 0.0, -15.0 if pushing else 0.0, 0.0, 0.0, 0.0]))
        self.pushed |= pushing


class _Tee:
    """Every sink call to each of ``sinks``."""

    def __init__(self, *sinks):
        self.sinks = sinks

    def __getattr__(self, name):
        def call(*args, **kwargs):
            for sink in self.sinks:
                getattr(sink, name)(*args, **kwargs)

        return call


@pytest.mark.slow  # about 50 s on a 2.0 GHz 2-core machine; test_franka.py runs a trial
@pytest.mark.franka
def test_a_franka_session_trial_learns_from_the_push(tmp_path, design):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "arms"))
    from franky_sim_harness import franky_sim_process, require_franka_stack

    require_franka_stack()
    from study.recording.format import TrialInfo
    from study.recording.reader import read_recording
    from study.recording.writer import McapRecorder

    ctx = next(c for c in _contexts(design) if c.condition.strategy == "one_at_a_time")
    info = TrialInfo(participant="P01", task=ctx.condition.task, strategy="one_at_a_time",
                     trial=ctx.slot.index, seed=ctx.seed, protocol_sha256=design.sha256,
                     feature_names=design.learned_features,
                     joint_names=tuple(f"panda_joint{i}" for i in range(1, 8)),
                     theta0=ctx.task.theta0, theta_star=ctx.task.theta_star,
                     sample_period=0.01)
    path = tmp_path / "franka_trial.mcap"
    home = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])  # not the task's start
    with franky_sim_process(home) as sim, contextlib.ExitStack() as resources:
        backends = make_backends(design, arm="franka", human="real", robot_ip=sim.host,
                                 resources=resources)
        with McapRecorder(path, info) as recorder:
            hand = _Hand(sim)
            result = backends.run_trial(ctx, _Tee(recorder, hand), lambda: False)
    assert hand.pushed and result.status == "complete", result.events
    assert len(result.updates) >= 1 and len(hand.updates) == len(result.updates)
    table = design.learned_features.index("table")
    assert result.theta_final[table] > ctx.task.theta0[table] + 0.2
    assert result.theta_final[1 - table] == ctx.task.theta0[1 - table]  # one at a time
    log = read_recording(path).log
    np.testing.assert_allclose(log.theta_final, result.theta_final)
