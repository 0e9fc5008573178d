"""Names, units and one-line meanings of the swarm metrics in ``SeedMetrics.scalars``.

The names are the keys of ``metrics.json``'s ``summary``; users' scripts read them, so they
never change meaning. Routing metrics (a later module) add their own names beside these.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BS_CONNECTED",
    "COMPONENTS",
    "COVERAGE",
    "FAIRNESS",
    "NODE_DEGREE",
    "SWARM_METRICS",
    "VISIT_FREQUENCY",
    "MetricInfo",
]

COVERAGE = "coverage"
FAIRNESS = "fairness"
VISIT_FREQUENCY = "visit_frequency"
NODE_DEGREE = "node_degree"
BS_CONNECTED = "bs_connected"
COMPONENTS = "components"


@dataclass(frozen=True, slots=True)
class MetricInfo:
    """A scalar metric: its key, unit and meaning (full definitions: docs/results.md)."""

    name: str
    unit: str
    description: str


SWARM_METRICS: tuple[MetricInfo, ...] = (
    MetricInfo(COVERAGE, "%", "Cv: cells scanned at least once in the window"),
    MetricInfo(FAIRNESS, "1", "F: Jain's index over per-cell scan counts in the window"),
    MetricInfo(VISIT_FREQUENCY, "scans/cell", "Vf: mean scans per cell in the window"),
    MetricInfo(NODE_DEGREE, "nodes", "mean number of alive nodes (UAVs, BS) within R of a UAV"),
    MetricInfo(BS_CONNECTED, "%", "alive UAV-time with a multi-hop path to the BS"),
    MetricInfo(COMPONENTS, "components", "mean number of connected components (UAVs + BS)"),
)
