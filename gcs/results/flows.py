"""flows.csv: one row per (seed, flow) with every :class:`~gcs.metrics.routing.FlowRow` field.

Columns: ``seed`` then :data:`~gcs.metrics.routing.FLOW_ROW_FIELDS` in order. Rows are
sorted by seed, then flow id. Integers are written as integers, floats as the shortest text
that reads back to the same value (``repr``), NaN as an empty field.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from gcs.metrics.routing import FLOW_ROW_FIELDS, FlowRow

__all__ = ["FLOWS_CSV_COLUMNS", "flows_csv"]

FLOWS_CSV_COLUMNS: tuple[str, ...] = ("seed", *FLOW_ROW_FIELDS)


def _cell(value: object) -> str:
    if isinstance(value, bool):
        raise TypeError("flows.csv has no boolean column")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    raise TypeError(f"flows.csv: unexpected value {value!r}")


def flows_csv(flows: Sequence[tuple[int, Sequence[FlowRow]]]) -> str:
    """CSV text of ``(seed, rows)`` pairs (a header line even with no row)."""
    seeds = [seed for seed, _ in flows]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"flows: duplicate seed numbers: {seeds}")
    lines = [",".join(FLOWS_CSV_COLUMNS)]
    for seed, rows in sorted(flows, key=lambda pair: pair[0]):
        ids = [r.flow_id for r in rows]
        if len(set(ids)) != len(ids):
            raise ValueError(f"flows: seed {seed} has duplicate flow ids: {ids}")
        for row in sorted(rows, key=lambda r: r.flow_id):
            cells = [str(int(seed)), *(_cell(getattr(row, name)) for name in FLOW_ROW_FIELDS)]
            lines.append(",".join(cells))
    return "\n".join(lines) + "\n"
