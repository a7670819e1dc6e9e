"""The paper's statistics (Section 4.7): factorial repeated-measures ANOVA, Tukey HSD
between cells, and questionnaire reliability, each agreeing with R (tests/analysis/r/)."""

from analysis.stats.anova import ANOVA_COLUMNS, factorial_anova
from analysis.stats.reliability import (
    RELIABILITY_COLUMNS,
    cronbach_alpha,
    reverse_code,
    scale_reliability,
    score_scales,
)
from analysis.stats.tukey import TUKEY_COLUMNS, tukey_hsd

__all__ = [
    "ANOVA_COLUMNS",
    "RELIABILITY_COLUMNS",
    "TUKEY_COLUMNS",
    "cronbach_alpha",
    "factorial_anova",
    "reverse_code",
    "scale_reliability",
    "score_scales",
    "tukey_hsd",
]
