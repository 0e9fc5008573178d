"""Test helper: a sweep results folder laid out as docs/report.md's contract says.

``gcs sweep`` writes the real one; these tests need folders with known numbers (and a few
made from real engine runs), so this writes manifest.json, runs.csv and runs/<KEY>/ itself.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.report.load import FIXED_COLUMNS

__all__ = ["RunRow", "write_sweep"]


@dataclass
class RunRow:
    """One (point, seed) with a result; ``coverage`` is (t_s, percent) rows of coverage.csv."""

    scheme: str
    rate_mbps: float
    seed: int
    metrics: dict[str, float | None]
    targets: str = "C1"
    scenario: str = "c1"
    uavs: int = 30
    speed_mps: float = 20.0
    failure_fraction: float = 0.0
    status: str = "ok"
    coverage: list[tuple[float, float]] | None = None
    point: str = ""
    key: str = ""
    run_dir: Path | None = None
    """An existing results folder to copy in as runs/<KEY>/ (a real engine run)."""
    extra: dict[str, str] = field(default_factory=dict)

    def point_id(self) -> str:
        if self.point:
            return self.point
        fail = f"-fail{self.failure_fraction:g}" if self.failure_fraction else ""
        return (
            f"{self.scenario}-{self.uavs}uav-{self.speed_mps:g}mps{fail}-"
            f"{self.scheme}-{self.rate_mbps:g}Mbps"
        )

    def task_key(self) -> str:
        if self.key:
            return self.key
        text = json.dumps([self.point_id(), self.seed], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _cell(value: object) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return repr(float(value)) if isinstance(value, float | int) else str(value)


def write_sweep(
    root: Path,
    rows: Sequence[RunRow],
    *,
    sweep: str = "test-sweep",
    planned: Mapping[str, Sequence[int]] | None = None,
    metric_names: Sequence[str] | None = None,
) -> Path:
    """Write the folder; ``planned`` adds seeds (or points) with no result yet."""
    root.mkdir(parents=True, exist_ok=True)
    points: dict[str, dict[str, Any]] = {}
    for r in rows:
        p = points.setdefault(
            r.point_id(),
            {
                "point": r.point_id(),
                "scenario": r.scenario,
                "targets": r.targets,
                "scheme": r.scheme,
                "rate_mbps": r.rate_mbps,
                "uavs": r.uavs,
                "speed_mps": r.speed_mps,
                "failure_fraction": r.failure_fraction,
                "overrides": {},
                "seeds": [],
            },
        )
        p["seeds"].append(r.seed)
    for point, seeds in (planned or {}).items():
        have = points.setdefault(point, {"point": point, "seeds": []})["seeds"]
        have.extend(s for s in seeds if s not in have)
    for p in points.values():
        p["seeds"] = sorted(p["seeds"])
    total = sum(len(p["seeds"]) for p in points.values())
    manifest = {
        "format_version": 1,
        "sweep": sweep,
        "project_version": "0.0.test",
        "total_tasks": total,
        "points": list(points.values()),
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    names = (
        list(metric_names)
        if metric_names is not None
        else sorted({m for r in rows for m in r.metrics})
    )
    (root / "runs").mkdir(exist_ok=True)
    with (root / "runs.csv").open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow([*FIXED_COLUMNS, *names])
        for r in sorted(rows, key=lambda r: (r.point_id(), r.seed)):
            run_dir = root / "runs" / r.task_key()
            if r.run_dir is not None:
                run_dir.mkdir(parents=True, exist_ok=True)
                for src in r.run_dir.iterdir():
                    if src.is_file():
                        (run_dir / src.name).write_bytes(src.read_bytes())
            else:
                run_dir.mkdir(parents=True, exist_ok=True)
                if r.coverage is not None:
                    lines = [f"t_s,seed_{r.seed},mean"]
                    lines += [f"{t!r},{p!r},{p!r}" for t, p in r.coverage]
                    (run_dir / "coverage.csv").write_text("\n".join(lines) + "\n")
            fixed = [
                r.point_id(), r.task_key(), r.scenario, r.targets, r.scheme, repr(r.rate_mbps),
                str(r.uavs), repr(r.speed_mps), repr(r.failure_fraction), str(r.seed), r.status,
            ]  # fmt: skip
            w.writerow([*fixed, *(_cell(r.metrics.get(m)) for m in names)])
    return root
