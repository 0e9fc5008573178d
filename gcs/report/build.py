"""``make_report``: a sweep's results folder to DIR/report/*.png and DIR/report.md.

The figure set is the paper's (docs/report.md): for each setting (target set x UAVs x speed
x failure fraction) PDR against the data rate, route length / Rb / Ru bars, coverage
against time, Cv / F bars; and the failure study for each (target set, UAVs, speed, rate)
swept over more than one failure fraction. A figure whose points the sweep lacks is
skipped, with a line in report.md saying why.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.report import figures
from gcs.report.aggregate import (
    OK_STATUS,
    Cell,
    Setting,
    cell_of,
    runs_by,
    series_of,
    settings_of,
    slug,
)
from gcs.report.coverage import mean_curve, value_at
from gcs.report.load import COVERAGE_CSV, RUNS_CSV, RUNS_DIR, Run, Sweep, load_coverage, load_sweep
from gcs.report.markdown import Entry, Part, Table, fmt_cell, render
from gcs.results.atomic import atomic_write_bytes, atomic_write_text
from gcs.results.routing_plots import BarPanel

__all__ = ["COVERAGE_MARKS", "REPORT_DIR", "REPORT_MD", "make_report"]

log = logging.getLogger(__name__)

REPORT_MD = "report.md"
REPORT_DIR = "report"
COVERAGE_MARKS = 5
"""Coverage tables give the mean curve at this many evenly spaced times, the last at the end."""

_NAMES = {
    "pdr": "PDR (%)",
    "route_length": "route length (hops)",
    "route_breaks": "Rb",
    "route_up_time": "Ru (%)",
    "coverage": "Cv (%)",
    "fairness": "F",
}

ROUTING_INTRO = (
    "Mean route length (hops), route breaks per flow (Rb) and route up time (Ru, %) per "
    "scheme, a group of bars per rate, 95 % CI; one figure per setting."
)
COVERAGE_INTRO = (
    "Mean coverage Cv (% of cells scanned in the metric window) and coverage fairness F "
    "(Jain's index of scans per cell) per scheme, a group of bars per rate, 95 % CI; one "
    "figure per setting."
)

Group = tuple[Setting, str, float]


@dataclass
class _Context:
    """The sweep, grouped once, and the PNGs made so far (name -> bytes)."""

    sweep: Sweep
    groups: Mapping[Group, list[Run]]
    order: dict[str, int]
    """Series label -> its index in the sweep (manifest order): its colour everywhere."""
    partial_note: str
    pngs: dict[str, bytes] = field(default_factory=dict)
    dropped: list[str] = field(default_factory=list)

    def series_in(self, setting: Setting) -> list[str]:
        names = {s for (st, s, _) in self.groups if st == setting}
        return sorted(names, key=self.order.__getitem__)

    def rates_in(self, setting: Setting) -> list[float]:
        return sorted({r for (st, _, r) in self.groups if st == setting})

    def cell(self, setting: Setting, series: str, rate: float, metric: str) -> Cell:
        return cell_of(self.groups.get((setting, series, rate), []), metric)

    def title(self, text: str) -> str:
        return f"{text}\n{self.partial_note}" if self.partial_note else text

    def add_png(self, stem: str, data: bytes) -> str:
        """Keep a PNG under a unique name; returns its link relative to report.md."""
        name, k = f"{slug(stem)}.png", 2
        while name in self.pngs:
            name, k = f"{slug(stem)}-{k}.png", k + 1
        self.pngs[name] = data
        return f"{REPORT_DIR}/{name}"


def _context(sweep: Sweep) -> _Context:
    labels = series_of(sweep)
    index = {p: i for i, p in enumerate(sweep.manifest.points)}
    order: dict[str, int] = {}
    for point in sorted(labels, key=index.__getitem__):
        order.setdefault(labels[point], len(order))
    missing = sweep.manifest.total_tasks - len(sweep.runs)
    not_ok = sum(1 for r in sweep.runs if r.status != OK_STATUS)
    note = ""
    if missing > 0 or not_ok:
        note = f"PARTIAL SWEEP ({len(sweep.runs) - not_ok} of {sweep.manifest.total_tasks} runs ok)"
    return _Context(sweep=sweep, groups=runs_by(sweep), order=order, partial_note=note)


def _points(ctx: _Context, setting: Setting, metrics: Sequence[str]) -> list[dict[str, Any]]:
    """routing_plots' points for a setting; every series of the sweep keeps its colour index
    (a series absent here is a point with no summary, which draws nothing)."""
    rates = ctx.rates_in(setting)
    present = set(ctx.series_in(setting))
    out: list[dict[str, Any]] = []
    for series in sorted(ctx.order, key=ctx.order.__getitem__):
        if series not in present:
            out.append({"scheme": series, "rate_mbps": rates[0], "summary": {}})
            continue
        for rate in rates:
            if (setting, series, rate) not in ctx.groups:
                continue
            summary = {}
            for m in metrics:
                c = ctx.cell(setting, series, rate, m)
                summary[m] = {"mean": c.mean, "ci95": c.ci95}
            out.append({"scheme": series, "rate_mbps": rate, "summary": summary})
    return out


def _has_values(ctx: _Context, setting: Setting, metrics: Sequence[str]) -> bool:
    return any(
        ctx.cell(setting, s, r, m).n > 0
        for s in ctx.series_in(setting)
        for r in ctx.rates_in(setting)
        for m in metrics
    )


def _no_values(ctx: _Context, metrics: Sequence[str]) -> str:
    absent = [m for m in metrics if m not in ctx.sweep.metric_names]
    if absent:
        return f"{RUNS_CSV} has no column {', '.join(repr(m) for m in absent)}"
    return f"no ok run of this setting has a value of {' or '.join(metrics)}"


def _rate_table(ctx: _Context, setting: Setting, metric: str) -> Table:
    rates = ctx.rates_in(setting)
    rows = tuple(
        (series, *(fmt_cell(ctx.cell(setting, series, r, metric)) for r in rates))
        for series in ctx.series_in(setting)
    )
    return Table(("scheme", *(f"{r:g} Mbit/s" for r in rates)), rows)


def _metric_table(ctx: _Context, setting: Setting, metrics: Sequence[str]) -> Table:
    rows = tuple(
        (
            series,
            f"{rate:g}",
            *(fmt_cell(ctx.cell(setting, series, rate, m)) for m in metrics),
        )
        for series in ctx.series_in(setting)
        for rate in ctx.rates_in(setting)
        if (setting, series, rate) in ctx.groups
    )
    return Table(("scheme", "rate (Mbit/s)", *(_NAMES.get(m, m) for m in metrics)), rows)


# -- the parts -----------------------------------------------------------------------------


def _pdr_part(ctx: _Context, settings: Sequence[Setting]) -> Part:
    part = Part(
        "PDR against data rate",
        "Mean packet delivery ratio (%) against the data rate per target, one line per scheme, "
        "error bars the 95 % CI over seeds; one figure per setting.",
    )
    for setting in settings:
        title = f"PDR, {setting.title}"
        if not _has_values(ctx, setting, ["pdr"]):
            part.entries.append(Entry(title, skipped=_no_values(ctx, ["pdr"])))
            continue
        png = figures.pdr_png(_points(ctx, setting, ["pdr"]), ctx.title(title))
        link = ctx.add_png(f"pdr_vs_rate-{setting.slug}", png)
        part.entries.append(Entry(title, link, tables=(_rate_table(ctx, setting, "pdr"),)))
    return part


def _bars_part(
    ctx: _Context,
    settings: Sequence[Setting],
    heading: str,
    intro: str,
    stem: str,
    panels: Sequence[BarPanel],
) -> Part:
    part = Part(heading, intro)
    metrics = [m for m, _, _ in panels]
    for setting in settings:
        title = f"{heading}, {setting.title}"
        if not _has_values(ctx, setting, metrics):
            part.entries.append(Entry(title, skipped=_no_values(ctx, metrics)))
            continue
        png = figures.bars_png(_points(ctx, setting, metrics), panels, ctx.title(title))
        link = ctx.add_png(f"{stem}-{setting.slug}", png)
        part.entries.append(Entry(title, link, tables=(_metric_table(ctx, setting, metrics),)))
    return part


def _coverage_part(ctx: _Context, settings: Sequence[Setting]) -> Part:
    part = Part(
        "Coverage against time",
        "Cells scanned since t = 0 (%) against simulated time: per scheme, the mean over its "
        "ok runs (every seed and rate of the setting) of each run's coverage.csv `mean` "
        "column. The table gives the mean curve at evenly spaced times.",
    )
    for setting in settings:
        title = f"Coverage against time, {setting.title}"
        curves: list[figures.Curve] = []
        counts: dict[str, int] = {}
        for series in ctx.series_in(setting):
            loaded = []
            for rate in ctx.rates_in(setting):
                for run in ctx.groups.get((setting, series, rate), []):
                    if run.status != OK_STATUS:
                        continue
                    label = (
                        f"{RUNS_DIR}/{run.key}/{COVERAGE_CSV} (point {run.point} seed {run.seed})"
                    )
                    got = load_coverage(ctx.sweep.run_dir(run) / COVERAGE_CSV, label)
                    if isinstance(got, str):
                        log.warning("left out of the coverage curves: %s", got)
                        ctx.dropped.append(got)
                    elif len(got.times_s):
                        loaded.append(got)
            times, mean = mean_curve(loaded)
            if len(times) and np.isfinite(mean).any():
                curves.append((series, times, mean))
                counts[series] = len(loaded)
        if not curves:
            part.entries.append(
                Entry(title, skipped=f"no ok run of this setting has a readable {COVERAGE_CSV}")
            )
            continue
        png = figures.coverage_time_png(curves, ctx.order, ctx.title(title))
        link = ctx.add_png(f"coverage_time-{setting.slug}", png)
        end = max(float(t[-1]) for _, t, _ in curves)
        marks = [end * (k + 1) / COVERAGE_MARKS for k in range(COVERAGE_MARKS)]
        rows = tuple(
            (name, str(counts[name]), *(_pct(value_at(t, p, m)) for m in marks))
            for name, t, p in curves
        )
        table = Table(("scheme", "runs", *(f"t = {m:g} s" for m in marks)), rows)
        part.entries.append(Entry(title, link, tables=(table,)))
    return part


def _pct(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{v:.4g}"


def _failure_part(ctx: _Context) -> Part:
    part = Part(
        "Failure study",
        "PDR, Ru, Rb and Cv against the percentage of UAVs failing (each at a time uniform in "
        "the failure window), one line per scheme with 95 % CI error bars; one figure per "
        "target set, UAVs, speed and rate swept over more than one failure fraction.",
    )
    metrics = [m for m, _, _ in figures.FAILURE_PANELS]
    studies: dict[tuple[str, int, float, float], set[float]] = {}
    for setting, _, rate in ctx.groups:
        key = (setting.targets, setting.uavs, setting.speed_mps, rate)
        studies.setdefault(key, set()).add(setting.failure_fraction)
    swept = sorted(k for k, fractions in studies.items() if len(fractions) > 1)
    if not swept:
        part.entries.append(
            Entry(
                "Failure study",
                skipped="the sweep has no target set, UAVs, speed and rate at more than one "
                "failure fraction",
            )
        )
        return part
    for targets, uavs, speed, rate in swept:
        title = f"Failure study, {targets}, {uavs} UAVs at {speed:g} m/s, {rate:g} Mbit/s"
        fractions = sorted(studies[targets, uavs, speed, rate])
        series: dict[str, dict[float, dict[str, Cell]]] = {}
        for name in sorted(ctx.order, key=ctx.order.__getitem__):
            for fraction in fractions:
                group = (Setting(targets, uavs, speed, fraction), name, rate)
                if group in ctx.groups:
                    cells = {m: cell_of(ctx.groups[group], m) for m in metrics}
                    series.setdefault(name, {})[fraction] = cells
        if not any(
            c.n for by_f in series.values() for cells in by_f.values() for c in cells.values()
        ):
            part.entries.append(Entry(title, skipped=_no_values(ctx, metrics)))
            continue
        png = figures.failure_png(series, ctx.order, ctx.title(title))
        link = ctx.add_png(f"failure-{targets}-{uavs}uav-{speed:g}mps-{rate:g}Mbps", png)
        rows = tuple(
            (name, f"{fraction * 100:g}", *(fmt_cell(cells[m]) for m in metrics))
            for name, by_f in series.items()
            for fraction, cells in by_f.items()
        )
        table = Table(("scheme", "failing (%)", *(_NAMES[m] for m in metrics)), rows)
        part.entries.append(Entry(title, link, tables=(table,)))
    return part


# -- the whole report ----------------------------------------------------------------------


def _header(ctx: _Context, n_figures: int) -> list[str]:
    m = ctx.sweep.manifest
    runs = ctx.sweep.runs
    by_status: dict[str, int] = {}
    for r in runs:
        by_status[r.status] = by_status.get(r.status, 0) + 1
    missing = max(0, m.total_tasks - len(runs))
    points = f"{len(m.points)} point" + ("" if len(m.points) == 1 else "s")
    statuses = ", ".join(f"{k} {v}" for k, v in sorted(by_status.items())) or "none"
    lines = [
        f"# Sweep report: {m.sweep}",
        "",
        f"- project version: {m.project_version or 'unknown'}",
        f"- runs: {m.total_tasks} planned ({points}), {len(runs)} with a result ({statuses}), "
        f"{missing} without",
        f"- done (ok): {by_status.get(OK_STATUS, 0)}; failed: {by_status.get('failed', 0)}",
        f"- figures: {n_figures}, in `{REPORT_DIR}/`",
        "",
        "Every number is a mean over the seeds of a point with status ok, ± the half width of "
        "its Student-t 95 % confidence interval (gcs.results.stats), and n, the seeds with a "
        f"value; computed from `{RUNS_CSV}`.",
    ]
    if ctx.partial_note:
        lines += [
            "",
            f"**Partial sweep**: {missing} of {m.total_tasks} runs have no result and "
            f"{len(runs) - by_status.get(OK_STATUS, 0)} did not end ok; the figures show the "
            "ok runs only (their titles say PARTIAL SWEEP).",
        ]
    return lines


def make_report(results_dir: Path) -> Path:
    """Write ``results_dir``/report/*.png and ``results_dir``/report.md; return report.md.

    Raises :class:`gcs.report.ReportError` (one line) on a missing or malformed input.
    PNGs of an earlier report that this one does not make are removed.
    """
    sweep = load_sweep(results_dir)
    ctx = _context(sweep)
    settings = settings_of(sweep.runs)
    parts = [
        _pdr_part(ctx, settings),
        _bars_part(ctx, settings, "Route length, Rb and Ru", ROUTING_INTRO, "routing_bars",
                   figures.ROUTING_PANELS),
        _coverage_part(ctx, settings),
        _bars_part(ctx, settings, "Cv and F", COVERAGE_INTRO, "coverage_bars",
                   figures.COVERAGE_PANELS),
        _failure_part(ctx),
    ]  # fmt: skip
    if not sweep.runs:
        parts = [Part("Figures", f"None: {RUNS_CSV} has no run yet.")]
    out = results_dir / REPORT_DIR
    out.mkdir(exist_ok=True)
    for name, data in ctx.pngs.items():
        atomic_write_bytes(out / name, data)
    for stale in sorted(out.glob("*.png")):
        if stale.name not in ctx.pngs:
            stale.unlink()
    text = render(_header(ctx, len(ctx.pngs)), parts, ctx.dropped)
    path = results_dir / REPORT_MD
    atomic_write_text(path, text)
    return path
