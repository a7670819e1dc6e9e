"""The learner comparison in one go: a simulated study with a learner-comparison protocol
(the HRI 2018 study with more strategy levels), its analysis, the table of every measure
per strategy and task, and the comparison goal for each learner beyond the paper.

  1. refuses a protocol that is not protocol/hri2018.toml but for its strategies and the
     learners' tables (``study.design.comparison_differences``): the comparison must run on
     the base study's people, whatever population that protocol names;
  2. phri simulate --protocol P --participants N --seed S --out sessions/<name>-seed<S>
     (N: the protocol's ``participants`` unless given)
     (an existing, finished study there is kept and re-analysed when every participant
     of it was run with this protocol file and this version of the toolkit's code,
     ``study.provenance.source_sha256``; one run with another version of either is
     refused, not replaced: move it away to simulate afresh);
  3. phri analyze ... --out reports/<name>-seed<S>/tables;
  4. prints and writes reports/<name>-seed<S>/comparison.md: cell means of every measure,
     the goal check (``analysis.learner_comparison.goal_check``) and Tukey HSD of DotFinal
     and Away between each new learner and the paper's learners within each task.

Run:  .venv/bin/python scripts/compare_learners.py --seed 0
      .venv/bin/python scripts/compare_learners.py --protocol protocol/hri2018-all-learners.toml
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

from analysis.learner_comparison import PAPER_STRATEGIES, cell_means, goal_check, with_total_away
from analysis.stats import tukey_hsd
from analysis.tables import to_markdown
from study.design import comparison_differences, load_design
from study.provenance import source_sha256
from study.recording.sessions import MANIFEST_NAME, read_manifest

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "protocol" / "hri2018.toml"
MEASURES = ("DotFinal", "DotAvg", "RegretFinal", "CupDiffFinal", "TableDiffFinal", "CupAway",
            "TableAway", "Away", "PathLength", "Regret", "CupDiff", "TableDiff", "IactForce",
            "InteractionTime")


def _phri(*args: str) -> None:
    phri = Path(sys.executable).with_name("phri")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    print("+ phri " + " ".join(args), flush=True)
    subprocess.run([str(phri), *args], check=True, env=env)


def _stale_sessions(sessions: Path, sha256: str) -> list[str]:
    """Manifests under ``sessions`` whose protocol is not the one with ``sha256``, or that
    were run (in whole or in part) by another version of the toolkit's code."""
    code = source_sha256()
    stale = []
    for folder in sorted(sessions.glob("sub-*")):
        manifest = read_manifest(folder)
        if (manifest is None or manifest.protocol_sha256 != sha256
                or manifest.software_sha256s() != {code}):
            stale.append(str(folder / MANIFEST_NAME))
    return stale


def comparison_report(metrics: pd.DataFrame, strategies: tuple[str, ...]) -> str:
    """Markdown: cell means, the goal per new learner, Tukey of DotFinal and Away."""
    present = [m for m in MEASURES if m == "Away" or m in metrics.columns]
    means = cell_means(metrics, present, strategies=strategies)
    parts = ["## Cell means (trials analysed)\n", to_markdown(means.round(3))]
    candidates = [s for s in strategies if s not in PAPER_STRATEGIES]
    for candidate in candidates:
        parts += [f"\n## Goal: {candidate}\n", to_markdown(goal_check(metrics, candidate)
                                                          .round(3))]
    frame = with_total_away(metrics)
    for measure in ("DotFinal", "Away"):
        table = tukey_hsd(frame, measure)
        rows = []
        for candidate in candidates:
            for paper in PAPER_STRATEGIES:
                for task in pd.unique(frame["task"]):
                    a, b = f"{candidate}:{task}", f"{paper}:{task}"
                    pair = table[((table.group1 == a) & (table.group2 == b))
                                 | ((table.group1 == b) & (table.group2 == a))].iloc[0]
                    sign = 1.0 if pair.group1 == a else -1.0
                    rows.append({"candidate": candidate, "versus": paper, "task": task,
                                 "difference": sign * pair.estimate, "se": pair.se,
                                 "p_tukey": pair.p_tukey})
        parts += [f"\n## Tukey HSD of {measure} (candidate - paper learner, within a task)\n",
                  to_markdown(pd.DataFrame(rows).round(4))]
    return "".join(parts)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocol", type=Path,
                        default=ROOT / "protocol" / "hri2018-learners.toml")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--participants", type=int, default=None,
                        help="simulated participants (default: the protocol's)")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    departures = comparison_differences(BASE, args.protocol)
    if departures:
        print(f"{args.protocol}: differs from {BASE.name} beyond the strategies and the "
              f"learners' tables at {', '.join(departures)}; make it the same study first",
              file=sys.stderr)
        return 2
    design = load_design(args.protocol)
    if args.participants is None:
        args.participants = design.participants
    name = f"{design.name}-seed{args.seed}"
    sessions, report = ROOT / "sessions" / name, ROOT / "reports" / name
    if (sessions / "participants.tsv").exists():
        stale = _stale_sessions(sessions, design.sha256)
        if stale:
            print(f"{sessions}: {len(stale)} participant(s) were run with another version of "
                  f"{args.protocol.name} or of the toolkit's code (e.g. {stale[0]}: "
                  f"protocol.sha256, software_sha256); move the folder away to simulate "
                  f"the study again with these", file=sys.stderr)
            return 2
    else:
        _phri("simulate", "--protocol", str(args.protocol), "--participants",
              str(args.participants), "--seed", str(args.seed), "--out", str(sessions),
              "--jobs", str(args.jobs), "--no-progress")
    _phri("analyze", str(sessions), "--out", str(report / "tables"))
    metrics = pd.read_csv(report / "tables" / "metrics.csv")
    text = (f"# {design.title}\n\nProtocol {args.protocol.name} (sha256 {design.sha256[:12]}), "
            f"{args.participants} simulated participants, seed {args.seed}.\n\n"
            + comparison_report(metrics, tuple(design.factors["strategy"])))
    (report / "comparison.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
