"""BS-CAP's BS-connectivity rules side by side: the fidelity table of docs/bscap.md.

For each swarm (30 UAVs at 20 m/s, 50 at 20 m/s, 30 at 40 m/s; BS-CAP, beta 1.5, no
targets, the paper's 1000-3000 s window) and each rule (oracle, distributed, gossip,
one-hop), runs ``gcs simulate`` over the seeds and prints one markdown row: mean and 95 % CI
of Cv, F, the node degree, the share of UAV-time BS-connected, the components and the time
to 90 % coverage. The published simulator's figures for the first swarm are 84.4 % BS-connected,
1.91 components, degree 3.49, Cv 92.6 %, F 0.682.

    python benchmarks/connectivity_rules.py --seeds 5 --jobs 2 --out results/connectivity
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
from pathlib import Path

SWARMS = {
    "30 UAVs, 20 m/s": (30, 20.0),
    "50 UAVs, 20 m/s": (50, 20.0),
    "30 UAVs, 40 m/s": (30, 40.0),
}
RULES = ("oracle", "distributed", "gossip", "one-hop")
METRICS = (
    ("coverage", "Cv %", 1),
    ("fairness", "F", 3),
    ("node_degree", "degree", 2),
    ("bs_connected", "BS-connected %", 1),
    ("components", "components", 2),
    ("coverage_time_90", "T90 s", 0),
)

log = logging.getLogger("connectivity_rules")


def _cell(entry: dict[str, object], digits: int) -> str:
    mean, ci = entry.get("mean"), entry.get("ci95")
    if not isinstance(mean, int | float):
        return "n/a"
    if isinstance(ci, int | float):
        return f"{mean:.{digits}f} ± {ci:.{digits}f}"
    return f"{mean:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--seeds", type=int, default=5, help="seeds per point (default 5)")
    parser.add_argument("--jobs", type=int, default=2, help="seeds run in parallel (default 2)")
    parser.add_argument(
        "--out", type=Path, default=Path("results/connectivity"), help="results root"
    )
    parser.add_argument("--scenario", default="scenarios/c1.yaml", help="base scenario")
    parser.add_argument("--set", action="append", default=[], help="extra override, repeatable")
    parser.add_argument(
        "--swarms",
        nargs="+",
        choices=[f"{u}x{int(v)}" for u, v in SWARMS.values()],
        help="only these swarms, as UAVSxSPEED (e.g. 50x20 30x40); default all three",
    )
    parser.add_argument(
        "--rules", nargs="+", choices=RULES, default=list(RULES), help="only these rules"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    header = "| swarm | rule | " + " | ".join(h for _, h, _ in METRICS) + " |"
    rows = [header, "|" + "---|" * (len(METRICS) + 2)]
    for label, (uavs, speed) in SWARMS.items():
        if args.swarms and f"{uavs}x{int(speed)}" not in args.swarms:
            continue
        for rule in args.rules:
            out = args.out / f"{uavs}uav-{int(speed)}ms-{rule}"
            cmd = [
                sys.executable, "-m", "gcs.cli", "simulate", args.scenario,
                "--seeds", str(args.seeds), "--jobs", str(args.jobs), "--quiet", "--out", str(out),
                "--set", "targets.set=null", "--set", "mobility.model=bs-cap",
                "--set", "mobility.beta=1.5", "--set", f"swarm.uavs={uavs}",
                "--set", f"swarm.speed_mps={speed}", "--set", f"mobility.connectivity={rule}",
            ]  # fmt: skip
            for extra in args.set:
                cmd += ["--set", extra]
            log.info("%s, %s: %d seeds -> %s", label, rule, args.seeds, out)
            subprocess.run(cmd, check=True)
            summary = json.loads((out / "metrics.json").read_text(encoding="utf-8"))["summary"]
            cells = [_cell(summary.get(key, {}), digits) for key, _, digits in METRICS]
            rows.append(f"| {label} | {rule} | " + " | ".join(cells) + " |")
    table = "\n".join(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(table + "\n", encoding="utf-8")
    sys.stdout.write(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
