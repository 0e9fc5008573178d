"""Reading a sweep's results folder: manifest.json, runs.csv and the runs' coverage.csv.

The layout is the contract between ``gcs sweep`` and ``gcs report`` (docs/report.md). Every
number of the report comes from runs.csv; manifest.json gives the sweep's name and size.
A malformed manifest.json or runs.csv raises :class:`ReportError` with one line naming the
file, the line and the column; a run's unreadable coverage.csv only drops that run from the
coverage curves (:func:`load_coverage` says why in one line).
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.results.writer import COVERAGE_CSV
from gcs.sweep.table import MANIFEST_FORMAT_VERSION, MANIFEST_JSON, RUN_COLUMNS, RUNS_CSV, RUNS_DIR

__all__ = [
    "COVERAGE_CSV",
    "FIXED_COLUMNS",
    "MANIFEST_JSON",
    "RUNS_CSV",
    "RUNS_DIR",
    "CoverageCurve",
    "Manifest",
    "ReportError",
    "Run",
    "Sweep",
    "load_coverage",
    "load_sweep",
]


FIXED_COLUMNS: tuple[str, ...] = RUN_COLUMNS
"""runs.csv's first columns, in this order (the sweep's); every later column is a metric."""

_POINT_FIELDS = ("scenario", "targets", "scheme", "rate_mbps", "uavs", "speed_mps")
_KEY = re.compile(r"[0-9a-f]{16}")


class ReportError(ValueError):
    """A results folder the report cannot be made from; ``str()`` is one line."""


@dataclass(frozen=True, slots=True)
class Manifest:
    """What manifest.json says about the sweep (only what the report uses)."""

    sweep: str
    project_version: str
    total_tasks: int
    points: tuple[str, ...]
    """The point ids, in the manifest's order."""
    seeds: Mapping[str, tuple[int, ...]]
    """Each point's planned seeds."""


@dataclass(frozen=True, slots=True)
class Run:
    """One row of runs.csv: one (point, seed) with a result."""

    line: int
    """Its line in runs.csv (the header is line 1), for messages."""
    point: str
    key: str
    scenario: str
    targets: str
    scheme: str
    rate_mbps: float
    uavs: int
    speed_mps: float
    failure_fraction: float
    seed: int
    status: str
    metrics: Mapping[str, float]
    """Every metric column; NaN for an empty cell (a value the run could not measure)."""


@dataclass(frozen=True, slots=True)
class Sweep:
    """A validated results folder."""

    root: Path
    manifest: Manifest
    runs: tuple[Run, ...]
    metric_names: tuple[str, ...]
    """runs.csv's metric columns, in its order."""

    def run_dir(self, run: Run) -> Path:
        return self.root / RUNS_DIR / run.key


@dataclass(frozen=True, slots=True, eq=False)
class CoverageCurve:
    """One run's coverage.csv: its ``t_s`` and ``mean`` columns (NaN for an empty cell)."""

    times_s: NDArray[np.float64]
    percent: NDArray[np.float64]


# -- manifest.json -------------------------------------------------------------------------


def _load_manifest(path: Path) -> Manifest:
    name = MANIFEST_JSON
    if not path.is_file():
        raise ReportError(f"{name}: missing (not a sweep's results folder?)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ReportError(f"{name}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise ReportError(f"{name}: not JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(doc, dict):
        raise ReportError(f"{name}: must be a JSON object")
    for key in ("format_version", "sweep", "total_tasks", "points"):
        if key not in doc:
            raise ReportError(f"{name}: missing key {key!r}")
    if doc["format_version"] != MANIFEST_FORMAT_VERSION:
        raise ReportError(
            f"{name}: format_version {doc['format_version']!r} is not {MANIFEST_FORMAT_VERSION}"
        )
    if not isinstance(doc["sweep"], str):
        raise ReportError(f"{name}: 'sweep' must be a string, got {doc['sweep']!r}")
    total = doc["total_tasks"]
    if isinstance(total, bool) or not isinstance(total, int) or total < 0:
        raise ReportError(f"{name}: 'total_tasks' must be an integer >= 0, got {total!r}")
    raw_points = doc["points"]
    if not isinstance(raw_points, list):
        raise ReportError(f"{name}: 'points' must be a list")
    points: list[str] = []
    seeds: dict[str, tuple[int, ...]] = {}
    for i, p in enumerate(raw_points):
        where = f"{name}: points[{i}]"
        if not isinstance(p, dict):
            raise ReportError(f"{where}: must be an object")
        point = p.get("point")
        if not isinstance(point, str) or not point:
            raise ReportError(f"{where}.point: must be a non-empty string, got {point!r}")
        if point in seeds:
            raise ReportError(f"{where}.point: {point!r} appears twice")
        raw_seeds = p.get("seeds")
        if not isinstance(raw_seeds, list) or not all(_is_int(s) for s in raw_seeds):
            raise ReportError(f"{where}.seeds: must be a list of integers, got {raw_seeds!r}")
        points.append(point)
        seeds[point] = tuple(raw_seeds)
    version = doc.get("project_version", "")
    return Manifest(
        sweep=doc["sweep"],
        project_version=str(version),
        total_tasks=total,
        points=tuple(points),
        seeds=seeds,
    )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


# -- runs.csv ------------------------------------------------------------------------------


def _number(text: str, where: str, *, empty_ok: bool) -> float:
    if text == "":
        if empty_ok:
            return math.nan
        raise ReportError(f"{where}: empty, expected a number")
    try:
        value = float(text)
    except ValueError:
        raise ReportError(f"{where}: expected a number, got {text!r}") from None
    if not empty_ok and not math.isfinite(value):
        raise ReportError(f"{where}: expected a finite number, got {text!r}")
    return value


def _integer(text: str, where: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ReportError(f"{where}: expected an integer, got {text!r}") from None


def _read_rows(path: Path) -> list[list[str]]:
    if not path.is_file():
        raise ReportError(f"{RUNS_CSV}: missing (the sweep has written no result yet?)")
    try:
        with path.open(newline="", encoding="utf-8") as f:
            return list(csv.reader(f))
    except UnicodeDecodeError:
        raise ReportError(f"{RUNS_CSV}: not UTF-8 text") from None
    except csv.Error as exc:
        raise ReportError(f"{RUNS_CSV}: not CSV: {exc}") from None


def _check_header(header: Sequence[str]) -> tuple[str, ...]:
    for i, column in enumerate(FIXED_COLUMNS):
        if column not in header:
            raise ReportError(f"{RUNS_CSV}: missing column {column!r} (line 1)")
        if header[i] != column:
            raise ReportError(
                f"{RUNS_CSV}: line 1, column {i + 1} is {header[i]!r}, expected {column!r} "
                f"(columns in the order {', '.join(FIXED_COLUMNS)}, then the metrics)"
            )
    metrics = tuple(header[len(FIXED_COLUMNS) :])
    for i, name in enumerate(metrics):
        if not name or name in FIXED_COLUMNS or name in metrics[:i]:
            raise ReportError(f"{RUNS_CSV}: line 1, column {len(FIXED_COLUMNS) + i + 1}: "
                              f"bad or repeated metric name {name!r}")  # fmt: skip
    return metrics


def _parse_run(line: int, row: Sequence[str], metrics: Sequence[str], root: Path) -> Run:
    width = len(FIXED_COLUMNS) + len(metrics)
    if len(row) != width:
        raise ReportError(f"{RUNS_CSV}: line {line}: {len(row)} cells, the header has {width}")
    cell = dict(zip(FIXED_COLUMNS, row, strict=False))

    def where(column: str) -> str:
        return f"{RUNS_CSV}: line {line}, column {column!r}"

    for column in ("point", "key", "scheme", "status"):
        if not cell[column]:
            raise ReportError(f"{where(column)}: empty")
    if not _KEY.fullmatch(cell["key"]):
        raise ReportError(f"{where('key')}: expected 16 hex digits, got {cell['key']!r}")
    if not (root / RUNS_DIR / cell["key"]).is_dir():
        raise ReportError(
            f"{where('key')}: no folder {RUNS_DIR}/{cell['key']}/ for point "
            f"{cell['point']!r} seed {cell['seed']}"
        )
    values = {
        name: _number(text, where(name), empty_ok=True)
        for name, text in zip(metrics, row[len(FIXED_COLUMNS) :], strict=True)
    }
    return Run(
        line=line,
        point=cell["point"],
        key=cell["key"],
        scenario=cell["scenario"],
        targets=cell["targets"],
        scheme=cell["scheme"],
        rate_mbps=_number(cell["rate_mbps"], where("rate_mbps"), empty_ok=False),
        uavs=_integer(cell["uavs"], where("uavs")),
        speed_mps=_number(cell["speed_mps"], where("speed_mps"), empty_ok=False),
        failure_fraction=_number(
            cell["failure_fraction"], where("failure_fraction"), empty_ok=False
        ),
        seed=_integer(cell["seed"], where("seed")),
        status=cell["status"],
        metrics=values,
    )


def _check_consistent(runs: Sequence[Run], manifest: Manifest) -> None:
    """Each point's rows agree on its settings, seeds are planned, no (point, seed) twice."""
    first: dict[str, Run] = {}
    seen: dict[tuple[str, int], int] = {}
    for run in runs:
        where = f"{RUNS_CSV}: line {run.line}"
        if run.point not in manifest.seeds:
            raise ReportError(f"{where}, column 'point': {run.point!r} is not a point of "
                              f"{MANIFEST_JSON}")  # fmt: skip
        if run.seed not in manifest.seeds[run.point]:
            raise ReportError(f"{where}, column 'seed': {run.seed} is not a seed of point "
                              f"{run.point!r} in {MANIFEST_JSON}")  # fmt: skip
        if (run.point, run.seed) in seen:
            raise ReportError(f"{where}: point {run.point!r} seed {run.seed} already on line "
                              f"{seen[run.point, run.seed]}")  # fmt: skip
        seen[run.point, run.seed] = run.line
        ref = first.setdefault(run.point, run)
        for field in (*_POINT_FIELDS, "failure_fraction"):
            if getattr(run, field) != getattr(ref, field):
                raise ReportError(
                    f"{where}, column {field!r}: {getattr(run, field)!r} differs from "
                    f"{getattr(ref, field)!r} on line {ref.line} (same point {run.point!r})"
                )


def load_sweep(root: Path) -> Sweep:
    """Read and validate a sweep's results folder; :class:`ReportError` on the first fault."""
    if not root.is_dir():
        raise ReportError(f"{root}: not a folder")
    try:
        manifest = _load_manifest(root / MANIFEST_JSON)
        rows = _read_rows(root / RUNS_CSV)
        if not rows:
            raise ReportError(f"{RUNS_CSV}: empty (no header line)")
        metrics = _check_header(rows[0])
        runs = [
            _parse_run(i + 2, row, metrics, root)
            for i, row in enumerate(rows[1:])
            if row  # a blank line (a trailing one) carries no run
        ]
        _check_consistent(runs, manifest)
    except ReportError as exc:
        # The messages name files relative to the folder; the caller's reader wants the path.
        raise ReportError(f"{root}/{exc}") from None
    return Sweep(root=root, manifest=manifest, runs=tuple(runs), metric_names=metrics)


# -- coverage.csv --------------------------------------------------------------------------


def load_coverage(path: Path, label: str) -> CoverageCurve | str:
    """A run's coverage curve, or one line (naming ``label``) saying why it cannot be read."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        return f"{label}: missing"
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        return f"{label}: unreadable: {' '.join(str(exc).split())}"
    if not rows:
        return f"{label}: empty (no header line)"
    header = rows[0]
    for column in ("t_s", "mean"):
        if column not in header:
            return f"{label}: missing column {column!r} (line 1)"
    it, im = header.index("t_s"), header.index("mean")
    times: list[float] = []
    percent: list[float] = []
    for n, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            return f"{label}: line {n}: {len(row)} cells, the header has {len(header)}"
        try:
            t = float(row[it])
            p = float(row[im]) if row[im] else math.nan
        except ValueError:
            bad = row[it] if not _is_float(row[it]) else row[im]
            return f"{label}: line {n}: expected a number, got {bad!r}"
        if not math.isfinite(t) or (times and t <= times[-1]):
            return f"{label}: line {n}, column 't_s': {row[it]!r} is not after the line before"
        times.append(t)
        percent.append(p)
    return CoverageCurve(
        times_s=np.asarray(times, dtype=np.float64), percent=np.asarray(percent, dtype=np.float64)
    )


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
