"""A SITL run that went wrong says so: `gcs run` as a real subprocess (real fw-sim and
uav-agent children, real Zenoh and MAVLink on loopback), one of its children killed mid-run;
the exit code and metrics.json's status and reasons tell it from a clean run."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
from pathlib import Path
from typing import Any

import pytest

from gcs.sitl.run import LiveStatus, SitlOptions, SitlRun
from tests.sitl.progress import RunWatcher, pid_of
from uav_agent.config import load_scenario

pytestmark = pytest.mark.timeout(400)

SCENARIO = "scenarios/sitl-small.yaml"


def _start(out: Path, duration_s: float, *extra: str) -> RunWatcher:
    """`gcs run` on the small scenario for ``duration_s``, its live line watched."""
    return RunWatcher(
        [
            sys.executable, "-m", "gcs.cli", "run", SCENARIO, "--out", str(out),
            "--set", f"run.duration_s={duration_s}", "--set", f"run.metrics_end_s={duration_s}",
            *extra,
        ]
    )  # fmt: skip


def _metrics(out: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / "metrics.json").read_text())
    return data


def test_a_clean_run_is_ok_and_exits_0(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code, stdout, stderr = _start(out, 20.0).finish()
    assert code == 0, stderr
    doc = _metrics(out)
    assert (doc["status"], doc["reasons"], doc["partial"]) == ("ok", [], False)
    assert doc["extra"]["sitl"]["auth_rejected"] == 0  # no outsider's frame refused
    assert "status ok" in stdout
    assert "Traceback" not in stderr


def test_an_agent_killed_mid_run_degrades_the_run_and_exits_3(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # Paced, so that the run is still going when the test looks (the results are the same).
    run = _start(out, 40.0, "--speedup", "10")
    try:
        run.wait_for_sim_time(10.0)
        pid = pid_of(str(out), "gcs.sitl.zygote", comm="uav002")
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
    finally:
        code, stdout, stderr = run.finish()
    assert code == 3, stderr
    doc = _metrics(out)
    assert (doc["status"], doc["partial"]) == ("degraded", False)
    assert [r["code"] for r in doc["reasons"]] == ["uav_crashed"]
    detail = doc["reasons"][0]["detail"]
    assert detail.startswith("uav002 exited with signal 9 (SIGKILL) at t = "), detail
    assert doc["extra"]["sitl"]["failures"]["2"]["reason"] == "crash"
    assert "status degraded" in stdout
    assert "gcs: uav_crashed: uav002 exited with signal 9 (SIGKILL)" in stderr
    assert "Traceback" not in stderr


def test_fw_sim_killed_mid_run_fails_the_run_with_its_signal_and_exits_1(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run = _start(out, 40.0, "--speedup", "10")
    try:
        run.wait_for_sim_time(10.0)
        pid = pid_of(str(out), "fw_sim.cli")
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
    finally:
        code, _, stderr = run.finish()
    assert code == 1, stderr
    assert "fw-sim exited with signal 9 (SIGKILL) at t = " in stderr
    doc = _metrics(out)  # what was measured up to it is written
    assert (doc["status"], doc["partial"]) == ("failed", True)
    codes = [r["code"] for r in doc["reasons"]]
    assert "fw_sim_exited" in codes
    lost = doc["reasons"][codes.index("fw_sim_exited")]["detail"]
    assert "signal 9 (SIGKILL)" in lost
    assert "Traceback" not in stderr


def test_an_agent_that_stops_answering_is_failed_by_the_ground_station(tmp_path: Path) -> None:
    out = tmp_path / "run"
    stopped: list[int] = []

    def progress(st: LiveStatus) -> None:
        if st.t >= 6.0 and not stopped and "uav003" in st.pids:
            stopped.append(st.pids["uav003"])
            os.kill(st.pids["uav003"], signal.SIGSTOP)  # alive, but silent

    scenario = load_scenario(SCENARIO, ["run.duration_s=15", "run.metrics_end_s=15"])
    run = SitlRun(scenario, SitlOptions(out_dir=out, seed=1, ack_timeout_s=10.0), progress)
    try:
        result = run.run()
    finally:
        for pid in stopped:  # the ground station killed it; in case it did not
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    assert stopped and not result.partial
    doc = _metrics(out)
    assert doc["status"] == "degraded"
    hung = [r["detail"] for r in doc["reasons"] if r["code"] == "uav_hung"]
    # Only uav003 was stopped; a live agent slower than 10 s on a loaded machine would be
    # listed too, so the check is that uav003 is among them.
    assert any(d.startswith("uav003 did not answer phase ") for d in hung), doc["reasons"]
    assert {r.code for r in run.reasons} <= {"uav_hung"}
