"""The paper's factorial repeated-measures ANOVA (Section 4.7): strategy x task within
participants, participant as a block / random intercept, one tidy row per effect."""

from __future__ import annotations

import pandas as pd
from scipy import stats

from analysis.stats._model import build_design, fit, type3_contrasts, wald_f

ANOVA_COLUMNS = ("measure", "effect", "df1", "df2", "F", "p", "np2", "test")


def factorial_anova(
    data: pd.DataFrame,
    dv: str,
    *,
    within: list[str] | tuple[str, ...] = ("strategy", "task"),
    subject: str = "participant",
    method: str = "auto",
) -> pd.DataFrame:
    """Type III F tests of every within effect and interaction of ``dv``.

    data: long format, one row per observation (trial or questionnaire response).
    Model: y = mu + factors (sum-to-zero contrasts) + participant + e.

    method "block" (R: ``car::Anova(lm(y ~ participant + strategy * task), type = 3)`` with
    contr.sum): F = (L b)'(L C L')^-1 (L b) / q, C = MSE (X'X)^-1, df2 = residual df
    = n - cells - (participants - 1), i.e. 81 on 96 trials and 33 on 48 responses.
    method "mixed" (R: ``anova(lmerTest::lmer(y ~ strategy * task + (1 | participant)))``,
    REML, type III, Satterthwaite df). method "auto" (default): block when every
    participant has the same number of observations in every cell (then both models give
    identical F and df), mixed otherwise. Column ``test`` says which ran.

    np2 (partial eta squared) = F df1 / (F df1 + df2), which is SS_effect / (SS_effect +
    SS_error) for the block model (as effectsize::F_to_eta2 gives for the mixed model).

    Returns rows in effect order (main effects, then interactions) with columns
    measure, effect, df1, df2, F, p, np2, test (ANOVA_COLUMNS).
    """
    design = build_design(data, dv, list(within), subject)
    model = fit(design, method)
    rows = []
    for effect in design.effects:
        f_stat, df1, df2 = wald_f(model, type3_contrasts(design, effect))
        rows.append(
            {
                "measure": dv,
                "effect": effect,
                "df1": df1,
                "df2": df2,
                "F": f_stat,
                "p": float(stats.f.sf(f_stat, df1, df2)),
                "np2": f_stat * df1 / (f_stat * df1 + df2),
                "test": model.test,
            }
        )
    return pd.DataFrame(rows, columns=list(ANOVA_COLUMNS))
