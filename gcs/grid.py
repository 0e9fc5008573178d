"""``gcs grid``: one scenario over every (routing scheme, data rate) point, then a comparison.

    points = plan_grid("scenarios/c4.yaml", ["tc-pipe", "pipe", "aodv"], [1.0, 2.0, 3.5])
    outcome = run_grid(points, seed_count=5, out_dir=Path("results/c4-grid"))

Each point is the scenario with ``routing.scheme`` and ``radio.data_rate_mbps`` set, run by
:func:`gcs.simulate.simulate` (seeds in parallel) into ``DIR/<scheme>-<rate>Mbps/``, a normal
results folder. Every point uses the same seeds. Then the grid files go to ``DIR``:
grid.json (each point's summary, read back from its metrics.json), grid.csv (one row per
point), pdr_vs_rate.png and rb_ru_bars.png. Every point's scenario is validated before any
runs. Ctrl-C (or a seed that stops early) ends the grid after the running point: the grid
files list the points that have results, marked partial.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.results.atomic import atomic_write_bytes, atomic_write_text
from gcs.results.document import FORMAT_VERSION, to_json
from gcs.results.plots import PARTIAL_NOTE
from gcs.results.routing_plots import pdr_vs_rate_png, rb_ru_bars_png
from gcs.results.status import REASON_STATUS, Reason, RunStatus, reasons_to_json, run_status
from uav_agent.config import Scenario, load_scenario

__all__ = [
    "GRID_CSV",
    "GRID_CSV_METRICS",
    "GRID_JSON",
    "PDR_VS_RATE_PNG",
    "RB_RU_BARS_PNG",
    "GridOutcome",
    "GridPoint",
    "grid_csv",
    "parse_rates",
    "parse_schemes",
    "plan_grid",
    "point_dir_name",
    "run_grid",
    "write_grid_files",
]

log = logging.getLogger(__name__)

GRID_JSON = "grid.json"
GRID_CSV = "grid.csv"
PDR_VS_RATE_PNG = "pdr_vs_rate.png"
RB_RU_BARS_PNG = "rb_ru_bars.png"

GRID_CSV_METRICS: tuple[str, ...] = (
    "pdr",
    "route_breaks",
    "route_up_time",
    "route_length",
    "coverage",
    "fairness",
    "delay_mean",
    "control_overhead",
)
"""The metrics of grid.csv, each as ``<name>_mean`` and ``<name>_ci95`` columns."""


@dataclass(frozen=True, slots=True)
class GridPoint:
    """One (scheme, rate) point: its validated scenario and its folder name under DIR."""

    scheme: str
    rate_mbps: float
    scenario: Scenario
    dir_name: str


@dataclass(frozen=True, slots=True)
class GridOutcome:
    """What a grid run wrote: the folder, the grid.json points, whether it stopped early."""

    out_dir: Path
    points: list[dict[str, Any]]
    partial: bool
    reasons: tuple[Reason, ...] = ()
    """Every point's reasons, each detail prefixed with the point's folder name."""

    @property
    def status(self) -> RunStatus:
        return run_status(self.partial, self.reasons)


def point_dir_name(scheme: str, rate_mbps: float) -> str:
    """``<scheme>-<rate>Mbps``, the rate in its shortest form: ``tc-pipe-3.5Mbps``."""
    return f"{scheme}-{rate_mbps:g}Mbps"


def parse_schemes(text: str) -> list[str]:
    """``"tc-pipe,pipe"`` -> ``["tc-pipe", "pipe"]``; empty items and repeats are refused."""
    schemes = [s.strip() for s in text.split(",")]
    if not schemes or any(not s for s in schemes):
        raise ValueError(f"--schemes needs comma-separated names, got {text!r}")
    if len(set(schemes)) != len(schemes):
        raise ValueError(f"--schemes names a scheme twice: {text!r}")
    return schemes


def parse_rates(text: str) -> list[float]:
    """``"1,2,3.5"`` -> ``[1.0, 2.0, 3.5]`` (Mbit/s); non-numbers and repeats are refused."""
    rates: list[float] = []
    for item in text.split(","):
        try:
            rate = float(item)
        except ValueError:
            raise ValueError(
                f"--rates needs comma-separated numbers (Mbit/s), got {text!r}"
            ) from None
        if not math.isfinite(rate):
            raise ValueError(f"--rates: {item.strip()!r} is not a finite number")
        rates.append(rate)
    names = [point_dir_name("", r) for r in rates]
    if len(set(names)) != len(names):
        raise ValueError(f"--rates names a rate twice: {text!r}")
    return rates


def plan_grid(
    scenario_path: str | Path,
    schemes: Sequence[str],
    rates: Sequence[float],
    overrides: Sequence[str] = (),
) -> list[GridPoint]:
    """Load and validate the scenario of every point, schemes outer, rates inner.

    ``overrides`` (``KEY=VALUE``) apply first; the point's scheme and rate then override
    ``routing.scheme`` and ``radio.data_rate_mbps``. Raises ``ScenarioError`` (one line) on
    the first point that is not valid, before anything runs.
    """
    points = []
    for scheme in schemes:
        for rate in rates:
            scenario = load_scenario(
                scenario_path,
                [*overrides, f"routing.scheme={scheme}", f"radio.data_rate_mbps={rate!r}"],
            )
            name = scenario.routing.scheme.value  # the canonical spelling
            points.append(GridPoint(name, float(rate), scenario, point_dir_name(name, rate)))
    return points


SimulateFn = Callable[..., Any]


def run_grid(
    points: Sequence[GridPoint],
    seeds: Sequence[int],
    out_dir: Path,
    *,
    jobs: int | None = None,
    show_progress: bool = True,
    simulate_fn: SimulateFn | None = None,
) -> GridOutcome:
    """Run every point's seeds into ``out_dir/<point>/``, then write the grid files.

    Args:
        points: from :func:`plan_grid`.
        seeds: the seed numbers every point runs.
        out_dir: the grid folder (created if needed).
        jobs: seeds run in parallel (default: one per core).
        show_progress: simulate's progress bar.
        simulate_fn: stands in for :func:`gcs.simulate.simulate` (tests).
    """
    if simulate_fn is None:
        from gcs.simulate import simulate

        simulate_fn = simulate
    out_dir.mkdir(parents=True, exist_ok=True)
    done: list[GridPoint] = []
    partial = False
    for k, point in enumerate(points, start=1):
        target = out_dir / point.dir_name
        log.info(
            "grid point %d/%d: %s at %g Mbit/s, %d seed(s) -> %s",
            k, len(points), point.scheme, point.rate_mbps, len(seeds), target,
        )  # fmt: skip
        try:
            outcome = simulate_fn(
                point.scenario, seeds, target, jobs=jobs, show_progress=show_progress
            )
        except KeyboardInterrupt:
            # simulate handles Ctrl-C itself; this one arrived outside its loop, so the
            # point's folder may be unfinished (or left from an earlier grid): leave it out.
            partial = True
            break
        done.append(point)
        if bool(outcome.partial):
            partial = True
            break
    if len(done) < len(points):
        partial = True
        log.warning("grid stopped early: %d of %d points have results", len(done), len(points))
    entries = [_point_entry(out_dir, p) for p in done]
    reasons = tuple(
        Reason(str(r["code"]), f"{e['dir']}: {r['detail']}")
        for e in entries
        for r in e["reasons"]
        if r.get("code") in REASON_STATUS
    )
    name = points[0].scenario.name if points else ""
    write_grid_files(out_dir, entries, partial, scenario_name=name, seeds=seeds, reasons=reasons)
    return GridOutcome(out_dir, entries, partial, reasons)


def _point_entry(out_dir: Path, point: GridPoint) -> dict[str, Any]:
    """The grid.json entry of a point, its summary read back from its metrics.json."""
    doc = json.loads((out_dir / point.dir_name / "metrics.json").read_text())
    return {
        "scheme": point.scheme,
        "rate_mbps": point.rate_mbps,
        "dir": point.dir_name,
        "partial": bool(doc.get("partial", False)),
        "status": str(doc.get("status", "partial" if doc.get("partial") else "ok")),
        "reasons": list(doc.get("reasons", [])),
        "summary": dict(sorted(doc.get("summary", {}).items())),
    }


def write_grid_files(
    out_dir: Path,
    points: Sequence[Mapping[str, Any]],
    partial: bool,
    *,
    scenario_name: str = "",
    seeds: Sequence[int] = (),
    reasons: Sequence[Reason] = (),
) -> None:
    """grid.csv, the two plots, then grid.json (last: its presence means the rest is there)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / GRID_CSV, grid_csv(points))
    plural = "s" if len(seeds) != 1 else ""
    suffix = f" ({len(seeds)} seed{plural}, mean and 95 % CI)"
    note = f"\n{PARTIAL_NOTE}" if partial else ""
    label = scenario_name or "grid"
    atomic_write_bytes(
        out_dir / PDR_VS_RATE_PNG,
        pdr_vs_rate_png(points, f"{label}: PDR against data rate{suffix}{note}"),
    )
    atomic_write_bytes(
        out_dir / RB_RU_BARS_PNG,
        rb_ru_bars_png(points, f"{label}: route breaks and route up time{suffix}{note}"),
    )
    document = {
        "format_version": FORMAT_VERSION,
        "partial": partial,
        "status": run_status(partial, reasons).value,
        "reasons": reasons_to_json(reasons),
        "scenario": scenario_name,
        "seeds": [int(s) for s in seeds],
        "points": [dict(p) for p in points],
    }
    atomic_write_text(out_dir / GRID_JSON, to_json(document))


def _num(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return ""
    return repr(float(value)) if math.isfinite(value) else ""


def grid_csv(points: Sequence[Mapping[str, Any]]) -> str:
    """CSV text: ``scheme``, ``rate_mbps``, then mean and ci95 of :data:`GRID_CSV_METRICS`.

    A metric a point does not have (or could not measure) is an empty field.
    """
    header = ["scheme", "rate_mbps"]
    for metric in GRID_CSV_METRICS:
        header += [f"{metric}_mean", f"{metric}_ci95"]
    lines = [",".join(header)]
    for p in points:
        summary = p.get("summary") or {}
        cells = [str(p["scheme"]), _num(p["rate_mbps"])]
        for metric in GRID_CSV_METRICS:
            entry = summary.get(metric) or {}
            cells += [_num(entry.get("mean")), _num(entry.get("ci95"))]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"
