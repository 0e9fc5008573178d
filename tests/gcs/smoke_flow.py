"""A short smoke run with a flow: the target 600 m from the BS is found, and its route is up,
within the 150 s (the metric window and the failures are inside the run)."""

from __future__ import annotations

from pathlib import Path

SMOKE = Path(__file__).resolve().parents[2] / "scenarios" / "smoke.yaml"
FLOW = [
    "swarm.uavs=6",
    "targets.positions_m=[[3000,800]]",
    "run.duration_s=150",
    "run.metrics_start_s=50",
    "run.metrics_end_s=150",
    "failures.window_start_s=50",
    "failures.window_end_s=150",
]
