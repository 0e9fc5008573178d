"""What a worker runs: one seed of one point, written atomically to ``DIR/runs/<KEY>/``.

The folder is what ``gcs simulate SCENARIO --seeds 1 --seed S`` writes (scenario.yaml,
metrics.json, coverage.csv, flows.csv, ...). It is written in a temporary folder beside its
target (``DIR/runs/.<KEY>.<random>.tmp``) and renamed into place: ``DIR/runs/<KEY>/`` exists
only complete. If the target is already there when the rename comes, another attempt of the
same task won (a worker that was thought lost and was only slow, or two sweeps into one
folder): this attempt's copy is discarded, so no result is ever counted twice.

Workers of a cluster write straight into ``DIR``, so ``DIR`` must be on a file system every
worker sees at the same path (the shared home or scratch of a batch cluster).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import shutil
import socket
import tempfile
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from gcs.results.atomic import atomic_write_text
from gcs.results.writer import METRICS_JSON
from gcs.sweep.keys import project_version
from uav_agent.config import Scenario, dump_scenario_yaml

__all__ = ["TMP_SUFFIX", "SweepTaskError", "TaskOutcome", "TaskResult", "TaskSpec", "run_task"]

log = logging.getLogger(__name__)

TMP_SUFFIX = ".tmp"
"""Temporary result folders are ``.<KEY>.<random>.tmp`` under ``DIR/runs/``."""


class SweepTaskError(RuntimeError):
    """A task that cannot run where it was sent (no shared folder, another version)."""


class TaskOutcome(StrEnum):
    WRITTEN = "written"
    """This attempt ran the seed and its folder is now ``DIR/runs/<KEY>/``."""
    EXISTS = "exists"
    """The result was already there (before the run, or another attempt renamed first)."""
    INTERRUPTED = "interrupted"
    """The engine was stopped (Ctrl-C reached the worker): nothing written."""


@dataclass(frozen=True, slots=True)
class TaskSpec:
    key: str
    point_id: str
    seed: int
    scenario: Scenario
    runs_dir: str
    """``DIR/runs`` as an absolute path, the same on every worker."""
    version: str
    """The project version in the key: a worker of another version refuses the task."""


@dataclass(frozen=True, slots=True)
class TaskResult:
    key: str
    outcome: TaskOutcome
    host: str


def run_task(spec: TaskSpec) -> TaskResult:
    """Run one seed of one point into ``runs_dir/<key>/`` (see the module docstring)."""
    host = socket.gethostname()
    runs = Path(spec.runs_dir)
    if not runs.is_dir():
        raise SweepTaskError(
            f"{runs} does not exist on worker host {host}: --out must be a folder every "
            "worker sees at the same path"
        )
    version = project_version()
    if version != spec.version:
        raise SweepTaskError(
            f"worker host {host} runs version {version}, the sweep {spec.version}: "
            "install the same version everywhere"
        )
    target = runs / spec.key
    if (target / METRICS_JSON).is_file():
        return TaskResult(spec.key, TaskOutcome.EXISTS, host)
    # Imported here: the driver never runs the engine, and a worker pays for it once.
    from gcs.engine import run_seed
    from gcs.simulate import engine_reasons, write_run

    result = run_seed(spec.scenario, spec.seed)
    if result.partial:
        return TaskResult(spec.key, TaskOutcome.INTERRUPTED, host)
    tmp = Path(tempfile.mkdtemp(dir=runs, prefix=f".{spec.key}.", suffix=TMP_SUFFIX))
    try:
        # As `gcs simulate` writes a one-seed run.
        atomic_write_text(tmp / "scenario.yaml", dump_scenario_yaml(spec.scenario))
        write_run(tmp, spec.scenario, [result], partial=False, reasons=engine_reasons([result]))
        os.chmod(tmp, 0o755)  # mkdtemp makes it private; results are for everyone to read
        try:
            os.rename(tmp, target)
        except OSError as exc:
            # Renaming a folder onto a non-empty one fails: another attempt got there first.
            if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
            if not (target / METRICS_JSON).is_file():
                # Not one of ours (those appear whole): left for a person to look at.
                raise SweepTaskError(
                    f"{target} exists without {METRICS_JSON}: not a sweep result; remove it"
                ) from None
            shutil.rmtree(tmp, ignore_errors=True)
            log.info("task %s: another attempt wrote it first; this copy discarded", spec.key)
            return TaskResult(spec.key, TaskOutcome.EXISTS, host)
    except BaseException:
        with contextlib.suppress(OSError):
            shutil.rmtree(tmp)
        raise
    return TaskResult(spec.key, TaskOutcome.WRITTEN, host)
