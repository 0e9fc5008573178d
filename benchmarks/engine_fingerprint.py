"""Fingerprints of engine runs: prove that a speed-up changed no result.

Runs a fixed set of short engine runs that between them take every path of the core
(BS-CAP with and without the oracle rule, whole-map merge, ConCov, random waypoint, AODV,
Pipe, TC-Pipe, Relay, failures, 40 m/s) and prints, for each, a SHA-256 of its metrics,
records and counters. Save the fingerprints before a change and compare after it: any
difference means the change altered behaviour, not just speed.

Usage:
    python benchmarks/engine_fingerprint.py --save before.json
    python benchmarks/engine_fingerprint.py --compare before.json   # exit 1 on a difference
    python benchmarks/engine_fingerprint.py --only cov50 relay      # a subset
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import sys
import time
from pathlib import Path

from gcs.engine import SwarmEngine
from uav_agent.config import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
NO_TARGETS = ["targets.set=null", "targets.positions_m=[]"]


def _window(duration: float, start: float) -> list[str]:
    return [
        f"run.duration_s={duration}",
        f"run.metrics_start_s={start}",
        f"run.metrics_end_s={duration}",
    ]


CASES: dict[str, tuple[str, list[str]]] = {
    "cov50": (
        "defaults.yaml",
        ["swarm.uavs=50", "routing.scheme=aodv", *NO_TARGETS, *_window(1200, 400)],
    ),
    "c4tcpipe": ("c4.yaml", _window(900, 300)),
    "c1pipe_fail": (
        "c1-fail30.yaml",
        [
            "routing.scheme=pipe",
            "failures.window_start_s=400",
            "failures.window_end_s=1200",
            *_window(1500, 300),
        ],
    ),
    "c4aodv40": ("c4-40ms.yaml", ["routing.scheme=aodv", *_window(700, 200)]),
    # C3: the target is found early, so relays take their roles (C1's is not found by 700 s).
    "relay": ("c3.yaml", ["routing.scheme=relay", *_window(700, 200)]),
    "relay40": (
        "c3.yaml",
        ["routing.scheme=relay", "swarm.speed_mps=40", "swarm.uavs=30", *_window(700, 200)],
    ),
    "concov": ("c4.yaml", ["routing.scheme=concov-pipe", *_window(700, 200)]),
    "random_waypoint": (
        "defaults.yaml",
        ["mobility.model=random-waypoint", "routing.scheme=aodv", *_window(500, 100)],
    ),
    "oracle_whole_map": (
        "c2.yaml",
        ["mobility.connectivity=oracle", "mobility.merge=whole-map", *_window(500, 100)],
    ),
}
SEED = 3


def fingerprint(name: str) -> tuple[str, float]:
    """SHA-256 of the run's metrics, records and counters, and its wall time."""
    path, overrides = CASES[name]
    scenario = load_scenario(SCENARIOS / path, overrides)
    t0 = time.perf_counter()
    result = SwarmEngine(scenario, SEED).run()
    wall = time.perf_counter() - t0
    records = [
        (r.time_s, r.node_id, r.kind, json.dumps(r.details, sort_keys=True, default=str))
        for r in result.records
    ]
    blob = json.dumps(
        {"metrics": result.metrics.scalars, "records": records, "counters": result.counters},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest(), wall


def main() -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument("--save", type=Path, help="write the fingerprints to this JSON file")
    group.add_argument("--compare", type=Path, help="compare with a file written by --save")
    p.add_argument("--only", nargs="+", choices=sorted(CASES), help="run only these cases")
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    reference: dict[str, str] = {}
    if args.compare is not None:
        reference = json.loads(args.compare.read_text())
    found: dict[str, str] = {}
    differ = 0
    for name in args.only or list(CASES):
        digest, wall = fingerprint(name)
        found[name] = digest
        verdict = ""
        if args.compare is not None:
            same = reference.get(name) == digest
            differ += not same
            verdict = "same" if same else "DIFFERENT"
        sys.stdout.write(f"{name:18s} {digest[:16]}  {wall:6.1f} s  {verdict}\n")
    if args.save is not None:
        args.save.write_text(json.dumps(found, indent=1) + "\n")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
