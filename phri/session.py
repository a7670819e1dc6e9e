"""``phri session run`` / ``phri session resume``: one participant's session, recorded under
``--sessions`` (default ``sessions/``), with the experimenter console in the terminal."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from pathlib import Path

from phri import UsageError, with_examples
from study.design import load_design
from study.interrupts import Terminated, sigterm_as_interrupt
from study.recording.sessions import SessionStore
from study.runner import SessionStopped, respondent_rng, run_session

DEFAULT_SESSIONS = "sessions"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "session", help="run or resume one participant's session",
        **with_examples("phri session run --protocol protocol/hri2018.toml --participant P01 "
                        "--arm mujoco --human interactive",
                        "phri session resume P01"))
    actions = parser.add_subparsers(dest="session_command", metavar="ACTION", required=True)

    run = actions.add_parser(
        "run", help="start a new participant's session",
        description="Walk one participant's counterbalanced schedule: familiarisation, then "
        "per condition the instructions, the trials and the questionnaire, recording every "
        "trial to MCAP.",
        **with_examples("phri session run --protocol protocol/hri2018.toml --participant P01 "
                        "--arm mujoco --human interactive",
                        "phri session run --protocol protocol/hri2018.toml --participant P02 "
                        "--human simulated:noisy",
                        "phri session run --protocol protocol/hri2018.toml --participant P03 "
                        "--arm franka --robot-ip 172.16.0.2"))
    run.add_argument("--protocol", required=True, help="protocol TOML file")
    run.add_argument("--participant", required=True,
                     help="pseudonymous id (letters and digits), e.g. P01")
    run.add_argument("--index", type=int, default=None,
                     help="participant index for counterbalancing (default: next free)")
    _common(run)
    run.set_defaults(func=run_new)

    resume = actions.add_parser(
        "resume", help="continue an unfinished session",
        description="Continue a session after a crash, Ctrl-C or a safety stop: a torn trial "
        "is kept as *.incomplete.mcap and run again.",
        **with_examples("phri session resume P01",
                        "phri session resume P01 --sessions sessions --arm franka"))
    resume.add_argument("participant", help="the participant id, e.g. P01")
    resume.add_argument("--protocol", default=None,
                        help="protocol TOML file (default: the one the session started with)")
    _common(resume)
    resume.set_defaults(func=run_resume)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sessions", default=DEFAULT_SESSIONS,
                        help=f"sessions folder (default: {DEFAULT_SESSIONS})")
    parser.add_argument("--arm", default="mujoco",
                        help="mujoco (the simulated arm) or franka (a Franka Panda / FR3 "
                             "through pylibfranka) (default: mujoco)")
    parser.add_argument("--human", default=None,
                        help="with --arm mujoco: simulated:optimal|noisy|biased, or "
                             "interactive (a person pushes the arm in MuJoCo's viewer); with "
                             "--arm franka: real (default: simulated:noisy, or real with "
                             "--arm franka)")
    parser.add_argument("--robot-ip", default=None,
                        help="--arm franka: the arm's IP address (default 127.0.0.1, "
                             "franky-sim; any other address demands a real-time kernel)")
    parser.add_argument("--answers", default=None,
                        help="questionnaire: CSV of typed-up answers (default: asked at the "
                             "terminal for a real person, modelled for a simulated one)")
    parser.add_argument("--pace", type=float, default=None,
                        help="run a simulated arm at PACE x wall-clock speed (1 = real time; "
                             "default: as fast as possible)")
    parser.add_argument("--max-attempts", type=int, default=3,
                        help="attempts of one trial in a row before the session stops "
                             "(default 3)")
    parser.add_argument("--no-console", action="store_true",
                        help="plain line output instead of the live console")


def _respondent(args: argparse.Namespace, design, session):
    from study.questionnaire.administer import (
        CsvRespondent,
        TerminalRespondent,
        simulated_respondent,
    )

    if args.answers:
        return CsvRespondent.from_file(args.answers, design.questionnaire,
                                       session.participant_id)
    if args.human.startswith("simulated"):
        return simulated_respondent(design.answer_model,
                                    respondent_rng(session.entropy, session.participant_index))
    return TerminalRespondent()


def _default_human(args: argparse.Namespace) -> None:
    if args.human is None:
        args.human = "real" if args.arm == "franka" else "simulated:noisy"


def _backends(args: argparse.Namespace, design, resources: contextlib.ExitStack):
    """The session's backends; a viewer or a robot connection is opened now, before the
    participant is registered, and closed by ``resources`` when the session ends."""
    from study.assembly import make_backends

    _default_human(args)
    if args.max_attempts < 1:
        raise UsageError(f"--max-attempts must be at least 1, got {args.max_attempts}")
    try:
        backends = make_backends(design, arm=args.arm, human=args.human, pace=args.pace,
                                 robot_ip=args.robot_ip, resources=resources)
    except (ConnectionError, RuntimeError) as error:
        # no robot at the address, pylibfranka missing, no display for the viewer
        raise UsageError(f"--arm {args.arm} --human {args.human}: {error}") from None
    if args.human == "interactive":
        from study.humans.interactive import INSTRUCTIONS

        print(f"MuJoCo viewer open. For the participant: {INSTRUCTIONS}")
    elif args.arm == "franka":
        ip = args.robot_ip or "127.0.0.1"
        print(f"connected to the Franka at {ip}; keep the user stop in hand. Before each "
              "trial the arm moves slowly to the task's start.")
    return backends


def _run(args: argparse.Namespace, design, store: SessionStore, session, backends) -> int:
    from study.console import ExperimenterConsole

    # The live view needs a terminal; otherwise (or with --no-console) one line per trial.
    console = ExperimenterConsole(live=False if args.no_console else None,
                                  confirm_instructions=not args.human.startswith("simulated"))
    try:
        outcome = run_session(design, session, backends=backends,
                              respondent=_respondent(args, design, session), console=console,
                              store=store, max_attempts=args.max_attempts)
    except SessionStopped as error:
        print(f"session stopped: {error}", file=sys.stderr)
        return 3
    except KeyboardInterrupt as interrupt:
        signalled = isinstance(interrupt, Terminated)
        print(f"\n{'terminated (SIGTERM)' if signalled else 'interrupted'}: the current trial "
              f"is recorded as aborted; continue with "
              f"`phri session resume {session.participant_id} --sessions {store.root}`",
              file=sys.stderr)
        return 128 + signal.SIGTERM if signalled else 130
    print(f"participant {outcome.participant_id}: session complete, {outcome.trials_run} "
          f"trial(s) run now; data in {outcome.folder}")
    return 0


def _stopped_before_the_session(interrupt: KeyboardInterrupt) -> int:
    """Ctrl-C or SIGTERM while the arm, viewer or lock were being set up: no trial ran."""
    signalled = isinstance(interrupt, Terminated)
    print(f"\n{'terminated (SIGTERM)' if signalled else 'interrupted'} before the session "
          "started: no trial was run", file=sys.stderr)
    return 128 + signal.SIGTERM if signalled else 130


def run_new(args: argparse.Namespace) -> int:
    try:
        return _run_new(args)
    except KeyboardInterrupt as interrupt:
        return _stopped_before_the_session(interrupt)


def run_resume(args: argparse.Namespace) -> int:
    try:
        return _run_resume(args)
    except KeyboardInterrupt as interrupt:
        return _stopped_before_the_session(interrupt)


def _run_new(args: argparse.Namespace) -> int:
    design = load_design(args.protocol)  # a bad protocol: refused before anything is made
    with sigterm_as_interrupt(), contextlib.ExitStack() as resources:
        # bad --arm / --human, no robot: refused before anything is made
        backends = _backends(args, design, resources)
        store = SessionStore(Path(args.sessions))
        session = store.create(args.participant, design=design, participant_index=args.index)
        with session.locked():
            return _run(args, design, store, session, backends)


def _run_resume(args: argparse.Namespace) -> int:
    store = SessionStore(Path(args.sessions))
    session = store.open(args.participant)
    # Before the protocol, the viewer or the robot connection: a session another process
    # runs is refused while nothing has been opened or changed.
    with sigterm_as_interrupt(), session.locked():
        protocol = args.protocol or session.manifest["protocol"]["source"]
        if not Path(protocol).exists():
            raise UsageError(f"the session's protocol {protocol} is not there; pass --protocol")
        design = load_design(protocol)
        if session.complete:
            print(f"participant {args.participant}: session already complete")
            return 0
        with contextlib.ExitStack() as resources:
            return _run(args, design, store, session, _backends(args, design, resources))
