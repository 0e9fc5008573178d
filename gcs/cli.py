"""``gcs``: the ground station's command line. Argument parsing only.

gcs simulate SCENARIO.yaml --seeds 5 --out DIR [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from uav_agent.config import ScenarioError, load_scenario

EPILOG = """\
examples:
  gcs simulate scenarios/smoke.yaml --seeds 2 --out results/smoke
  gcs simulate scenarios/c1.yaml --seeds 5 --set swarm.uavs=50 --set swarm.speed_mps=40
  gcs simulate scenarios/c4.yaml --scheme tc-pipe --rate 2.5 --seeds 30 --jobs 2

results: DIR/metrics.json (summary: mean, ci95, per_seed of every metric), coverage.csv,
coverage.png, visits_heatmap.png, events.jsonl, scenario.yaml (the resolved scenario).
Metric definitions: docs/results.md. Scenario fields: docs/scenarios.md.
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gcs",
        description="Ground station of the UAV swarm toolkit: runs experiments and records "
        "the paper's metrics.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sim = sub.add_parser(
        "simulate",
        help="run a scenario in the in-process engine over several seeds",
        description="Run SCENARIO in the in-process engine (every agent core and plane model "
        "in one process per seed, one simulated clock) and write a results folder.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sim.add_argument("scenario", type=Path, help="scenario YAML file (see scenarios/)")
    sim.add_argument("--seeds", type=int, default=1, help="number of seeds to run (default 1)")
    sim.add_argument(
        "--seed",
        type=int,
        default=None,
        help="first seed (default: the scenario's run.seed); seeds are consecutive",
    )
    sim.add_argument(
        "--out", type=Path, default=None, help="results folder (default results/<scenario name>)"
    )
    sim.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field by its dotted path, "
        "validated like the file (repeatable), e.g. --set swarm.uavs=50",
    )
    sim.add_argument(
        "--scheme", default=None, help="routing scheme (same as --set routing.scheme=...)"
    )
    sim.add_argument(
        "--rate",
        type=float,
        default=None,
        help="data rate per target, Mbit/s (same as --set radio.data_rate_mbps=...)",
    )
    sim.add_argument(
        "--jobs", type=int, default=None, help="seeds run in parallel (default: one per core)"
    )
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _overrides(args: argparse.Namespace) -> list[str]:
    out = list(args.overrides)
    if args.scheme is not None:
        out.append(f"routing.scheme={args.scheme}")
    if args.rate is not None:
        out.append(f"radio.data_rate_mbps={args.rate}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s")
    if args.command == "simulate":
        if args.seeds < 1:
            parser.error("--seeds must be at least 1")
        try:
            scenario = load_scenario(args.scenario, _overrides(args))
        except ScenarioError as exc:
            print(f"gcs: error: {exc}", file=sys.stderr)
            return 2
        from gcs.simulate import seeds_for, simulate

        out = args.out or Path("results") / scenario.name
        outcome = simulate(
            scenario,
            seeds_for(scenario, args.seeds, args.seed),
            out,
            jobs=args.jobs,
            show_progress=not args.quiet,
        )
        state = "PARTIAL results" if outcome.partial else "results"
        print(f"{state} of {len(outcome.results)} seed(s) in {outcome.out_dir}")
        return 130 if outcome.partial else 0
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
