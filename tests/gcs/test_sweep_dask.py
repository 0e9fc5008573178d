"""``gcs sweep`` on real Dask: a local cluster, a `dask scheduler` + `dask worker` cluster that
loses a worker mid-sweep, Ctrl-C and resume, failures; tiny smoke runs (~1 s a task)."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from gcs.results.status import RunStatus, exit_code
from gcs.simulate import simulate
from gcs.sweep.run import FAILURES_JSONL, Cluster, SweepOutcome, connect, run_sweep
from gcs.sweep.spec import SweepPlan, load_sweep
from gcs.sweep.table import MANIFEST_JSON, RUNS_CSV, RUNS_DIR, SUMMARY_CSV

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "scenarios" / "smoke.yaml"
TINY = {"run.duration_s": 40, "run.metrics_start_s": 10, "run.metrics_end_s": 40}
RUNS_HEADER = [
    "point",
    "key",
    "scenario",
    "targets",
    "scheme",
    "rate_mbps",
    "uavs",
    "speed_mps",
    "failure_fraction",
    "seed",
    "status",
]
GUARD_S = 120.0
"""Waits give up after this (a hung test, not a timing assertion)."""


def sweep_file(folder: Path, seeds: int, name: str = "t") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    body = {
        "name": name,
        "scenarios": [str(SMOKE)],
        "schemes": ["pipe", "aodv"],
        "rates_mbps": [2],
        "seeds": {"count": seeds, "first": 1},
        "set": TINY,
    }
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def results(out: Path) -> list[str]:
    return sorted(p.name for p in (out / RUNS_DIR).iterdir())


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def wait_for_first_result(out: Path, alive: Any = None) -> None:
    runs = out / RUNS_DIR
    end = time.monotonic() + GUARD_S
    while not (runs.is_dir() and any(not n.startswith(".") for n in os.listdir(runs))):
        assert time.monotonic() < end, "guard: no result appeared"
        if alive is not None:
            assert alive(), "the sweep ended before its first result"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def local() -> Iterator[Cluster]:
    with connect(None, 2) as cluster:
        yield cluster


def test_the_local_cluster_listens_on_loopback_only(local: Cluster) -> None:
    # The scheduler, its HTTP server and the workers all listen on loopback only.
    info = local.client.scheduler_info()
    assert info["address"].startswith("tcp://127.0.0.1:")
    http = local.local.scheduler.http_server
    assert http.address == "127.0.0.1"
    for worker in info["workers"]:
        assert worker.startswith("tcp://127.0.0.1:")


def test_a_second_local_cluster_does_not_warn_about_a_taken_port(local: Cluster) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with connect(None, 1) as second:
            assert second.client.scheduler_info()["address"] != local.client.scheduler.address
    taken = [str(w.message) for w in caught if "already in use" in str(w.message)]
    assert taken == []


@dataclass(frozen=True)
class Done:
    plan: SweepPlan
    out: Path
    outcome: SweepOutcome


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory, local: Cluster) -> Done:
    base = tmp_path_factory.mktemp("local")
    plan = load_sweep(sweep_file(base, seeds=3))
    out = base / "out"
    out.mkdir()
    return Done(plan, out, run_sweep(plan, out, local.client, show_progress=False))


def test_a_local_cluster_runs_every_task_into_the_contract_folder(local_run: Done) -> None:
    plan, out, outcome = local_run.plan, local_run.out, local_run.outcome
    assert local_run.outcome.status is RunStatus.OK
    assert (outcome.total, outcome.done, outcome.written, outcome.failed) == (6, 6, 6, 0)
    keys = sorted(t.key for t in plan.tasks)
    assert results(out) == keys  # no temporary folder left
    assert (out / "sweep.yaml").read_bytes() == plan.text
    assert (out / FAILURES_JSONL).read_text() == ""
    manifest = json.loads((out / MANIFEST_JSON).read_text())
    assert manifest["format_version"] == 1 and manifest["sweep"] == "t"
    assert (manifest["total_tasks"], manifest["partial"], manifest["status"]) == (6, False, "ok")
    assert manifest["project_version"] == plan.version
    assert [p["point"] for p in manifest["points"]] == [
        "smoke-10uav-20mps-pipe-2Mbps",
        "smoke-10uav-20mps-aodv-2Mbps",
    ]
    point = manifest["points"][0]
    assert point["seeds"] == [1, 2, 3] and point["scheme"] == "pipe"
    assert (point["targets"], point["uavs"], point["speed_mps"]) == ("", 10, 20.0)
    assert (point["rate_mbps"], point["failure_fraction"]) == (2.0, 0.0)

    rows = read_csv(out / RUNS_CSV)
    header = next(csv.reader((out / RUNS_CSV).open()))
    assert header[: len(RUNS_HEADER)] == RUNS_HEADER
    metrics = header[len(RUNS_HEADER) :]
    assert metrics == sorted(metrics) and {"pdr", "coverage", "fairness"} <= set(metrics)
    ids = [p["point"] for p in manifest["points"]]
    assert [(r["point"], r["seed"]) for r in rows] == sorted((p, s) for p in ids for s in "123")
    assert sorted(r["key"] for r in rows) == keys
    one = json.loads((out / RUNS_DIR / rows[0]["key"] / "metrics.json").read_text())
    assert float(rows[0]["coverage"]) == one["seeds"][0]["scalars"]["coverage"]  # repr: exact
    assert rows[0]["pdr"] == "" and one["seeds"][0]["scalars"]["pdr"] is None

    summary = read_csv(out / SUMMARY_CSV)
    assert [s["point"] for s in summary] == [p["point"] for p in manifest["points"]]
    aodv = [float(r["coverage"]) for r in rows if r["scheme"] == "aodv"]
    assert summary[1]["n"] == "3"
    assert float(summary[1]["coverage_mean"]) == pytest.approx(sum(aodv) / 3, rel=1e-12)
    assert float(summary[1]["coverage_ci95"]) > 0
    assert summary[1]["pdr_mean"] == "" and summary[1]["pdr_ci95"] == ""


def test_a_task_folder_is_what_gcs_simulate_writes_for_that_seed(
    local_run: Done, tmp_path: Path
) -> None:
    task = local_run.plan.tasks[1]
    ref = tmp_path / "ref"
    # A sweep's task folder has no map replay (replay.jsonl.gz: one per simulate run).
    simulate(task.scenario, [task.seed], ref, jobs=1, show_progress=False, replay=False)
    mine = local_run.out / RUNS_DIR / task.key
    assert sorted(p.name for p in mine.iterdir()) == sorted(p.name for p in ref.iterdir())
    for name in ("scenario.yaml", "coverage.csv", "flows.csv", "events.jsonl", "targets.csv"):
        assert (mine / name).read_bytes() == (ref / name).read_bytes(), name
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (mine, ref))
    assert a == b
    assert (mine / "coverage.csv").read_text().splitlines()[0] == f"t_s,seed_{task.seed},mean"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = "3"
    with log.open("wb") as f:
        return subprocess.Popen(
            [sys.executable, "-m", *argv],
            stdout=f,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=REPO,
            start_new_session=True,  # its own group: the nanny and its worker die together
        )


def _kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


def test_a_dask_cluster_that_loses_a_worker_completes_each_result_once_and_identically(
    local_run: Done, tmp_path: Path
) -> None:
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        _start(
            [
                *("distributed.cli.dask_scheduler", "--host", "127.0.0.1"),
                *("--port", str(port), "--no-dashboard"),
            ],
            tmp_path / "scheduler.log",
        )
    ]
    try:
        for name in ("a", "b"):
            procs.append(
                _start(
                    [
                        *("distributed.cli.dask_worker", address, "--nthreads", "1"),
                        *("--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"),
                        *("--name", name),
                    ],
                    tmp_path / f"worker-{name}.log",
                )
            )
        client = Client(address, timeout=GUARD_S)  # type: ignore[no-untyped-call]
        try:
            client.wait_for_workers(2, timeout=GUARD_S)
            plan = load_sweep(sweep_file(tmp_path, seeds=3))
            out = tmp_path / "out"
            out.mkdir()
            victim = procs[1]

            def kill_after_first_result() -> None:
                wait_for_first_result(out)
                _kill(victim)

            killer = threading.Thread(target=kill_after_first_result, daemon=True)
            killer.start()
            outcome = run_sweep(plan, out, client, show_progress=False)
            killer.join(timeout=GUARD_S)
        finally:
            client.close()  # type: ignore[no-untyped-call]
        assert victim.poll() is not None, "the worker was not killed"
        assert outcome.status is RunStatus.OK, outcome.reasons
        assert (outcome.done, outcome.failed) == (6, 0)
        keys = sorted(t.key for t in plan.tasks)
        assert results(out) == keys
        rows = read_csv(out / RUNS_CSV)
        assert sorted(r["key"] for r in rows) == keys  # each exactly once
        for name in (RUNS_CSV, SUMMARY_CSV):
            assert (out / name).read_bytes() == (local_run.out / name).read_bytes(), name
    finally:
        for proc in reversed(procs):
            _kill(proc)


def test_ctrl_c_keeps_the_done_work_and_a_rerun_does_only_the_rest(
    local: Cluster, tmp_path: Path
) -> None:
    path = sweep_file(tmp_path, seeds=4, name="r")
    out = tmp_path / "out"
    err = tmp_path / "sweep.err"
    with err.open("wb") as f:
        proc = subprocess.Popen(
            [
                *(sys.executable, "-m", "gcs.cli", "sweep", str(path)),
                *("--out", str(out), "--workers", "1", "--quiet"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=f,
            cwd=REPO,
            env={**os.environ, "PYTHONPATH": str(REPO)},
            start_new_session=True,
            # A child of a non-interactive shell may inherit SIGINT ignored: restore it.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
    try:
        wait_for_first_result(out, alive=lambda: proc.poll() is None)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
        assert proc.wait(timeout=GUARD_S) == 130, err.read_text()
    finally:
        _kill(proc)
    manifest = json.loads((out / MANIFEST_JSON).read_text())
    assert (manifest["partial"], manifest["status"]) == (True, "partial")
    done_before = manifest["done_tasks"]
    assert 1 <= done_before < 8
    assert len(read_csv(out / RUNS_CSV)) == done_before
    # The sweep's end makes the report of what is done, marked partial.
    assert "**Partial sweep**" in (out / "report.md").read_text(encoding="utf-8")
    kept = {n for n in results(out) if not n.startswith(".")}
    assert len(kept) == done_before

    plan = load_sweep(path)
    outcome = run_sweep(plan, out, local.client, show_progress=False)
    assert outcome.status is RunStatus.OK
    assert (outcome.skipped, outcome.submitted) == (done_before, 8 - done_before)
    assert outcome.written + outcome.existed == 8 - done_before
    assert set(results(out)) == {t.key for t in plan.tasks} and kept <= set(results(out))
    assert len(read_csv(out / RUNS_CSV)) == 8
    assert json.loads((out / MANIFEST_JSON).read_text())["status"] == "ok"
    again = run_sweep(plan, out, None, show_progress=False)  # nothing left: tables only
    assert (again.submitted, again.done, again.status) == (0, 8, RunStatus.OK)


def test_a_task_that_raises_is_one_failure_line_and_the_sweep_is_degraded(
    local: Cluster, tmp_path: Path
) -> None:
    plan = load_sweep(sweep_file(tmp_path, seeds=1, name="f"))
    out = tmp_path / "out"
    (out / RUNS_DIR / plan.tasks[0].key).mkdir(parents=True)
    (out / RUNS_DIR / plan.tasks[0].key / "notes.txt").write_text("not a result\n")
    outcome = run_sweep(plan, out, local.client, show_progress=False)
    assert outcome.status is RunStatus.DEGRADED and exit_code(outcome.status) == 3
    assert (outcome.done, outcome.failed) == (1, 1)
    lines = (out / FAILURES_JSONL).read_text().splitlines()
    assert len(lines) == 1
    failure = json.loads(lines[0])
    assert failure["key"] == plan.tasks[0].key and failure["seed"] == 1
    assert "exists without metrics.json" in failure["error"]
    assert [r["key"] for r in read_csv(out / RUNS_CSV)] == [plan.tasks[1].key]
    summary = read_csv(out / SUMMARY_CSV)
    assert [s["n"] for s in summary] == ["0", "1"] and summary[0]["coverage_mean"] == ""
    assert summary[1]["coverage_mean"] != "" and summary[1]["coverage_ci95"] == ""  # n == 1
    manifest = json.loads((out / MANIFEST_JSON).read_text())
    assert (manifest["status"], manifest["failed_tasks"], manifest["partial"]) == (
        "degraded",
        1,
        False,
    )

    other = load_sweep(sweep_file(tmp_path / "v", seeds=1, name="f"), version="0.0.0-other")
    every = run_sweep(other, tmp_path / "out2", local.client, show_progress=False)
    assert every.status is RunStatus.FAILED and exit_code(every.status) == 1
    assert every.failed == 2 and every.done == 0
    errors = [json.loads(x)["error"] for x in (tmp_path / "out2" / FAILURES_JSONL).open()]
    assert all("runs version" in e for e in errors) and len(errors) == 2
