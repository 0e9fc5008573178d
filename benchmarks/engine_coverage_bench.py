"""In-process engine speed: wall seconds and simulated seconds per wall second.

Runs BS-CAP (beta = 1.5, no targets, no routing traffic) for 30 and 50 UAVs over 3000 s on one
core and prints, for each, the wall time, simulated seconds per wall second and the coverage
and connectivity figures of the run (so a speed-up that changes behaviour shows).

Usage: python benchmarks/engine_coverage_bench.py [--uavs 30 50] [--duration 3000] [--seed 1]
       [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from bench_overrides import add_set_option  # this script's own folder

from gcs.engine import SwarmEngine
from uav_agent.config import load_scenario

DEFAULTS = Path(__file__).resolve().parents[1] / "scenarios" / "defaults.yaml"


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--uavs", type=int, nargs="+", default=[30, 50])
    p.add_argument("--duration", type=float, default=3000.0)
    p.add_argument("--seed", type=int, default=1)
    add_set_option(p)
    args = p.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    for n in args.uavs:
        scenario = load_scenario(
            DEFAULTS,
            [
                f"swarm.uavs={n}",
                f"run.duration_s={args.duration}",
                f"run.metrics_end_s={args.duration}",
                f"run.metrics_start_s={min(1000.0, args.duration / 3)}",
                "targets.set=null",
                "targets.positions_m=[]",
                "routing.scheme=aodv",
                *args.set,
            ],
        )
        engine = SwarmEngine(scenario, args.seed)
        cpu0 = time.process_time()
        wall0 = time.perf_counter()
        result = engine.run()
        wall = time.perf_counter() - wall0
        cpu = time.process_time() - cpu0
        m = result.metrics.scalars
        print(
            f"{n} UAVs x {args.duration:.0f} s: {wall:.1f} wall s ({cpu:.1f} CPU s), "
            f"{args.duration / wall:.0f} simulated s per wall s; coverage {m['coverage']:.1f} %, "
            f"degree {m['node_degree']:.2f}, BS-connected {m['bs_connected']:.1f} %"
        )


if __name__ == "__main__":
    main()
