"""runs.csv and summary.csv of a sweep folder, from its manifest and its runs (sweep contract).

Both are a pure function of ``DIR/manifest.json`` and the ``DIR/runs/<KEY>/metrics.json`` it
names, so a sweep run on one machine or on a cluster gives the same bytes, and
:func:`write_tables` can rebuild them at any time (``gcs sweep`` does at its end, partial or
not).

- runs.csv: one row per (point, seed) with a result, sorted by (point, seed): ``point, key,
  scenario, targets, scheme, rate_mbps, uavs, speed_mps, failure_fraction, seed, status``, then
  every scalar metric of any run (``seeds[0].scalars``), in sorted name order.
- summary.csv: one row per manifest point, in manifest order: the point's fields, ``n`` (runs
  with a result), then ``<metric>_mean, <metric>_ci95`` per metric (Student-t,
  :mod:`gcs.results.stats`). The mean is empty without a finite value; the CI without two.

Numbers are ``repr(float)`` (read back exactly), integers (uavs, seed, n) plain; a missing
value is an empty cell.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.results.atomic import atomic_write_text
from gcs.results.stats import summarise

__all__ = [
    "MANIFEST_FORMAT_VERSION",
    "MANIFEST_JSON",
    "POINT_COLUMNS",
    "RUNS_CSV",
    "RUNS_DIR",
    "RUN_COLUMNS",
    "SUMMARY_CSV",
    "RunRow",
    "TableStats",
    "read_runs",
    "runs_csv",
    "summary_csv",
    "write_tables",
]

log = logging.getLogger(__name__)

MANIFEST_JSON = "manifest.json"
MANIFEST_FORMAT_VERSION = 1
RUNS_CSV = "runs.csv"
SUMMARY_CSV = "summary.csv"
RUNS_DIR = "runs"

POINT_COLUMNS: tuple[str, ...] = (
    "scenario",
    "targets",
    "scheme",
    "rate_mbps",
    "uavs",
    "speed_mps",
    "failure_fraction",
)
"""The point fields both tables repeat, after ``point`` (and runs.csv's ``key``)."""

RUN_COLUMNS: tuple[str, ...] = ("point", "key", *POINT_COLUMNS, "seed", "status")
"""runs.csv's first columns, in this order; every later column is a scalar metric."""


@dataclass(frozen=True, slots=True)
class RunRow:
    """One (point, seed) result read from its metrics.json."""

    point: Mapping[str, Any]
    key: str
    seed: int
    status: str
    scalars: Mapping[str, float | None]


@dataclass(frozen=True, slots=True)
class TableStats:
    rows: int
    """Runs with a result (rows of runs.csv)."""
    unreadable: int
    """Result folders whose metrics.json could not be read (left out, logged)."""


def _num(value: Any) -> str:
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return ""
    return repr(float(value)) if math.isfinite(value) else ""


def _point_cells(point: Mapping[str, Any]) -> list[str]:
    return [
        str(point["scenario"]),
        str(point["targets"]),
        str(point["scheme"]),
        _num(point["rate_mbps"]),
        str(int(point["uavs"])),
        _num(point["speed_mps"]),
        _num(point["failure_fraction"]),
    ]


def read_runs(out_dir: Path, manifest: Mapping[str, Any]) -> tuple[list[RunRow], int]:
    """Every planned (point, seed) whose folder holds a readable metrics.json; and how many
    folders did not."""
    rows: list[RunRow] = []
    unreadable = 0
    for point in manifest["points"]:
        for seed, key in zip(point["seeds"], point["keys"], strict=True):
            path = out_dir / RUNS_DIR / key / "metrics.json"
            if not path.is_file():
                continue
            try:
                doc = json.loads(path.read_text(encoding="utf-8"))
                scalars = doc["seeds"][0]["scalars"]
                status = str(doc.get("status", "ok"))
                if not isinstance(scalars, dict):
                    raise TypeError("scalars is not a mapping")
            except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
                unreadable += 1
                log.warning("%s: left out of the tables: %s", path, " ".join(str(exc).split()))
                continue
            rows.append(RunRow(point, key, int(seed), status, scalars))
    return rows, unreadable


def _metric_names(rows: Sequence[RunRow]) -> list[str]:
    return sorted({name for row in rows for name in row.scalars})


def _csv_text(lines: Sequence[Sequence[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerows(lines)
    return buf.getvalue()


def runs_csv(rows: Sequence[RunRow]) -> str:
    """The runs.csv text of ``rows`` (any order: sorted here)."""
    metrics = _metric_names(rows)
    header = [*RUN_COLUMNS, *metrics]
    lines = [header]
    for row in sorted(rows, key=lambda r: (str(r.point["point"]), r.seed)):
        lines.append(
            [
                str(row.point["point"]),
                row.key,
                *_point_cells(row.point),
                str(row.seed),
                row.status,
                *[_num(row.scalars.get(m)) for m in metrics],
            ]
        )
    return _csv_text(lines)


def summary_csv(points: Sequence[Mapping[str, Any]], rows: Sequence[RunRow]) -> str:
    """The summary.csv text: one row per point of ``points``, in their order."""
    metrics = _metric_names(rows)
    header = ["point", *POINT_COLUMNS, "n"]
    for m in metrics:
        header += [f"{m}_mean", f"{m}_ci95"]
    by_point: dict[str, list[RunRow]] = {}
    for row in rows:
        by_point.setdefault(str(row.point["point"]), []).append(row)
    lines = [header]
    for point in points:
        mine = sorted(by_point.get(str(point["point"]), []), key=lambda r: r.seed)
        cells = [str(point["point"]), *_point_cells(point), str(len(mine))]
        for m in metrics:
            values = [_value(r.scalars.get(m)) for r in mine]
            finite = sum(1 for v in values if math.isfinite(v))
            if finite == 0:
                cells += ["", ""]
                continue
            s = summarise(values)
            cells += [_num(s["mean"]), _num(s["ci95"]) if finite >= 2 else ""]
        lines.append(cells)
    return _csv_text(lines)


def _value(v: Any) -> float:
    if v is None or isinstance(v, bool) or not isinstance(v, int | float):
        return math.nan
    return float(v)


def write_tables(out_dir: Path, manifest: Mapping[str, Any] | None = None) -> TableStats:
    """Write runs.csv and summary.csv of ``out_dir`` (its manifest.json unless given)."""
    if manifest is None:
        manifest = json.loads((out_dir / MANIFEST_JSON).read_text(encoding="utf-8"))
    rows, unreadable = read_runs(out_dir, manifest)
    atomic_write_text(out_dir / RUNS_CSV, runs_csv(rows))
    atomic_write_text(out_dir / SUMMARY_CSV, summary_csv(manifest["points"], rows))
    return TableStats(len(rows), unreadable)
