"""``gcs sweep``: its argument parser and the command (gcs/cli.py only hooks them in)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from gcs.results.atomic import OutDirError, prepare_out_dir
from gcs.results.status import exit_code

__all__ = ["SWEEP_EPILOG", "add_sweep_parser", "sweep_command"]

log = logging.getLogger(__name__)

SWEEP_EPILOG = """\
examples:
  gcs sweep sweeps/paper-quick.yaml --out results/paper-quick      # every core of this machine
  gcs sweep sweeps/paper.yaml --out results/paper --dry-run        # what would run, nothing run
  gcs sweep sweeps/paper.yaml --out /shared/paper --scheduler tcp://10.0.0.5:8786

what it runs: every point of the sweep file (a scenario file with its overrides, one routing
scheme, one data rate) over its seeds; each (point, seed) is one task, one `gcs simulate`
seed. The whole file is validated before anything starts. Without --scheduler a local Dask
cluster runs the tasks, one worker process per core (--workers N); with it, the cluster at
that address does (`dask scheduler` + `dask worker`, or dask-jobqueue on SLURM/PBS), and DIR
must then be on a file system every worker sees at the same path. Format and cluster recipes:
docs/sweeps.md.

results (DIR):
  DIR/runs/<KEY>/    one task's results folder, as `gcs simulate --seeds 1 --seed S` writes it;
                     KEY hashes the resolved scenario, the seed and the project version
  DIR/runs.csv       one row per (point, seed) with a result: the point, every scalar metric
  DIR/summary.csv    one row per point: n, then <metric>_mean and <metric>_ci95 (95 % CI)
  DIR/manifest.json  the points, their seeds and keys, and how the sweep ended (status)
  DIR/failures.jsonl one line per task that raised: key, point, seed, error
  DIR/sweep.yaml     a copy of the sweep file
  DIR/report.md      the paper's figures (DIR/report/*.png) with their tables, as `gcs report
                     DIR` makes them (--no-report: not at the end of this run)

resume: run the same command again; tasks whose DIR/runs/<KEY>/ exists are skipped, so only
the missing (stopped or failed) ones run. Ctrl-C cancels what has not finished, keeps what has
and writes the tables (exit 130). A worker that dies has its task run elsewhere.

exit status (manifest.json "status", "reasons" say why):
  0    ok: every task has a result
  1    failed: every task this run started raised (none gave a result)
  2    refused: a bad sweep file, option, --out or --scheduler, in one line; nothing ran
  3    degraded: some task raised (DIR/failures.jsonl); the others' results written
  130  partial: stopped by Ctrl-C; the done work kept, the tables written, "partial": true
"""


def add_sweep_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``sweep`` subcommand."""
    sw = sub.add_parser(
        "sweep",
        help="run a sweep file (scenarios x schemes x rates x seeds) on a Dask cluster",
        description="Run every (point, seed) of SWEEP.yaml as a task on Dask (a local cluster\n"
        "by default, or an existing one), each into its own results folder under DIR/runs/,\n"
        "then tabulate them: DIR/runs.csv (a row per run) and DIR/summary.csv (means and\n"
        "95 % CIs per point). A rerun skips what is done.",
        epilog=SWEEP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sw.add_argument(
        "sweep",
        type=Path,
        metavar="SWEEP.yaml",
        help="sweep YAML file (see sweeps/, docs/sweeps.md)",
    )
    sw.add_argument("--out", type=Path, required=True, metavar="DIR", help="results folder")
    sw.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="address of a running Dask scheduler (default: start a local cluster)",
    )
    sw.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of the local cluster (default: one per core)",
    )
    sw.add_argument(
        "--dry-run", action="store_true", help="print the plan and what is done; run nothing"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument(
        "--no-report",
        action="store_true",
        help="skip the figures and report.md at the end (`gcs report DIR` makes them later)",
    )


def _refuse(message: str) -> int:
    print(f"gcs: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def _foreign_out(out: Path) -> str:
    """Why ``--out`` is not a folder a sweep may write into (``""`` if it is)."""
    from gcs.sweep.table import MANIFEST_JSON

    if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST_JSON).is_file():
        return f"--out: {out}: not empty and not a sweep's folder (no {MANIFEST_JSON})"
    return ""


def _check_out(out: Path) -> str:
    """What is wrong with ``--out`` (``""`` if nothing); creates it."""
    foreign = _foreign_out(out)
    if foreign:
        return foreign
    try:
        prepare_out_dir(out)
    except OutDirError as exc:
        return f"--out: {exc}"
    return ""


def _report(out: Path) -> None:
    """The paper's figures of what is done (``gcs report``); a report that cannot be made
    is one line, not the sweep's failure: its results stand, and `gcs report` retries."""
    from gcs.report import ReportError, make_report  # matplotlib: only when reporting

    try:
        path = make_report(out)
    except (ReportError, OSError) as exc:
        log.warning("report not made (rerun `gcs report %s`): %s", out, exc)
        return
    except Exception as exc:  # a report bug must not cost the sweep its status and tables
        log.warning("report not made (rerun `gcs report %s`): %s: %s", out, type(exc).__name__, exc)
        return
    print(f"report: {path}")


def sweep_command(args: argparse.Namespace) -> int:
    """``gcs sweep``: validate everything, then run; the exit status of the outcome."""
    from gcs.sweep.run import SweepConnectError, connect, done_keys, run_sweep
    from gcs.sweep.spec import SweepError, load_sweep

    if args.workers is not None and args.workers < 1:
        return _refuse(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.scheduler is not None:
        if args.workers is not None:
            return _refuse("--workers: only for the local cluster; not with --scheduler")
        if "://" not in args.scheduler:
            return _refuse(f"--scheduler: expected tcp://HOST:PORT, got {args.scheduler!r}")
    try:
        plan = load_sweep(args.sweep)
    except SweepError as exc:
        return _refuse(str(exc))
    if args.dry_run:
        # The run's verdict on --out, without creating anything.
        problem = _foreign_out(args.out)
        if problem:
            return _refuse(problem)
        done = done_keys(args.out, plan) if args.out.is_dir() else set()
        studies: dict[str, int] = {}
        for p in plan.points:
            studies[p.study] = studies.get(p.study, 0) + len(p.seeds)
        print(
            f"sweep {plan.name} (version {plan.version}): {len(plan.points)} point(s), "
            f"{len(plan.tasks)} task(s), {len(done)} done in {args.out}, "
            f"{len(plan.tasks) - len(done)} to run"
        )
        for name, n in studies.items():
            print(f"  study {name}: {n} task(s)")
        for p in plan.points:
            print(f"  {p.point_id}: {len(p.seeds)} seed(s) [{p.where}]")
        return 0
    problem = _check_out(args.out)
    if problem:
        return _refuse(problem)
    if log.getEffectiveLevel() > logging.DEBUG:
        import distributed  # noqa: F401  (it sets its loggers' levels when imported)

        # Dask logs every worker it starts, loses and closes; the sweep's own lines and
        # failures.jsonl say what matters.
        logging.getLogger("distributed").setLevel(logging.ERROR)
    if len(done_keys(args.out, plan)) == len(plan.tasks):
        outcome = run_sweep(plan, args.out, None, show_progress=not args.quiet)  # tables only
    else:
        try:
            cluster = connect(args.scheduler, args.workers)
        except SweepConnectError as exc:
            return _refuse(str(exc))
        with cluster:
            outcome = run_sweep(
                plan,
                args.out,
                cluster.client,
                show_progress=not args.quiet,
                stop_cluster=cluster.close,
            )
    if outcome.done and not args.no_report:
        _report(args.out)
    state = "PARTIAL sweep" if outcome.partial else "sweep"
    print(
        f"{state} {plan.name}: {outcome.done}/{outcome.total} result(s) in {args.out} "
        f"({outcome.done - outcome.skipped} new, {outcome.skipped} done before, "
        f"{outcome.failed} failed): "
        f"status {outcome.status.value}"
    )
    return exit_code(outcome.status)
