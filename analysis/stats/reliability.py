"""Questionnaire scoring: reverse-code negatively worded items, score each scale as the
mean of its items, and Cronbach's alpha per scale with Feldt's 95% CI (psych, pingouin)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from study.questionnaire.items import Questionnaire

RELIABILITY_COLUMNS = ("scale", "items", "n", "alpha", "ci_low", "ci_high")


def cronbach_alpha(items: pd.DataFrame | np.ndarray, *, ci: float = 0.95) -> tuple[float, ...]:
    """Cronbach's alpha of an (n, k) item matrix (rows = responses, complete cases).

    alpha = k / (k - 1) * (1 - sum_i var(x_i) / var(sum_i x_i)), variances with ddof 1.
    CI (Feldt 1987): 1 - (1 - alpha) F_{1 -+ a/2}(n - 1, (n - 1)(k - 1)), a = 1 - ci;
    the same as ``psych::alpha`` (raw_alpha) with ``psych::alpha.ci`` and
    ``pingouin.cronbach_alpha``. Returns (alpha, ci_low, ci_high).
    """
    x = np.asarray(items, dtype=float)
    if x.ndim != 2 or x.shape[1] < 2:
        raise ValueError(f"Cronbach's alpha needs an (n, k >= 2) item matrix, got {x.shape}")
    x = x[~np.isnan(x).any(axis=1)]
    n, k = x.shape
    if n < 2:
        raise ValueError("Cronbach's alpha needs at least two complete responses")
    total_var = x.sum(axis=1).var(ddof=1)
    alpha = k / (k - 1) * (1.0 - x.var(axis=0, ddof=1).sum() / total_var)
    df1, df2 = n - 1, (n - 1) * (k - 1)
    a = 1.0 - ci
    low = 1.0 - (1.0 - alpha) * stats.f.ppf(1.0 - a / 2.0, df1, df2)
    high = 1.0 - (1.0 - alpha) * stats.f.ppf(a / 2.0, df1, df2)
    return float(alpha), float(low), float(high)


def reverse_code(answers: pd.DataFrame, questionnaire: Questionnaire) -> pd.DataFrame:
    """Copy of answers with each reverse item x replaced by scale_min + scale_max - x
    (8 - x on a 1-7 scale)."""
    out = answers.copy()
    flip = questionnaire.scale_min + questionnaire.scale_max
    for item in questionnaire.items:
        if item.reverse:
            out[item.id] = flip - pd.to_numeric(out[item.id])
    return out


def score_scales(
    answers: pd.DataFrame,
    questionnaire: Questionnaire,
    *,
    keys: tuple[str, ...] = ("participant", "strategy", "task"),
) -> pd.DataFrame:
    """One row per response: the key columns, then one column per scale (in the
    questionnaire's order) = mean of its reverse-coded items."""
    missing = [c for c in (*keys, *questionnaire.item_ids) if c not in answers.columns]
    if missing:
        raise ValueError(f"answers have no column(s) {missing}")
    coded = reverse_code(answers, questionnaire)
    out = coded[list(keys)].copy()
    for scale in questionnaire.scales:
        ids = [item.id for item in questionnaire.scale_items(scale)]
        out[scale] = coded[ids].astype(float).mean(axis=1)
    return out


def scale_reliability(
    answers: pd.DataFrame, questionnaire: Questionnaire, *, ci: float = 0.95
) -> pd.DataFrame:
    """Cronbach's alpha per scale over all responses (each participant x condition answer
    one row, as the paper's Table 1). A one-item scale gets alpha/CI NaN (reported as a
    single item). Columns: scale, items ("Q2, Q3"), n, alpha, ci_low, ci_high."""
    coded = reverse_code(answers, questionnaire)
    rows = []
    for scale in questionnaire.scales:
        ids = [item.id for item in questionnaire.scale_items(scale)]
        block = coded[ids].astype(float)
        n = int(block.notna().all(axis=1).sum())
        if len(ids) == 1:
            alpha = low = high = float("nan")
        else:
            alpha, low, high = cronbach_alpha(block, ci=ci)
        rows.append(
            {
                "scale": scale,
                "items": ", ".join(ids),
                "n": n,
                "alpha": alpha,
                "ci_low": low,
                "ci_high": high,
            }
        )
    return pd.DataFrame(rows, columns=list(RELIABILITY_COLUMNS))
