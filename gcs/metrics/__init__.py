"""Ground-truth swarm metrics: coverage (Cv, F, Vf), node degree, BS-connectivity, components.

    recorder = SwarmMetricsRecorder(grid, bs_position, radio_range, (1000.0, 3000.0), n_uavs=30)
    recorder.on_sample(t, positions, alive)      # every sample period, from t = 0
    metrics = recorder.result()                  # SeedMetrics

Definitions, units and the window: docs/results.md.
"""

from gcs.metrics.connectivity import ConnectivitySnapshot, connectivity_snapshot
from gcs.metrics.coverage import jain_index
from gcs.metrics.names import SWARM_METRICS, MetricInfo
from gcs.metrics.recorder import SwarmMetricsRecorder
from gcs.metrics.result import SeedMetrics
from gcs.metrics.window import MetricWindow

__all__ = [
    "SWARM_METRICS",
    "ConnectivitySnapshot",
    "MetricInfo",
    "MetricWindow",
    "SeedMetrics",
    "SwarmMetricsRecorder",
    "connectivity_snapshot",
    "jain_index",
]
