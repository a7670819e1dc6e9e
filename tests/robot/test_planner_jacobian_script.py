"""scripts/planner_jacobian.py: the README's reason why learners that read a push through
the planner's J (bayesian, one_at_a_time_exact) learn the cup on task 1. There the columns
of J, in range-normalised units, are nearly parallel (cosine -0.99 at theta0)."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_task1_columns_of_j_are_nearly_parallel_at_theta0():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "planner_jacobian.py"),
                          "--task", "one_feature", "--theta", "0,0"], check=True,
                         capture_output=True, text=True, cwd=ROOT).stdout
    cosine = float(re.search(r"cosine between the columns: ([-+0-9.]+)", out)[1])
    assert -1.0 <= cosine <= -0.95, out
    # the table column is dominated by the table feature: lowering theta_table lifts the hand
    table = [float(v) for v in re.search(r"dPhi/dtheta_table / ranges = \[(.*)\]", out)[1]
             .split(",")]
    assert table[1] < -5 * abs(table[0]), out


def test_a_malformed_theta_is_refused_with_its_value():
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "planner_jacobian.py"),
                          "--theta", "0,x"], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode != 0 and "'0,x'" in run.stderr
