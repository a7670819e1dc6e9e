"""How well a push can tell the learned features apart, through the planner: J = dPhi/dtheta
of the optimal plan (paper Eq. 8, ``ArmPlanner.feature_jacobian``) at a few weights of one
task, its rows divided by the protocol's feature ranges, and the cosine between its columns.

Learners that read a push through J (``one_at_a_time_exact``, Eq. 8-9; ``bayesian``) score
feature i by |J_i . dPhi| / |J_i| on range-normalised features. When the columns J_i are
nearly parallel (|cosine| near 1) every push scores about the same for each feature, and
which one is learned is decided by small differences.

    .venv/bin/python scripts/planner_jacobian.py --task one_feature
    .venv/bin/python scripts/planner_jacobian.py --task two_feature --theta 0,0 --theta 1,1
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _theta(text: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"--theta {text!r}: expected numbers separated by "
                                         "commas, e.g. 0,0.5") from None


def main() -> None:
    from study.assembly import task_world
    from study.design import load_design

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocol", type=Path, default=ROOT / "protocol" / "hri2018.toml")
    parser.add_argument("--task", default="one_feature")
    parser.add_argument("--theta", type=_theta, action="append",
                        help="learned weights, comma-separated (repeatable; default: theta0 "
                             "and two points towards theta*)")
    args = parser.parse_args()
    design = load_design(args.protocol)
    if args.task not in design.tasks:
        raise SystemExit(f"{args.protocol}: no task {args.task!r} (tasks: "
                         f"{', '.join(design.tasks)})")
    if design.learner.ranges is None:
        raise SystemExit(f"{args.protocol}: [learner] gives no ranges (range_source = "
                         "\"given\" is needed here)")
    ranges = np.asarray(design.learner.ranges, dtype=float)
    task = design.tasks[args.task]
    start, star = np.asarray(task.theta0, dtype=float), np.asarray(task.theta_star, dtype=float)
    thetas = args.theta or [start + s * (star - start) for s in (0.0, 0.5, 1.0)]
    names = design.learned_features
    world = task_world(design, args.task)
    planner = world.make_planner()
    for theta in thetas:
        if theta.shape != ranges.shape:
            raise SystemExit(f"--theta {theta.tolist()}: expected {ranges.size} weights "
                             f"({', '.join(names)})")
        scaled = planner.feature_jacobian(planner.plan(theta)) / ranges[:, None]
        unit = scaled / np.linalg.norm(scaled, axis=0)
        print(f"theta {np.round(theta, 3).tolist()}:")
        for i, name in enumerate(names):
            print(f"  dPhi/dtheta_{name} / ranges = {np.round(scaled[:, i], 3).tolist()}")
        if len(names) == 2:
            print(f"  cosine between the columns: {float(unit[:, 0] @ unit[:, 1]):+.3f}")


if __name__ == "__main__":
    main()
