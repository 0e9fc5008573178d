"""Summary statistics over seeds: mean and the half-width of the Student-t 95 % interval.

``ci95 = t(0.975, n - 1) * s / sqrt(n)`` with ``s`` the sample standard deviation
(``ddof = 1``) of the ``n`` seeds' values. The t quantile comes from a table for
``df = 1 .. 30`` (three decimals, as printed in statistics textbooks); beyond 30 the normal
quantile 1.96 is used (within 2 % of the t quantile there). One seed gives ``ci95 = 0``.
NaN values (a metric a seed could not measure) are kept in ``per_seed`` but left out of the
mean and the interval; with no finite value both are NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypedDict

import numpy as np

__all__ = ["NORMAL_Q975", "T_Q975", "Summary", "summarise", "t_quantile_975"]

T_Q975: tuple[float, ...] = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
"""Two-sided 95 % Student-t quantiles t(0.975, df) for df = 1 .. 30 (index df - 1)."""

NORMAL_Q975 = 1.96
"""The normal quantile used for df > 30."""


class Summary(TypedDict):
    """One metric over seeds, as written under ``summary`` in metrics.json."""

    mean: float
    ci95: float
    per_seed: list[float]


def t_quantile_975(df: int) -> float:
    """t(0.975, df): the table for df <= 30, then 1.96."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {df}")
    return T_Q975[df - 1] if df <= len(T_Q975) else NORMAL_Q975


def summarise(values: Sequence[float]) -> Summary:
    """Mean, 95 % confidence half-width and the per-seed values of one metric."""
    per_seed = [float(v) for v in values]
    finite = np.asarray([v for v in per_seed if math.isfinite(v)], dtype=np.float64)
    n = len(finite)
    if n == 0:
        return Summary(mean=math.nan, ci95=math.nan, per_seed=per_seed)
    mean = float(finite.mean())
    if n == 1:
        return Summary(mean=mean, ci95=0.0, per_seed=per_seed)
    s = float(finite.std(ddof=1))
    return Summary(mean=mean, ci95=t_quantile_975(n - 1) * s / math.sqrt(n), per_seed=per_seed)
