"""targets.csv: when each target was found, one row per (seed, target).

Columns: ``seed``, ``target`` (its index in the scenario's target list, from 0), ``east_m``,
``north_m``, ``found_s`` (the first ``target_found`` record; empty if never found) and
``node`` (the UAV that found it; empty if never). Rows are sorted by seed, then target. A
header line is written even with no target.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from gcs.metrics.result import SeedMetrics

__all__ = ["TARGETS_CSV_COLUMNS", "targets_csv"]

TARGETS_CSV_COLUMNS: tuple[str, ...] = ("seed", "target", "east_m", "north_m", "found_s", "node")


def _num(v: float) -> str:
    """Shortest text that reads back to the same float; empty for NaN."""
    return "" if math.isnan(v) else repr(float(v))


def targets_csv(seeds: Sequence[SeedMetrics]) -> str:
    """CSV text of every seed's target findings."""
    lines = [",".join(TARGETS_CSV_COLUMNS)]
    for m in sorted(seeds, key=lambda m: m.seed):
        for f in sorted(m.targets, key=lambda f: f.target):
            lines.append(
                ",".join(
                    [
                        str(int(m.seed)),
                        str(int(f.target)),
                        _num(f.position_m[0]),
                        _num(f.position_m[1]),
                        _num(f.found_s),
                        "" if f.node is None else str(int(f.node)),
                    ]
                )
            )
    return "\n".join(lines) + "\n"
