"""A run that went wrong says so: metrics.json's status and reasons, and the exit code."""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import pytest

import gcs.simulate
from gcs import cli
from gcs.engine import EngineResult, run_seed
from gcs.grid import plan_grid, run_grid
from gcs.results.status import (
    EXIT_CODES,
    REASON_STATUS,
    Reason,
    RunStatus,
    describe_exit,
    exit_code,
    run_status,
    status_of,
)
from gcs.simulate import simulate
from tests.gcs.smoke_flow import FLOW, SMOKE
from uav_agent.config import load_scenario
from uav_agent.security.replay import auth_rejected

SHORT = ["run.duration_s=4", "run.metrics_start_s=0", "run.metrics_end_s=4", "swarm.uavs=4"]


def test_the_worst_reason_sets_the_status_and_the_exit_code() -> None:
    assert status_of([]) is RunStatus.OK and exit_code(RunStatus.OK) == 0
    crash = Reason("uav_crashed", "uav002 exited with signal 9 (SIGKILL) at t = 3.0 s")
    stop = Reason("interrupted", "stopped by Ctrl-C")
    lost = Reason("fw_sim_exited", "fw-sim exited with status 1")
    assert status_of([crash]) is RunStatus.DEGRADED
    assert status_of([crash, stop]) is RunStatus.PARTIAL
    assert status_of([stop, lost, crash]) is RunStatus.FAILED
    # A run stopped early is at least partial, whatever its reasons say.
    assert run_status(True, []) is RunStatus.PARTIAL
    assert run_status(True, [crash]) is RunStatus.PARTIAL
    assert run_status(False, [crash]) is RunStatus.DEGRADED
    # Every status has its own code; 2 stays the refused input's.
    assert sorted(EXIT_CODES.values()) == [0, 1, 3, 130]
    assert set(REASON_STATUS.values()) == set(RunStatus) - {RunStatus.OK}
    with pytest.raises(ValueError, match="unknown reason"):
        Reason("oops", "")


def test_an_exit_names_its_status_or_signal() -> None:
    assert describe_exit(0) == "status 0"
    assert describe_exit(1) == "status 1"
    assert describe_exit(-signal.SIGKILL) == "signal 9 (SIGKILL)"
    assert describe_exit(-signal.SIGTERM) == "signal 15 (SIGTERM)"
    assert describe_exit(-200) == "signal 200"
    assert describe_exit(None) == "still running"


def test_authentication_rejections_are_summed_from_every_counter_named_so() -> None:
    assert auth_rejected({"phases": 7, "bursts_in": 3}) == 0
    counters = {"auth_bad_mac": 2, "sync_auth_replay": 3, "mesh_auth_unknown_sender": 1, "x": 9}
    assert auth_rejected(counters) == 6


def _flaky_run_seed(bad: set[int]) -> Any:
    def run(scenario: Any, seed: int, progress: Any = None, **kwargs: Any) -> EngineResult:
        if seed in bad:
            raise RuntimeError(f"boom in seed {seed}")
        return run_seed(scenario, seed, progress=progress, **kwargs)

    return run


def test_a_seed_that_raises_degrades_the_run_and_the_others_are_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(gcs.simulate, "run_seed", _flaky_run_seed({2}))
    scenario = load_scenario(SMOKE, SHORT)
    outcome = simulate(scenario, [1, 2, 3], tmp_path, jobs=1, show_progress=False)
    assert outcome.status is RunStatus.DEGRADED and not outcome.partial
    assert [r.seed for r in outcome.results] == [1, 3]
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert (doc["status"], doc["partial"]) == ("degraded", False)
    assert doc["reasons"] == [
        {"code": "seed_error", "detail": "seed 2: RuntimeError: boom in seed 2"}
    ]
    assert [s["seed"] for s in doc["seeds"]] == [1, 3]


def test_no_seed_with_a_result_fails_the_run_and_the_command_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(gcs.simulate, "run_seed", _flaky_run_seed({1, 2}))
    sets = [a for s in SHORT for a in ("--set", s)]
    out = tmp_path / "r"
    code = cli.main(
        ["simulate", str(SMOKE), "--seeds", "2", "--jobs", "1", "--quiet", "--out", str(out), *sets]
    )
    assert code == 1
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "failed"
    assert [r["code"] for r in doc["reasons"]] == ["seed_error", "seed_error", "no_result"]
    assert "status failed" in capsys.readouterr().out


def test_a_clean_simulate_is_ok_and_exits_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sets = [a for s in SHORT for a in ("--set", s)]
    out = tmp_path / "r"
    assert (
        cli.main(["simulate", str(SMOKE), "--jobs", "1", "--quiet", "--out", str(out), *sets]) == 0
    )
    doc = json.loads((out / "metrics.json").read_text())
    assert (doc["status"], doc["reasons"], doc["partial"]) == ("ok", [], False)


def test_a_grid_carries_its_points_reasons(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(gcs.simulate, "run_seed", _flaky_run_seed({2}))
    points = plan_grid(SMOKE, ["pipe"], [1.0, 2.0], SHORT)
    outcome = run_grid(points, [1, 2], tmp_path, jobs=1, show_progress=False)
    assert outcome.status is RunStatus.DEGRADED and exit_code(outcome.status) == 3
    doc = json.loads((tmp_path / "grid.json").read_text())
    assert doc["status"] == "degraded" and doc["partial"] is False
    assert [r["detail"] for r in doc["reasons"]] == [
        "pipe-1Mbps: seed 2: RuntimeError: boom in seed 2",
        "pipe-2Mbps: seed 2: RuntimeError: boom in seed 2",
    ]
    assert [p["status"] for p in doc["points"]] == ["degraded", "degraded"]


def test_ctrl_c_in_simulate_is_partial_with_its_reason_and_exits_130(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted_at_seed_2(
        scenario: Any, seed: int, progress: Any = None, **kwargs: Any
    ) -> EngineResult:
        if seed == 2:
            raise KeyboardInterrupt  # as SIGINT arrives in the running seed
        return run_seed(scenario, seed, progress=progress, **kwargs)

    monkeypatch.setattr(gcs.simulate, "run_seed", interrupted_at_seed_2)
    sets = [a for s in SHORT for a in ("--set", s)]
    out = tmp_path / "r"
    argv = ["simulate", str(SMOKE), "--seeds", "3", "--jobs", "1", "--quiet", "--out", str(out)]
    assert cli.main([*argv, *sets]) == 130
    doc = json.loads((out / "metrics.json").read_text())
    assert (doc["status"], doc["partial"]) == ("partial", True)
    assert [r["code"] for r in doc["reasons"]] == ["interrupted"]
    assert [s["seed"] for s in doc["seeds"]] == [1]


def test_control_frames_cut_at_the_round_limit_degrade_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import gcs.engine.swarm

    # One round: every instant whose control frames get answered (the RREQ flood of the
    # flow that starts once the target 600 m from the BS is found) hits it.
    monkeypatch.setattr(gcs.engine.swarm, "MAX_DELIVER_ROUNDS", 1)
    outcome = simulate(load_scenario(SMOKE, FLOW), [1], tmp_path, jobs=1, show_progress=False)
    assert outcome.status is RunStatus.DEGRADED and exit_code(outcome.status) == 3
    hits = outcome.results[0].counters["echo_limit_hits"]
    assert hits > 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["status"] == "degraded"
    [reason] = doc["reasons"]
    assert reason["code"] == "echo_limit"
    assert f"at {hits} instant(s)" in reason["detail"]


def test_a_clean_run_counts_no_round_limit_hits(tmp_path: Path) -> None:
    outcome = simulate(load_scenario(SMOKE, SHORT), [1], tmp_path, jobs=1, show_progress=False)
    assert outcome.results[0].counters["echo_limit_hits"] == 0
    assert outcome.status is RunStatus.OK
