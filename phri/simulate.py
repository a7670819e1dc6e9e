"""``phri simulate``: a whole synthetic study (simulated participants on the MuJoCo arm)
through the session runner, in parallel worker processes, with a progress bar."""

from __future__ import annotations

import argparse
import sys
import time

from phri import with_examples
from study.cluster import ClusterUnavailable
from study.design import load_design
from study.interrupts import Terminated, sigterm_as_interrupt
from study.runner import SessionStopped
from study.simulated_studies import simulate_study


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate", help="run a whole simulated study",
        description="Every participant's session with simulated people on the simulated "
        "arm, through the same runner and recorder as a real session.",
        **with_examples("phri simulate --protocol protocol/hri2018.toml --participants 12 "
                        "--out sessions/sim-seed0 --seed 0 --jobs 2",
                        "phri simulate --protocol protocol/hri2018.toml --participants 100 "
                        "--out sessions/sim-100 --scheduler tcp://127.0.0.1:8786"))
    parser.add_argument("--protocol", required=True, help="protocol TOML file")
    parser.add_argument("--participants", type=int, default=None,
                        help="number of simulated participants (default: the protocol's)")
    parser.add_argument("--out", required=True, help="sessions folder to record into")
    parser.add_argument("--seed", type=int, default=0,
                        help="study seed, combined with the protocol's (default 0)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="local worker processes (default 1)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run every trial as a task on this dask.distributed scheduler "
                             "(tcp://host:8786); this process writes the sessions folder")
    parser.add_argument("--human", default="simulated:noisy",
                        help="simulated:optimal|noisy|biased (default simulated:noisy)")
    parser.add_argument("--max-attempts", type=int, default=5,
                        help="attempts of one trial in a row (safety stops are repeated) "
                             "before the study stops (default 5)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    design = load_design(args.protocol)
    participants = design.participants if args.participants is None else args.participants
    start = time.perf_counter()
    try:
        with sigterm_as_interrupt():  # killed, it stops its workers and can be resumed
            out = simulate_study(design, participants=participants, out=args.out,
                                 seed=args.seed, jobs=args.jobs,
                                 progress=not args.no_progress, human=args.human,
                                 max_attempts=args.max_attempts, scheduler=args.scheduler)
    except Terminated:
        print(f"phri simulate: stopped by SIGTERM; the trials running were recorded as "
              f"aborted. Run the same command again to resume {args.out}.", file=sys.stderr)
        return 143
    except SessionStopped as error:
        print(f"phri simulate: stopped: {error}", file=sys.stderr)
        return 3
    except ClusterUnavailable as error:
        print(f"phri simulate: {error}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    where = f"on {args.scheduler}" if args.scheduler else f"{args.jobs} job(s)"
    print(f"simulated {participants} participants into {out} in {elapsed:.1f} s ({where})")
    return 0
