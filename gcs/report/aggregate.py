"""Grouping a sweep's runs into the paper's settings and series, and their statistics.

A *setting* is what one of the paper's figures holds fixed: target set x UAVs x speed x
failure fraction. Within a setting, a *series* is one line or one colour of bars: the
routing scheme. When two points of a setting share a scheme and a rate (a sweep that varies
some other field with ``--set``), the series is named ``scheme (scenario)``, and if that
still collides, after the point id, so no two points are ever pooled.

Means and 95 % CIs come from :func:`gcs.results.stats.summarise` over the runs whose
status is ``ok``: a partial run (a seed stopped early) measured a shorter window, and a
failed one measured nothing.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from gcs.report.load import Run, Sweep
from gcs.results.stats import summarise

__all__ = [
    "OK_STATUS",
    "Cell",
    "Setting",
    "cell_of",
    "series_of",
    "settings_of",
    "slug",
]

OK_STATUS = "ok"
"""The run status whose metrics enter the statistics."""


@dataclass(frozen=True, slots=True, order=True)
class Setting:
    """Target set x UAVs x speed x failure fraction (targets: the scenario when unnamed)."""

    targets: str
    uavs: int
    speed_mps: float
    failure_fraction: float

    @property
    def title(self) -> str:
        fail = f", {self.failure_fraction * 100:g} % failing" if self.failure_fraction else ""
        return f"{self.targets}, {self.uavs} UAVs at {self.speed_mps:g} m/s{fail}"

    @property
    def slug(self) -> str:
        return slug(
            f"{self.targets}-{self.uavs}uav-{self.speed_mps:g}mps-"
            f"fail{self.failure_fraction * 100:g}"
        )


@dataclass(frozen=True, slots=True)
class Cell:
    """One metric over the seeds of one point: mean, 95 % CI half width, finite values."""

    mean: float
    ci95: float
    n: int


def slug(text: str) -> str:
    """A file-name-safe form: letters, digits, '.', '_' and '-' only."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "_"


def setting_of(run: Run) -> Setting:
    return Setting(run.targets or run.scenario, run.uavs, run.speed_mps, run.failure_fraction)


def settings_of(runs: Iterable[Run]) -> list[Setting]:
    """The distinct settings, sorted (targets, UAVs, speed, failure fraction)."""
    return sorted({setting_of(r) for r in runs})


def series_of(sweep: Sweep) -> dict[str, str]:
    """Point id -> its series label within its setting (see the module docstring)."""
    by_setting: dict[Setting, list[Run]] = {}
    first: dict[str, Run] = {}
    for run in sweep.runs:
        if run.point not in first:
            first[run.point] = run
            by_setting.setdefault(setting_of(run), []).append(run)
    labels: dict[str, str] = {}
    for reps in by_setting.values():
        naming = (
            lambda r: r.scheme,
            lambda r: f"{r.scheme} ({r.scenario})",
            lambda r: f"{r.scheme} [{r.point}]",
        )
        for name in naming:
            keys = [(name(r), r.rate_mbps) for r in reps]
            if len(set(keys)) == len(keys):
                break
        labels.update({r.point: name(r) for r in reps})
    return labels


def cell_of(runs: Sequence[Run], metric: str) -> Cell:
    """``metric`` over the ``ok`` runs among ``runs`` (NaN mean when none has a value)."""
    values = [r.metrics.get(metric, math.nan) for r in runs if r.status == OK_STATUS]
    s = summarise(values)
    n = sum(1 for v in values if math.isfinite(v))
    return Cell(mean=s["mean"], ci95=s["ci95"], n=n)


def runs_by(sweep: Sweep) -> Mapping[tuple[Setting, str, float], list[Run]]:
    """(setting, series, rate) -> its runs, in runs.csv order."""
    labels = series_of(sweep)
    out: dict[tuple[Setting, str, float], list[Run]] = {}
    for run in sweep.runs:
        out.setdefault((setting_of(run), labels[run.point], run.rate_mbps), []).append(run)
    return out
