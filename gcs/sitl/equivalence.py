"""The same scenario and seeds in the in-process engine and as lockstep SITL runs, side by side.

Used by ``benchmarks/sitl_equivalence.py`` (the table in ``docs/sitl.md``) and by the
equivalence test. Why the two do not give identical numbers: ``docs/sitl.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from gcs.engine.swarm import run_seed
from gcs.results.stats import Summary, summarise
from gcs.sitl.run import SitlOptions, SitlRun
from uav_agent.config import Scenario

METRICS = (
    "coverage",
    "fairness",
    "node_degree",
    "bs_connected",
    "components",
    "pdr",
    "route_up_time",
    "route_length",
    "delay_mean",
)


@dataclass(frozen=True, slots=True)
class Row:
    metric: str
    engine: Summary
    sitl: Summary

    @property
    def agree(self) -> bool:
        """The means are within the sum of the two 95 % half-widths (NaN on both sides
        agrees: neither measured it)."""
        a, b = self.engine["mean"], self.sitl["mean"]
        if math.isnan(a) and math.isnan(b):
            return True
        if math.isnan(a) or math.isnan(b):
            return False
        return abs(a - b) <= self.engine["ci95"] + self.sitl["ci95"] + 1e-9


def compare(
    scenario: Scenario,
    seeds: Sequence[int],
    work_dir: Path,
    metrics: Sequence[str] = METRICS,
    progress: Callable[[str], None] | None = None,
) -> list[Row]:
    """Run every seed both ways; one row per metric."""
    engine: dict[str, list[float]] = {m: [] for m in metrics}
    sitl: dict[str, list[float]] = {m: [] for m in metrics}
    for seed in seeds:
        e = run_seed(scenario, seed).metrics.scalars
        if progress is not None:
            progress(f"engine seed {seed} done")
        r = SitlRun(scenario, SitlOptions(out_dir=work_dir / f"seed{seed}", seed=seed)).run()
        if r.partial:
            raise RuntimeError(f"the SITL run of seed {seed} stopped early")
        if progress is not None:
            progress(f"SITL seed {seed} done")
        for m in metrics:
            engine[m].append(float(e.get(m, math.nan)))
            sitl[m].append(float(r.metrics.scalars.get(m, math.nan)))
    return [Row(m, summarise(engine[m]), summarise(sitl[m])) for m in metrics]


def markdown(rows: Sequence[Row]) -> str:
    def cell(s: Summary) -> str:
        return "n/a" if math.isnan(s["mean"]) else f"{s['mean']:.2f} ± {s['ci95']:.2f}"

    lines = [
        "| metric | engine | SITL (lockstep) | agree |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {r.metric} | {cell(r.engine)} | {cell(r.sitl)} | {'yes' if r.agree else 'no'} |"
        for r in rows
    ]
    return "\n".join(lines)
