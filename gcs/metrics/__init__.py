"""Ground-truth swarm metrics (coverage Cv, F, Vf, node degree, BS-connectivity, components)
and the routing metrics (PDR, Rb, Ru, route length, control overhead, delay).

    recorder = SwarmMetricsRecorder.from_scenario(scenario, seed)
    recorder.on_sample(t, positions, alive, searching)  # every sample period, from t = 0
    recorder.take_records(records)               # the target_found records: after-targets
    metrics = recorder.result()                  # SeedMetrics
    routing = routing_metrics(records, ledger, control_bytes, window, n_nodes, end_time_s)
    metrics = metrics.with_scalars(routing.scalars)  # routing.flows -> flows.csv

Definitions, units and the window: docs/results.md.
"""

from gcs.metrics.connectivity import ConnectivitySnapshot, connectivity_snapshot
from gcs.metrics.coverage import jain_index
from gcs.metrics.names import (
    CONTROL_PACKET_TYPES,
    OTHER_CONTROL_TYPES,
    ROUTING_METRICS,
    SWARM_METRICS,
    MetricInfo,
)
from gcs.metrics.recorder import SwarmMetricsRecorder
from gcs.metrics.result import SeedMetrics, TargetFinding
from gcs.metrics.routing import (
    FLOW_ROW_FIELDS,
    FlowRow,
    PacketLedgerLike,
    RoutingSeedResult,
    routing_metrics,
)
from gcs.metrics.window import MetricWindow

__all__ = [
    "CONTROL_PACKET_TYPES",
    "FLOW_ROW_FIELDS",
    "OTHER_CONTROL_TYPES",
    "ROUTING_METRICS",
    "SWARM_METRICS",
    "ConnectivitySnapshot",
    "FlowRow",
    "MetricInfo",
    "MetricWindow",
    "PacketLedgerLike",
    "RoutingSeedResult",
    "SeedMetrics",
    "SwarmMetricsRecorder",
    "TargetFinding",
    "connectivity_snapshot",
    "jain_index",
    "routing_metrics",
]
