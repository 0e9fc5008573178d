"""The coverage curves of all seeds on one time axis: the data of coverage.csv and its plot.

Rows are at the union of the seeds' sample times. A seed's value at a row is its coverage at
its latest sample at or before that time (coverage is cumulative, so holding it is exact);
before its first or after its last sample a seed has no value (NaN, an empty CSV field). The
``mean`` is over the seeds that have a value at that row, so the mean's tail after a seed
stopped early rests on fewer seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.metrics.result import SeedMetrics

__all__ = ["CoverageTable", "coverage_table"]


@dataclass(frozen=True, slots=True, eq=False)
class CoverageTable:
    """Coverage (percent of cells scanned since t = 0) of each seed against time.

    Attributes:
        times_s: the union of sample times, ascending.
        seeds: the seed numbers, one per column of ``percent``.
        percent: ``(len(times_s), len(seeds))``, NaN where a seed has no value.
        mean: ``(len(times_s),)``, mean over the seeds with a value (NaN if none).
    """

    times_s: NDArray[np.float64]
    seeds: tuple[int, ...]
    percent: NDArray[np.float64]
    mean: NDArray[np.float64]

    def to_csv(self) -> str:
        """CSV text: ``t_s``, one ``seed_<k>`` column per seed, ``mean``."""
        header = ["t_s", *(f"seed_{k}" for k in self.seeds), "mean"]
        lines = [",".join(header)]
        for row, t in enumerate(self.times_s):
            cells = [_num(float(t)), *(_num(float(v)) for v in self.percent[row])]
            cells.append(_num(float(self.mean[row])))
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def coverage_table(seeds: Sequence[SeedMetrics]) -> CoverageTable:
    """Put the seeds' coverage curves on the union of their sample times."""
    curves = [m.coverage_curve for m in seeds]
    times = np.unique(np.concatenate([t for t, _ in curves])) if curves else np.empty(0)
    percent = np.full((len(times), len(seeds)), math.nan)
    for col, (t, p) in enumerate(curves):
        if len(t) == 0:
            continue
        held = np.searchsorted(t, times, side="right") - 1  # latest sample at or before
        inside = (held >= 0) & (times <= t[-1])
        percent[inside, col] = p[held[inside]]
    counts = np.count_nonzero(~np.isnan(percent), axis=1)
    sums = np.nansum(percent, axis=1)
    mean = np.divide(sums, counts, out=np.full(len(times), math.nan), where=counts > 0)
    return CoverageTable(
        times_s=times.astype(np.float64),
        seeds=tuple(m.seed for m in seeds),
        percent=percent,
        mean=mean,
    )


def _num(v: float) -> str:
    """Shortest text that reads back to the same float; empty for NaN."""
    return "" if math.isnan(v) else repr(v)
