"""The engine and lockstep SITL on the same scenario and seeds: every metric side by side.

Default: scenarios/smoke.yaml (10 UAVs, one target, 600 s), seeds 1-5. Prints a markdown
table of mean ± 95 % CI per metric and whether the two agree within their intervals (the
table in docs/sitl.md). docs/sitl.md explains why they are not identical.

Usage: python benchmarks/sitl_equivalence.py [--scenario FILE] [--seeds 5] [--set K=V ...]
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

from gcs.sitl.equivalence import compare, markdown
from uav_agent.config import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "smoke.yaml")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    scenario = load_scenario(args.scenario, args.overrides)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        rows = compare(
            scenario,
            list(range(1, args.seeds + 1)),
            Path(tmp),
            progress=lambda msg: print(f"  {time.monotonic() - t0:6.0f} s  {msg}", flush=True),
        )
    print(
        f"\n{scenario.name}: {scenario.swarm.uavs} UAVs, {scenario.run.duration_s:.0f} s, "
        f"seeds 1-{args.seeds}, scheme {scenario.routing.scheme}\n"
    )
    print(markdown(rows))


if __name__ == "__main__":
    main()
