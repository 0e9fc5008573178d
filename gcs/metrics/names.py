"""Names, units and one-line meanings of the swarm metrics in ``SeedMetrics.scalars``.

The names are the keys of ``metrics.json``'s ``summary``; users' scripts read them, so they
never change meaning. The routing metrics (:mod:`gcs.metrics.routing`) have their own names
beside these, in :data:`ROUTING_METRICS`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BS_CONNECTED",
    "COMPONENTS",
    "CONTROL_OVERHEAD",
    "CONTROL_PACKET_TYPES",
    "COVERAGE",
    "COVERAGE_TIME_90",
    "DELAY_MEAN",
    "DELAY_P95",
    "DISCOVERIES",
    "FAIRNESS",
    "FLOWS",
    "NODE_DEGREE",
    "OTHER_CONTROL_TYPES",
    "OTHER_PACKET_TYPE",
    "PDR",
    "RELAYS_MEAN",
    "RELAYS_USED",
    "ROUTE_BREAKS",
    "ROUTE_LENGTH",
    "ROUTE_SWITCHES",
    "ROUTE_UP_TIME",
    "ROUTING_METRICS",
    "SWARM_METRICS",
    "TARGETS_FOUND",
    "TARGET_FOUND_LAST",
    "TARGET_FOUND_MEAN",
    "VISIT_FREQUENCY",
    "MetricInfo",
    "control_overhead_name",
    "target_found_name",
]

COVERAGE = "coverage"
FAIRNESS = "fairness"
VISIT_FREQUENCY = "visit_frequency"
NODE_DEGREE = "node_degree"
BS_CONNECTED = "bs_connected"
COMPONENTS = "components"
COVERAGE_TIME_90 = "coverage_time_90"
TARGETS_FOUND = "targets_found"
TARGET_FOUND_LAST = "target_found_last"
TARGET_FOUND_MEAN = "target_found_mean"
TARGET_FOUND = "target_found"

PDR = "pdr"
ROUTE_BREAKS = "route_breaks"
ROUTE_UP_TIME = "route_up_time"
ROUTE_LENGTH = "route_length"
CONTROL_OVERHEAD = "control_overhead"
DELAY_MEAN = "delay_mean"
DELAY_P95 = "delay_p95"
ROUTE_SWITCHES = "route_switches"
DISCOVERIES = "discoveries"
FLOWS = "flows"
RELAYS_USED = "relays_used"
RELAYS_MEAN = "relays_mean"

CONTROL_PACKET_TYPES: tuple[str, ...] = (
    "hello",
    "rreq",
    "rrep",
    "rerr",
    "notify_source",
    "route_setup",
    "pheromone_map",
    "ack",
    "pheromone_map_wide",
)
"""The control packet types (every mesh packet type but data), each with its own
``control_overhead_<type>`` metric, 0 if never sent: every seed has the same metric names,
which the summary over seeds needs."""

OTHER_CONTROL_TYPES: tuple[str, ...] = ("planned_points",)
"""Control packet types counted under ``control_overhead_other`` rather than a name of their
own: types added after :data:`CONTROL_PACKET_TYPES` was fixed for version 0.4.0 (a new metric
name would make one version's runs unmergeable in a sweep's table). Today the gossip rule's
planned-points shares."""

OTHER_PACKET_TYPE = "other"
"""Bytes of any type outside :data:`CONTROL_PACKET_TYPES` go to ``control_overhead_other``."""


def control_overhead_name(packet_type: str) -> str:
    """The metric name of one packet type's control overhead: ``control_overhead_<type>``."""
    return f"{CONTROL_OVERHEAD}_{packet_type}"


def target_found_name(target: int) -> str:
    """The metric name of the time target ``target`` (its index in the scenario's target
    list, from 0) was first found: ``target_found_<k>``."""
    return f"{TARGET_FOUND}_{target}"


@dataclass(frozen=True, slots=True)
class MetricInfo:
    """A scalar metric: its key, unit and meaning (full definitions: docs/results.md)."""

    name: str
    unit: str
    description: str


SWARM_METRICS: tuple[MetricInfo, ...] = (
    MetricInfo(COVERAGE, "%", "Cv: cells scanned at least once in the window (searchers)"),
    MetricInfo(FAIRNESS, "1", "F: Jain's index over per-cell scan counts in the window"),
    MetricInfo(VISIT_FREQUENCY, "scans/cell", "Vf: mean scans per cell in the window"),
    MetricInfo(NODE_DEGREE, "UAVs", "mean number of alive UAVs within R of a UAV (no BS)"),
    MetricInfo(BS_CONNECTED, "%", "alive UAV-time in the BS's component of the unit-disk graph"),
    MetricInfo(COMPONENTS, "components", "mean number of components of the UAV-only graph"),
    MetricInfo(COVERAGE_TIME_90, "s", "first time the cells scanned since t = 0 reach 90 %"),
    MetricInfo(TARGETS_FOUND, "targets", "targets found by the end of the run"),
    MetricInfo(TARGET_FOUND_LAST, "s", "when the last target was found (null unless all were)"),
    MetricInfo(TARGET_FOUND_MEAN, "s", "mean time a target was found (null unless all were)"),
)
"""The swarm metrics every seed has; a scenario with targets adds ``target_found_<k>`` (s)
for each (:func:`target_found_name`)."""

ROUTING_METRICS: tuple[MetricInfo, ...] = (
    MetricInfo(PDR, "%", "PDR: packets delivered to the BS / generated, in-window, all flows"),
    MetricInfo(ROUTE_BREAKS, "breaks/flow", "Rb: route_break records in the window per flow"),
    MetricInfo(ROUTE_UP_TIME, "%", "Ru: share of the observed window a flow's source had a route"),
    MetricInfo(ROUTE_LENGTH, "hops", "time-weighted mean hop count of the active routes"),
    MetricInfo(
        CONTROL_OVERHEAD, "B/s/node", "control bytes sent in the window per second per node"
    ),
    MetricInfo(DELAY_MEAN, "s", "mean end-to-end delay of delivered in-window packets"),
    MetricInfo(DELAY_P95, "s", "95th percentile end-to-end delay of delivered in-window packets"),
    MetricInfo(ROUTE_SWITCHES, "switches/flow", "route_switch records in the window per flow"),
    MetricInfo(DISCOVERIES, "discoveries/flow", "new discoveries (RREQ attempt 0) in the window"),
    MetricInfo(FLOWS, "flows", "flows (target UAVs streaming) started by the end of the window"),
    MetricInfo(RELAYS_USED, "UAVs", "UAVs that held a relay role in the window (Relay)"),
    MetricInfo(RELAYS_MEAN, "UAVs", "mean number of UAVs holding a relay role over the window"),
    *(
        MetricInfo(control_overhead_name(t), "B/s/node", f"control overhead of {t} packets")
        for t in CONTROL_PACKET_TYPES
    ),
    MetricInfo(
        control_overhead_name(OTHER_PACKET_TYPE), "B/s/node", "control overhead of other types"
    ),
)
"""The routing metrics of :func:`gcs.metrics.routing.routing_metrics` (definitions:
docs/results.md)."""
