"""Synthetic study frames in the documented shapes of analysis.metrics / analysis.stats,
built from a seeded Generator, for the figure and report tests (no study is simulated)."""

from __future__ import annotations

import numpy as np
import pandas as pd

STRATEGIES = ("all_at_once", "one_at_a_time")
TASKS = ("one_feature", "two_feature")
MEASURES = (
    "DotFinal",
    "RegretFinal",
    "CupDiffFinal",
    "TableDiffFinal",
    "DotAvg",
    "PathLength",
    "PathLength_cup",
    "PathLength_table",
    "CupAway",
    "TableAway",
    "Regret",
    "CupDiff",
    "TableDiff",
    "IactForce",
    "InteractionTime",
)
ITEMS = [
    {
        "id": "Q1",
        "text": "I successfully taught the robot how to do the task.",
        "scale": "success",
        "reverse": False,
    },
    {
        "id": "Q2",
        "text": "The robot correctly updated its understanding.",
        "scale": "correct_update",
        "reverse": False,
    },
    {
        "id": "Q3",
        "text": "The robot wrongly updated its understanding.",
        "scale": "correct_update",
        "reverse": True,
    },
    {
        "id": "Q6",
        "text": "I had to try to undo corrections <because> it learned the wrong thing.",
        "scale": "undoing",
        "reverse": True,
    },
    {
        "id": "Q7",
        "text": "Sometimes my corrections were meant to fix previous corrections.",
        "scale": "undoing",
        "reverse": True,
    },
    {
        "id": "Q9",
        "text": "When the robot learned something wrong, it was difficult to undo.",
        "scale": "undo_ease",
        "reverse": True,
    },
]


def measures(rng: np.random.Generator, *, participants: int = 6, trials: int = 2) -> pd.DataFrame:
    rows = []
    for p in range(participants):
        for s, strategy in enumerate(STRATEGIES):
            for k, task in enumerate(TASKS):
                for trial in range(1, trials + 1):
                    row = {
                        "participant": f"P{p + 1:02d}",
                        "strategy": strategy,
                        "task": task,
                        "trial": trial,
                    }
                    for m, measure in enumerate(MEASURES):
                        row[measure] = 1.0 + 0.5 * s + 0.8 * k + 0.1 * m + rng.normal(0, 0.3)
                    rows.append(row)
    return pd.DataFrame(rows)


def theta_series(rng: np.random.Generator, *, participants: int = 4) -> pd.DataFrame:
    t = np.round(np.arange(0.0, 20.0 + 1e-9, 0.1), 10)
    frames = []
    for p in range(participants):
        for s, strategy in enumerate(STRATEGIES):
            for k, task in enumerate(TASKS):
                for trial in (1, 2):
                    rate = 0.2 + 0.1 * s + rng.uniform(0, 0.1)
                    dot = (1 + k) * (1 - np.exp(-rate * t)) + rng.normal(0, 0.05, t.size)
                    frames.append(
                        pd.DataFrame(
                            {
                                "participant": f"P{p + 1:02d}",
                                "strategy": strategy,
                                "task": task,
                                "trial": trial,
                                "t": t,
                                "dot": dot,
                                "theta_cup": dot / 2,
                                "theta_table": dot / 2,
                            }
                        )
                    )
    return pd.concat(frames, ignore_index=True)


def scale_scores(rng: np.random.Generator, *, participants: int = 6) -> pd.DataFrame:
    rows = []
    for p in range(participants):
        for s, strategy in enumerate(STRATEGIES):
            for task in TASKS:
                for scale in ("success", "correct_update", "undoing", "undo_ease"):
                    score = float(np.clip(4 + s + rng.normal(0, 1), 1, 7))
                    rows.append(
                        {
                            "participant": f"P{p + 1:02d}",
                            "strategy": strategy,
                            "task": task,
                            "scale": scale,
                            "score": score,
                        }
                    )
    return pd.DataFrame(rows)


def tukey(
    measure_names=("DotFinal", "CupDiffFinal", "TableDiffFinal", "CupAway", "TableAway", "undoing"),
) -> pd.DataFrame:
    """Tukey rows: within-task strategy pairs with chosen p values (one per significance band),
    plus a cross-task pair that no figure should draw."""
    ps = {"one_feature": 0.2, "two_feature": 0.0004}
    rows = []
    for measure in measure_names:
        for task, p in ps.items():
            rows.append(
                {
                    "measure": measure,
                    "group1": f"all_at_once:{task}",
                    "group2": f"one_at_a_time:{task}",
                    "estimate": -0.5,
                    "se": 0.1,
                    "df": 81.0,
                    "t": -5.0,
                    "p_tukey": p,
                }
            )
        rows.append(
            {
                "measure": measure,
                "group1": "all_at_once:one_feature",
                "group2": "one_at_a_time:two_feature",
                "estimate": -1.0,
                "se": 0.1,
                "df": 81.0,
                "t": -10.0,
                "p_tukey": 1e-6,
            }
        )
    return pd.DataFrame(rows)


def reliability() -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "scale": "success",
                "items": 1,
                "n": 24,
                "alpha": np.nan,
                "ci_low": np.nan,
                "ci_high": np.nan,
            },
            {
                "scale": "correct_update",
                "items": 2,
                "n": 24,
                "alpha": 0.84,
                "ci_low": 0.7,
                "ci_high": 0.92,
            },
            {
                "scale": "undoing",
                "items": 2,
                "n": 24,
                "alpha": 0.93,
                "ci_low": 0.85,
                "ci_high": 0.97,
            },
            {
                "scale": "undo_ease",
                "items": 1,
                "n": 24,
                "alpha": np.nan,
                "ci_low": np.nan,
                "ci_high": np.nan,
            },
        ]
    )
