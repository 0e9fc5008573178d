"""SITL speed and memory: lockstep runs of 600 simulated seconds on this machine.

Two cases (issue 5): 30 UAVs with one flow at 1 Mbit/s, and 50 UAVs with three flows at
2 Mbit/s (targets near the BS so the flows start early; the line says how many did). For each
it prints simulated seconds per wall second, the total CPU seconds of every process of the
run (this ground station, fw-sim, the agents) and the sum of their peak resident set sizes
(VmHWM, read from /proc just before the run ends). Targets on 2 cores: >= 10x real time for
30 UAVs, >= 5x for 50, <= 4 GiB in all.

Usage: python benchmarks/sitl_bench.py [--cases 30 50] [--duration 600] [--seed 1] [--out DIR]

``--out DIR`` keeps each case's results in ``DIR/uavsN`` (``metrics.json``, ``events.jsonl``):
two versions' runs of the same seed must give the same files (a lockstep run repeats).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import tempfile
import time
from pathlib import Path

from gcs.sitl.run import LiveStatus, SitlOptions, SitlRun
from uav_agent.config import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "sitl-small.yaml"
CASES = {
    30: ("[[3200, 1000]]", 1.0),
    50: ("[[3200, 1000], [3000, 900], [2700, 800]]", 2.0),
}
TICKS = os.sysconf("SC_CLK_TCK")


def _proc(pid: int) -> tuple[float, int]:
    """CPU seconds and peak RSS (bytes) of a live process, from /proc."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(stat[11]) + int(stat[12])) / TICKS
        hwm = 0
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                hwm = int(line.split()[1]) * 1024
        return cpu, hwm
    except (OSError, IndexError, ValueError):
        return 0.0, 0


def run_case(
    uavs: int, duration: float, seed: int, out: Path | None = None, *, fork: bool = True
) -> None:
    targets, rate = CASES[uavs]
    scenario = load_scenario(
        SCENARIO,
        [
            f"swarm.uavs={uavs}",
            f"targets.positions_m={targets}",
            f"radio.data_rate_mbps={rate}",
            f"run.duration_s={duration}",
            f"run.metrics_end_s={duration}",
        ],
    )
    children: dict[int, tuple[float, int]] = {}
    names: dict[int, str] = {}

    def progress(st: LiveStatus) -> None:
        # Sample every child near the end (and now and then): the last sample is what counts.
        if st.t >= duration - 0.5 or round(st.t * 5) % 250 == 0:
            for name, pid in st.pids.items():
                children[pid] = _proc(pid)
                names[pid] = name

    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(tmp) if out is None else out / f"uavs{uavs}"
        options = SitlOptions(out_dir=out_dir, seed=seed)
        if not fork:  # named only when off: the bench also measures versions before it
            options = dataclasses.replace(options, fork_agents=False)
        t0 = time.monotonic()
        cpu0 = time.process_time()
        result = SitlRun(scenario, options, progress).run()
        wall = time.monotonic() - t0
        own_cpu = time.process_time() - cpu0
    own_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    cpu = own_cpu + sum(c for c, _ in children.values())
    rss = own_rss + sum(r for _, r in children.values())
    s = result.metrics.scalars
    print(
        f"{uavs} UAVs, {len(CASES[uavs][0].split('], ['))} target(s) at {rate:g} Mbit/s, "
        f"{result.sim_time_s:.0f} simulated s: {result.sim_time_s / wall:.1f}x real time "
        f"({wall:.1f} wall s), {cpu:.0f} CPU s over {len(children) + 1} processes, "
        f"peak RSS {rss / 2**30:.2f} GiB; flows {s.get('flows', 0):.0f}, "
        f"PDR {s.get('pdr', float('nan')):.1f} %, coverage {s.get('coverage', 0):.1f} %"
    )
    fw = sum(c for pid, (c, _) in children.items() if names[pid] == "fw-sim")
    zygote = sum(c for pid, (c, _) in children.items() if names[pid] == "zygote")
    agents = [c for pid, (c, _) in children.items() if names[pid].startswith("uav")]
    agent_rss = max((r for pid, (_, r) in children.items() if names[pid] != "fw-sim"), default=0)
    print(
        f"  CPU s: ground station {own_cpu:.1f}, fw-sim {fw:.1f}, agents {sum(agents):.1f} "
        f"({sum(agents) / max(1, len(agents)):.2f} each), agents' zygote {zygote:.1f}; "
        f"RSS MiB: ground station {own_rss / 2**20:.0f}, "
        f"agent {agent_rss / 2**20:.0f} (max); {result.counters.get('phases', 0)} phases"
    )


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--cases", nargs="+", type=int, default=[30, 50], choices=sorted(CASES))
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="keep each case's results here")
    p.add_argument(
        "--no-fork",
        action="store_true",
        help="start each agent in its own interpreter instead of forking it from the zygote",
    )
    args = p.parse_args()
    for uavs in args.cases:
        run_case(uavs, args.duration, args.seed, args.out, fork=not args.no_fork)


if __name__ == "__main__":
    main()
