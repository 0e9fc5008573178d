"""``gcs``: the ground station's command line. Argument parsing only.

gcs simulate SCENARIO.yaml --seeds 5 --out DIR [--set KEY=VALUE ...]
gcs grid SCENARIO.yaml --schemes tc-pipe,pipe,aodv --rates 1,2,3.5 --seeds 5 --out DIR
gcs run SCENARIO.yaml --out DIR [--seed N] (a multiprocess SITL run)
gcs sweep SWEEP.yaml --out DIR [--scheduler tcp://HOST:PORT] (many runs on Dask)
gcs report DIR (a sweep's figures and report.md)
gcs view DIR [--port N] (a results folder's replay on a map in the browser)
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from gcs.results.atomic import OutDirError, prepare_out_dir
from gcs.results.status import exit_code
from uav_agent.config import ScenarioError, load_scenario

MAX_SEED = 2**32 - 1
"""The largest seed (``run.seed``'s bound): a first seed plus the seeds after it stay below."""

EPILOG = """\
examples:
  gcs simulate scenarios/smoke.yaml --seeds 2 --out results/smoke
  gcs simulate scenarios/c1.yaml --seeds 5 --set swarm.uavs=50 --set swarm.speed_mps=40
  gcs simulate scenarios/c4.yaml --scheme tc-pipe --rate 2.5 --seeds 30 --jobs 2

results: DIR/metrics.json (summary: mean, ci95, per_seed of every metric), coverage.csv,
coverage.png, visits_heatmap.png, events.jsonl, scenario.yaml (the resolved scenario),
replay.jsonl.gz (the first seed on a map: `gcs view DIR`; --live shows it as it runs).
Metric definitions: docs/results.md. Scenario fields: docs/scenarios.md.

exit status (metrics.json "status", its "reasons" say why; docs/results.md):
  0    ok: every seed ran to its end
  1    failed: no seed gave a result (each raised)
  2    refused: a bad scenario, --set, option or --out, in one line; nothing ran
  3    degraded: some seed raised (its error in "reasons"); the others' results written
  130  partial: stopped by Ctrl-C; what was measured is written, "partial": true
"""


GRID_EPILOG = """\
examples:
  gcs grid scenarios/c4.yaml --schemes tc-pipe,pipe,aodv --rates 1,2,3.5 --seeds 5 \\
      --out results/c4-grid
  gcs grid scenarios/smoke.yaml --schemes pipe,aodv --rates 2 --seeds 2 --set swarm.uavs=6

what it runs: for every scheme and every rate (schemes outer), the scenario with
--set KEY=VALUE overrides, routing.scheme=<scheme> and radio.data_rate_mbps=<rate>,
over the same seeds (like `gcs simulate`, seeds in parallel). Every point is validated
before the first one runs: a bad scheme name or override stops at once (exit 2).

results (DIR):
  DIR/<scheme>-<rate>Mbps/   one `gcs simulate` results folder per point (metrics.json ...)
  DIR/grid.json              every point's summary: {metric: {mean, ci95, per_seed}}
  DIR/grid.csv               one row per point: mean and ci95 of pdr, route_breaks,
                             route_up_time, route_length, coverage, fairness, delay_mean,
                             control_overhead
  DIR/pdr_vs_rate.png        mean PDR against the rate, one line per scheme, 95 % CI
  DIR/rb_ru_bars.png         route breaks Rb and route up time Ru per scheme, 95 % CI

Ctrl-C stops after the running point's seeds write what they measured; the grid files
then list the points with results, marked partial (exit 130).
Metric definitions and file layouts: docs/results.md.

exit status (grid.json "status", the worst of the points'; "reasons" say why):
  0    ok: every point's seeds ran to their end
  1    failed: some point had no result (every seed raised)
  2    refused: a bad scenario, scheme, rate, --set, option or --out; nothing ran
  3    degraded: some seed raised (in "reasons", with its point); the rest written
  130  partial: stopped by Ctrl-C, "partial": true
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
    from gcs.live.command import add_live_options, add_view_parser

    add_live_options(sim)
    add_view_parser(sub)
    _add_grid_parser(sub)
    from gcs.sitl.command import add_run_parser

    add_run_parser(sub)
    from gcs.sweep.command import add_sweep_parser

    add_sweep_parser(sub)
    _add_report_parser(sub)
    return p


def _add_grid_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    grid = sub.add_parser(
        "grid",
        help="compare routing schemes over data rates: one simulate per (scheme, rate)",
        description="Run SCENARIO once per (routing scheme, data rate) point, each over the "
        "same seeds in the in-process engine, then write a comparison: grid.json, grid.csv "
        "and two plots in DIR, with one results folder per point beside them.",
        epilog=GRID_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    grid.add_argument("scenario", type=Path, help="scenario YAML file (see scenarios/)")
    grid.add_argument(
        "--schemes",
        required=True,
        help="comma-separated routing schemes: aodv, pipe, tc-pipe, relay, concov-pipe",
    )
    grid.add_argument(
        "--rates", required=True, help="comma-separated data rates per target, Mbit/s, e.g. 1,2,3.5"
    )
    grid.add_argument("--seeds", type=int, default=1, help="seeds per point (default 1)")
    grid.add_argument(
        "--seed",
        type=int,
        default=None,
        help="first seed (default: the scenario's run.seed); seeds are consecutive",
    )
    grid.add_argument(
        "--out", type=Path, default=None, help="grid folder (default results/<scenario name>-grid)"
    )
    grid.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field for every point (repeatable), e.g. --set swarm.uavs=50",
    )
    grid.add_argument(
        "--jobs", type=int, default=None, help="seeds run in parallel (default: one per core)"
    )
    grid.add_argument("--quiet", action="store_true", help="no progress bar, no per-point lines")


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
    from gcs.interrupt import sigterm_as_ctrl_c

    # A batch scheduler's or a launcher's SIGTERM stops a command as Ctrl-C does (partial
    # results written, exit 130) instead of killing it with nothing written.
    try:
        with sigterm_as_ctrl_c():
            return _dispatch(parser, args)
    except KeyboardInterrupt:
        # One that came before a command's own handling began (or after it ended): nothing
        # was measured yet, or it is all written; no traceback either way.
        print("gcs: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Its reader went away (`gcs sweep ... --dry-run | head`): what it wanted is out.
        # Point stdout at nothing so that the interpreter's final flush does not raise too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by it


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.command == "simulate":
        if args.seeds < 1:
            parser.error("--seeds must be at least 1")
        problem = seed_problem(args.seed, args.seeds)
        if problem:
            return refuse(problem)
        try:
            scenario = load_scenario(args.scenario, _overrides(args))
        except ScenarioError as exc:
            return refuse(str(exc))
        from gcs.simulate import seeds_for, simulate

        if args.seed is None and scenario.run.seed + args.seeds - 1 > MAX_SEED:
            return refuse(f"--seeds: run.seed + --seeds - 1 must be <= {MAX_SEED}")
        out = args.out or Path("results") / scenario.name
        try:
            prepare_out_dir(out)
        except OutDirError as exc:
            return refuse(f"--out: {exc}")
        seeds = seeds_for(scenario, args.seeds, args.seed)
        live = None
        if args.live:
            from gcs.live.command import start_live

            if args.seeds != 1:
                return refuse(f"--live shows one seed: drop --seeds {args.seeds}")
            started = start_live(args.live_port, args.live_wait, scenario.swarm.uavs, seeds[0])
            if isinstance(started, str):
                return refuse(started)
            live = started
        outcome = simulate(
            scenario,
            seeds,
            out,
            jobs=args.jobs,
            show_progress=not args.quiet,
            live=None if live is None else live.sink,
        )
        state = "PARTIAL results" if outcome.partial else "results"
        print(
            f"{state} of {len(outcome.results)} seed(s) in {outcome.out_dir}: "
            f"status {outcome.status.value}",
            flush=True,
        )
        if live is not None:
            live.finish(outcome.status.value, outcome.out_dir, linger=not outcome.partial)
        return exit_code(outcome.status)
    if args.command == "grid":
        return _grid(parser, args)
    if args.command == "run":
        from gcs.sitl.command import run_command

        return run_command(args, _overrides(args))
    if args.command == "sweep":
        from gcs.sweep.command import sweep_command

        return sweep_command(args)
    if args.command == "report":
        return _report(args)
    if args.command == "view":
        from gcs.live.command import view_command

        return view_command(args)
    parser.error(f"unknown command {args.command}")
    return 2


def refuse(message: str) -> int:
    """A refused input: one line on stderr, exit 2 (nothing has started)."""
    print(f"gcs: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def seed_problem(first: int | None, count: int = 1) -> str:
    """What is wrong with ``--seed`` (``""`` if nothing): seeds are ``run.seed``'s range."""
    if first is None:
        return ""
    if first < 0 or first + count - 1 > MAX_SEED:
        return f"--seed: expected an integer in [0, {MAX_SEED - count + 1}], got {first}"
    return ""


def _grid(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from gcs import grid

    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    problem = seed_problem(args.seed, args.seeds)
    if problem:
        return refuse(problem)
    try:
        schemes = grid.parse_schemes(args.schemes)
        rates = grid.parse_rates(args.rates)
    except ValueError as exc:
        return refuse(str(exc))
    try:
        points = grid.plan_grid(args.scenario, schemes, rates, args.overrides)
    except ScenarioError as exc:
        return refuse(str(exc))
    if not args.quiet and grid.log.getEffectiveLevel() == logging.WARNING:
        grid.log.setLevel(logging.INFO)  # the per-point progress lines (default --log-level)
    from gcs.simulate import seeds_for

    first = points[0].scenario
    if args.seed is None and first.run.seed + args.seeds - 1 > MAX_SEED:
        return refuse(f"--seeds: run.seed + --seeds - 1 must be <= {MAX_SEED}")
    out = args.out or Path("results") / f"{first.name}-grid"
    try:
        prepare_out_dir(out)
    except OutDirError as exc:
        return refuse(f"--out: {exc}")
    outcome = grid.run_grid(
        points,
        seeds_for(first, args.seeds, args.seed),
        out,
        jobs=args.jobs,
        show_progress=not args.quiet,
    )
    state = "PARTIAL grid" if outcome.partial else "grid"
    print(
        f"{state} of {len(outcome.points)}/{len(points)} point(s) in {outcome.out_dir}: "
        f"status {outcome.status.value}"
    )
    return exit_code(outcome.status)


REPORT_EPILOG = """\
examples:
  gcs report results/paper-quick
  gcs --log-level INFO report results/paper

reads (written by `gcs sweep`): DIR/manifest.json, DIR/runs.csv (every number) and
DIR/runs/<KEY>/coverage.csv (coverage against time).
writes: DIR/report/*.png, the paper's figures per setting (target set x UAVs x speed x
failure fraction): PDR against data rate, route length / Rb / Ru bars, coverage against
time, Cv / F bars, and the failure study; DIR/report.md embeds them with their tables
(mean ± 95 % CI, n). A figure the sweep has no points for is skipped, with a line saying
why. Figures: docs/report.md.

exit status:
  0    ok: report.md written
  1    failed: the report could not be written (the reason in one line)
  2    refused: DIR is not a sweep's results folder or a file in it is malformed (one
       line naming the file, line and column); nothing written
"""


def _add_report_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    rep = sub.add_parser(
        "report",
        help="the paper's figures and report.md of a sweep's results folder",
        description="Make the paper's figure set (PNGs in DIR/report/) and DIR/report.md "
        "from the results folder of `gcs sweep`.",
        epilog=REPORT_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rep.add_argument("dir", type=Path, metavar="DIR", help="a sweep's results folder")


def _report(args: argparse.Namespace) -> int:
    from gcs.report import ReportError, make_report  # matplotlib: only when reporting

    try:
        path = make_report(args.dir)
    except ReportError as exc:
        return refuse(str(exc))
    except OSError as exc:
        print(f"gcs: error: {args.dir}: cannot write the report: {exc}", file=sys.stderr)
        return 1
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
