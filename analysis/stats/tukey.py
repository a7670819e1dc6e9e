"""Tukey HSD between the cells of the within design (strategy x task), from the ANOVA
model's residual error and degrees of freedom, as R's emmeans gives for that model."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
from scipy import stats

from analysis.stats._model import build_design, cell_grid, fit

TUKEY_COLUMNS = ("measure", "group1", "group2", "estimate", "se", "df", "t", "p_tukey", "test")


def tukey_hsd(
    data: pd.DataFrame,
    dv: str,
    *,
    within: list[str] | tuple[str, ...] = ("strategy", "task"),
    subject: str = "participant",
    method: str = "auto",
) -> pd.DataFrame:
    """All pairwise differences of the cells' estimated marginal means, Tukey-adjusted.

    Same model as ``factorial_anova`` (method "auto" / "block" / "mixed"). For cells a, b
    with reference-grid rows x_a, x_b: estimate = (x_a - x_b) beta (group1 - group2),
    se = sqrt(l C l'), t = estimate / se, df = residual df (block) or the contrast's
    Satterthwaite df (mixed), p_tukey = P(Q_{k, df} > sqrt(2) |t|), Q the studentized range
    with k = number of cells (scipy.stats.studentized_range). Agrees with R:
    ``pairs(emmeans(model, ~ strategy * task), adjust = "tukey")`` (lmer.df =
    "satterthwaite" for the mixed model).

    Group names join the levels with ":" (``all_at_once:one_feature``); pairs in
    lexicographic cell order. Columns: TUKEY_COLUMNS.
    """
    design = build_design(data, dv, list(within), subject)
    model = fit(design, method)
    names, grid = cell_grid(design.levels)
    k = len(names)
    rows = []
    for i, j in itertools.combinations(range(k), 2):
        l_row = grid[i] - grid[j]
        estimate = float(l_row @ model.beta)
        se = float(np.sqrt(l_row @ model.cov @ l_row))
        df = model.contrast_df(l_row)
        t = estimate / se
        rows.append(
            {
                "measure": dv,
                "group1": names[i],
                "group2": names[j],
                "estimate": estimate,
                "se": se,
                "df": df,
                "t": t,
                "p_tukey": float(stats.studentized_range.sf(np.sqrt(2.0) * abs(t), k, df)),
                "test": model.test,
            }
        )
    return pd.DataFrame(rows, columns=list(TUKEY_COLUMNS))
