"""In-process engine speed with routing: wall seconds for C4, 50 UAVs, 3 flows at 3.5 Mbit/s.

Runs target set C4 (three targets, so three flows once they are found) with 50 UAVs at
20 m/s over 3000 s on one core, once per routing scheme, and prints the wall time and the
routing figures of the run (so a speed-up that changes behaviour shows). Issue target: at
most 60 s a run on one core (aim 30).

Usage: python benchmarks/engine_routing_bench.py [--schemes tc-pipe pipe ...] [--uavs 50]
       [--rate 3.5] [--duration 3000] [--seed 1] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from bench_overrides import add_set_option  # this script's own folder

from gcs.engine import SwarmEngine
from uav_agent.config import load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "c4-50uav.yaml"
SCHEMES = ["tc-pipe", "pipe", "concov-pipe", "aodv", "relay"]


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--schemes", nargs="+", default=SCHEMES)
    p.add_argument("--uavs", type=int, default=50)
    p.add_argument("--rate", type=float, default=3.5, help="Mbit/s per flow")
    p.add_argument("--duration", type=float, default=3000.0)
    p.add_argument("--seed", type=int, default=1)
    add_set_option(p)
    args = p.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    for scheme in args.schemes:
        scenario = load_scenario(
            SCENARIO,
            [
                f"swarm.uavs={args.uavs}",
                f"routing.scheme={scheme}",
                f"radio.data_rate_mbps={args.rate}",
                f"run.duration_s={args.duration}",
                f"run.metrics_end_s={args.duration}",
                f"run.metrics_start_s={min(1000.0, args.duration / 3)}",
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
            f"{scheme:12s} {args.uavs} UAVs, {m['flows']:.0f} flows at {args.rate} Mbit/s, "
            f"{args.duration:.0f} s: {wall:.1f} wall s ({cpu:.1f} CPU s); "
            f"PDR {m['pdr']:.1f} %, Rb {m['route_breaks']:.1f}, Ru {m['route_up_time']:.1f} %, "
            f"hops {m['route_length']:.2f}, coverage {m['coverage']:.1f} %",
            flush=True,
        )


if __name__ == "__main__":
    main()
