"""Coverage against time over several runs: their curves on one time axis, then the mean.

As in :mod:`gcs.results.table`: rows at the union of the runs' sample times, a run's value
held from its latest sample at or before (coverage is cumulative, so holding is exact), no
value before its first or after its last sample, the mean over the runs with a value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.report.load import CoverageCurve

__all__ = ["mean_curve", "value_at"]


def mean_curve(
    curves: Sequence[CoverageCurve],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(times, mean percent over the runs with a value at each time)."""
    if not curves:
        return np.empty(0), np.empty(0)
    times = np.unique(np.concatenate([c.times_s for c in curves]))
    held = np.full((len(times), len(curves)), math.nan)
    for col, c in enumerate(curves):
        if len(c.times_s) == 0:
            continue
        idx = np.searchsorted(c.times_s, times, side="right") - 1
        inside = (idx >= 0) & (times <= c.times_s[-1])
        held[inside, col] = c.percent[idx[inside]]
    counts = np.count_nonzero(~np.isnan(held), axis=1)
    sums = np.nansum(held, axis=1)
    mean = np.divide(sums, counts, out=np.full(len(times), math.nan), where=counts > 0)
    return times.astype(np.float64), mean


def value_at(times: NDArray[np.float64], values: NDArray[np.float64], t: float) -> float:
    """The value at the latest time at or before ``t`` (NaN if none)."""
    idx = int(np.searchsorted(times, t, side="right")) - 1
    return float(values[idx]) if idx >= 0 else math.nan
