"""The sweep driver: plan, skip what is done, submit the rest to Dask, collect, tabulate.

    plan = load_sweep("sweeps/paper-quick.yaml")
    with connect(scheduler=None, workers=2) as cluster:
        outcome = run_sweep(plan, Path("results/quick"), cluster.client)

Every (point, seed) task whose ``DIR/runs/<KEY>/`` exists is skipped (a rerun resumes); the
others go to the cluster at once, seed-major (every point's first seed, then every point's
second...), so a stopped sweep has every point's first seeds. A task that raises is a failure
(one line in ``DIR/failures.jsonl``), not retried; a worker that dies is Dask's to handle: its
tasks go to other workers, at most :data:`ALLOWED_FAILURES` deaths per task (then it is a
failure too). Ctrl-C cancels what has not finished and keeps what has. In every case the
tables are rebuilt and ``manifest.json`` says how it ended.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import shutil
import signal
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from tqdm import tqdm

from gcs.interrupt import signal_handler
from gcs.results.atomic import atomic_write_bytes, atomic_write_text
from gcs.results.document import to_json
from gcs.results.status import Reason, RunStatus, reasons_to_json, run_status
from gcs.sweep.spec import SweepPlan
from gcs.sweep.table import MANIFEST_FORMAT_VERSION, MANIFEST_JSON, RUNS_DIR, write_tables
from gcs.sweep.task import TMP_SUFFIX, TaskOutcome, TaskResult, TaskSpec, run_task

__all__ = [
    "ALLOWED_FAILURES",
    "FAILURES_JSONL",
    "MANIFEST_FORMAT_VERSION",
    "SWEEP_YAML",
    "Cluster",
    "SweepConnectError",
    "SweepOutcome",
    "connect",
    "done_keys",
    "manifest_document",
    "run_sweep",
]

log = logging.getLogger(__name__)

SWEEP_YAML = "sweep.yaml"
FAILURES_JSONL = "failures.jsonl"

ALLOWED_FAILURES = 3
"""Workers a task may take down with it before it counts as failed (Dask's
``distributed.scheduler.allowed-failures``, for the local cluster): a node lost to a batch
system's pre-emption is retried elsewhere, a task that kills every worker it meets is not
retried for ever."""

CONNECT_TIMEOUT_S = 15.0


class SweepConnectError(RuntimeError):
    """The cluster could not be reached or started; ``str()`` is one line."""


@dataclass(slots=True)
class Cluster:
    """A Dask client, and the local cluster behind it when the sweep started one."""

    client: Any
    local: Any = None
    closed: bool = False

    def close(self) -> None:
        """Close the client, and the local cluster (its workers stop). Idempotent."""
        if self.closed:
            return
        self.closed = True
        # A cluster whose workers were just interrupted may complain while closing.
        with contextlib.suppress(Exception):
            self.client.close(timeout=10)
        if self.local is not None:
            with contextlib.suppress(Exception):
                self.local.close(timeout=10)

    def __enter__(self) -> Cluster:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _line(err: BaseException) -> str:
    return " ".join(f"{type(err).__name__}: {err}".split())


def _sigint_ignored() -> contextlib.AbstractContextManager[None]:
    """SIGINT ignored while the local workers start: they inherit it, so a Ctrl-C (sent to
    the terminal's whole process group) reaches the driver only, which cancels and closes
    the cluster, instead of a traceback from every worker."""
    return signal_handler(signal.SIGINT, signal.SIG_IGN)


def connect(scheduler: str | None, workers: int | None = None) -> Cluster:
    """A client of the cluster at ``scheduler`` (``tcp://HOST:PORT``), or of a new local one:
    ``workers`` processes (default one per core) of one thread each, on 127.0.0.1, no
    dashboard, every port picked free. Raises :class:`SweepConnectError`."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Cluster(Client(scheduler, timeout=CONNECT_TIMEOUT_S))  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepConnectError(
                f"--scheduler: cannot connect to {scheduler}: {_line(exc)}"
            ) from None
    n = workers or os.cpu_count() or 1
    try:
        with (
            dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}),
            _sigint_ignored(),
        ):
            local = LocalCluster(  # type: ignore[no-untyped-call]
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                # No dashboard, and the scheduler's own HTTP server (health, metrics) on a
                # free loopback port: its default 8787 is taken by the first cluster
                # running on the machine, and the next one then warns as it moves off it.
                dashboard_address="127.0.0.1:0",
                scheduler_kwargs={"dashboard": False},
                host="127.0.0.1",
                silence_logs=logging.ERROR,
            )
    except (OSError, TimeoutError, RuntimeError) as exc:
        raise SweepConnectError(f"cannot start a local cluster: {_line(exc)}") from None
    return Cluster(Client(local), local)  # type: ignore[no-untyped-call]


@dataclass(frozen=True, slots=True)
class SweepOutcome:
    """What a sweep did this time, and how its folder stands now."""

    out_dir: Path
    total: int
    """Tasks in the plan."""
    skipped: int
    """Tasks whose result was there before this run."""
    submitted: int
    written: int
    """Results this run wrote."""
    existed: int
    """Submitted tasks that found their result already written (another attempt's)."""
    failed: int
    interrupted: bool
    done: int
    """Tasks with a result folder when the tables were written (after an interrupt, tasks
    that finished after their future was cancelled count too; the rest appear on resume)."""
    reasons: tuple[Reason, ...] = field(default=())

    @property
    def partial(self) -> bool:
        return self.interrupted or self.done + self.failed < self.total

    @property
    def status(self) -> RunStatus:
        return run_status(self.partial, self.reasons)


def done_keys(out_dir: Path, plan: SweepPlan) -> set[str]:
    """Keys of the plan whose result folder exists (renamed into place: complete)."""
    runs = out_dir / RUNS_DIR
    return {t.key for t in plan.tasks if (runs / t.key / "metrics.json").is_file()}


def manifest_document(
    plan: SweepPlan,
    *,
    status: RunStatus,
    reasons: tuple[Reason, ...],
    done: int,
    failed: int,
    partial: bool,
) -> dict[str, Any]:
    """manifest.json (sweep contract), with how the sweep stands: ``partial`` when it was
    stopped before every task had run (Ctrl-C, or still running)."""
    return {
        "format_version": MANIFEST_FORMAT_VERSION,
        "sweep": plan.name,
        "description": plan.description,
        "project_version": plan.version,
        "total_tasks": len(plan.tasks),
        "done_tasks": done,
        "failed_tasks": failed,
        "partial": partial,
        "status": status.value,
        "reasons": reasons_to_json(reasons),
        "points": [p.manifest_entry() for p in plan.points],
    }


def run_sweep(
    plan: SweepPlan,
    out_dir: Path,
    client: Any,
    *,
    show_progress: bool = True,
    stop_cluster: Callable[[], None] | None = None,
) -> SweepOutcome:
    """Run every task of ``plan`` without a result in ``out_dir`` on ``client``'s cluster
    (a ``distributed.Client``; may be None when every task is done: the tables are rebuilt).

    ``out_dir`` must exist (see ``prepare_out_dir``). Writes sweep.yaml and manifest.json
    first (marked partial until the end), then results as they come, then failures.jsonl,
    runs.csv, summary.csv and manifest.json (last). ``stop_cluster`` is called after an
    interrupt, before the tables are written (the local cluster's close: its running tasks
    would otherwise go on writing results the tables do not list).
    """
    from distributed import as_completed

    runs_dir = out_dir / RUNS_DIR
    runs_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / SWEEP_YAML, plan.text)
    done_before = done_keys(out_dir, plan)
    running = (Reason("interrupted", "the sweep is running, or its driver was stopped"),)
    _write_manifest(out_dir, plan, RunStatus.PARTIAL, running, len(done_before), 0, True)
    atomic_write_text(out_dir / FAILURES_JSONL, "")
    todo = [t for t in plan.tasks if t.key not in done_before]
    runs_abs = str(runs_dir.resolve())
    specs = [TaskSpec(t.key, t.point_id, t.seed, t.scenario, runs_abs, plan.version) for t in todo]
    log.info(
        "sweep %s: %d point(s), %d task(s): %d done already, %d to run",
        plan.name, len(plan.points), len(plan.tasks), len(done_before), len(specs),
    )  # fmt: skip
    written = existed = 0
    failures: list[dict[str, Any]] = []
    interrupted = False
    bar = tqdm(
        total=len(plan.tasks),
        initial=len(done_before),
        unit="run",
        desc=plan.name,
        disable=not show_progress,
        dynamic_ncols=True,
    )
    futures: list[Any] = []
    try:
        if specs:
            if client is None:
                raise ValueError(f"{len(specs)} task(s) to run and no cluster client")
            futures = client.map(
                run_task, specs, key=[f"gcs-sweep-{s.key}" for s in specs], retries=0, pure=False
            )
            by_key = {f.key: s for f, s in zip(futures, specs, strict=True)}
            bar.set_postfix_str("failed 0")
            for fut in as_completed(futures):  # type: ignore[no-untyped-call]
                spec = by_key[fut.key]
                if fut.status == "cancelled":
                    # Not by this driver (it cancels only after leaving this loop): the
                    # scheduler lost or restarted. The task counts as not run.
                    log.warning("%s seed %d: cancelled by the cluster", spec.point_id, spec.seed)
                    continue
                if fut.status == "error":
                    err = fut.exception()
                    failures.append(
                        {
                            "key": spec.key,
                            "point": spec.point_id,
                            "seed": spec.seed,
                            "error": _line(err),
                        }
                    )
                    log.error("%s seed %d failed: %s", spec.point_id, spec.seed, _line(err))
                else:
                    result: TaskResult = fut.result()
                    if result.outcome is TaskOutcome.WRITTEN:
                        written += 1
                    elif result.outcome is TaskOutcome.EXISTS:
                        existed += 1
                    else:
                        interrupted = True
                fut.release()
                bar.update(1)
                bar.set_postfix_str(f"failed {len(failures)}")
    except KeyboardInterrupt:
        interrupted = True
        log.warning("interrupted: cancelling the tasks not yet finished")
        with contextlib.suppress(Exception):
            client.cancel([f for f in futures if not f.done()], force=True)
    finally:
        bar.close()
    if interrupted and stop_cluster is not None:
        # Running tasks finish what they write before the tables count the folders.
        stop_cluster()
    if not interrupted:
        _remove_leftovers(runs_dir)
    outcome = SweepOutcome(
        out_dir,
        len(plan.tasks),
        len(done_before),
        len(specs),
        written,
        existed,
        len(failures),
        interrupted,
        len(done_keys(out_dir, plan)),
    )
    outcome = dataclasses.replace(outcome, reasons=_reasons(outcome, failures))
    failures.sort(key=lambda f: (f["point"], f["seed"]))
    atomic_write_text(
        out_dir / FAILURES_JSONL, "".join(json.dumps(f, sort_keys=True) + "\n" for f in failures)
    )
    stats = write_tables(out_dir, {"points": [p.manifest_entry() for p in plan.points]})
    if stats.rows != outcome.done:
        log.warning("%d result(s) in the tables, %d counted done", stats.rows, outcome.done)
    _write_manifest(
        out_dir,
        plan,
        outcome.status,
        outcome.reasons,
        outcome.done,
        outcome.failed,
        outcome.partial,
    )
    return outcome


def _reasons(outcome: SweepOutcome, failures: list[dict[str, Any]]) -> tuple[Reason, ...]:
    out: list[Reason] = []
    if outcome.partial:
        out.append(
            Reason(
                "interrupted",
                f"stopped early: {outcome.done} of {outcome.total} task(s) have results",
            )
        )
    if failures:
        first = failures[0]
        out.append(
            Reason(
                "seed_error",
                f"{len(failures)} task(s) raised, listed in {FAILURES_JSONL}; first: "
                f"{first['point']} seed {first['seed']}: {first['error']}",
            )
        )
        if outcome.done == outcome.skipped and not outcome.interrupted:
            out.append(
                Reason("no_result", f"none of the {outcome.submitted} task(s) run gave a result")
            )
    return tuple(out)


def _write_manifest(
    out_dir: Path,
    plan: SweepPlan,
    status: RunStatus,
    reasons: tuple[Reason, ...],
    done: int,
    failed: int,
    partial: bool,
) -> None:
    doc = manifest_document(
        plan, status=status, reasons=reasons, done=done, failed=failed, partial=partial
    )
    atomic_write_text(out_dir / MANIFEST_JSON, to_json(doc))


def _remove_leftovers(runs_dir: Path) -> None:
    """Temporary folders of attempts that died (a killed worker): no task of this sweep is
    running any more, so none of them will be renamed."""
    for path in _leftovers(runs_dir):
        shutil.rmtree(path, ignore_errors=True)


def _leftovers(runs_dir: Path) -> Iterator[Path]:
    for path in runs_dir.iterdir():
        if path.name.startswith(".") and path.name.endswith(TMP_SUFFIX) and path.is_dir():
            yield path
