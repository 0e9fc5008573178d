"""Ctrl-C stops the engine at the next step, even when it lands where Python loses it; SIGTERM
stops ``gcs simulate`` as Ctrl-C does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path
from typing import Any

import pytest

from gcs.engine import SwarmEngine
from gcs.interrupt import StopRequest, ctrl_c_requests_stop
from tests.gcs.smoke_flow import FLOW, SMOKE
from uav_agent.config import load_scenario

STOP_AT_S = 20.0
REPO = Path(__file__).resolve().parents[2]


class _Litter:
    """Garbage whose finaliser runs in the middle of a step (as the collector's would)."""


def _ctrl_c_in_a_finaliser(engine: SwarmEngine, t: float) -> None:
    if t == STOP_AT_S:
        litter = _Litter()
        weakref.finalize(litter, signal.raise_signal, signal.SIGINT)
        # With Python's own handler, the KeyboardInterrupt raised in the finaliser is printed
        # as "Exception ignored" and lost: the run went on to its end.
        del litter


def test_a_ctrl_c_inside_a_finaliser_still_stops_the_run_at_the_next_step() -> None:
    scenario = load_scenario(SMOKE, FLOW)
    engine = SwarmEngine(scenario, 1, observer=_ctrl_c_in_a_finaliser)
    result = engine.run()
    assert result.partial
    assert STOP_AT_S <= engine.fleet.time <= STOP_AT_S + engine.fleet.dt + 1e-9
    # Python's handler is back once the engine stops.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_second_ctrl_c_raises_at_once() -> None:
    with ctrl_c_requests_stop() as stop:
        signal.raise_signal(signal.SIGINT)
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)


def test_another_handler_is_left_alone() -> None:
    seen: list[int] = []

    def mine(signum: int, _frame: Any) -> None:
        seen.append(signum)

    previous = signal.signal(signal.SIGINT, mine)
    try:
        with ctrl_c_requests_stop() as stop:
            signal.raise_signal(signal.SIGINT)
        assert seen == [signal.SIGINT] and not stop.requested
        assert signal.getsignal(signal.SIGINT) is mine
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("jobs", [1, 2])
def test_sigterm_stops_gcs_simulate_as_ctrl_c_does(tmp_path: Path, jobs: int) -> None:
    out = tmp_path / "run"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "gcs.cli", "simulate", str(SMOKE), "--quiet",
            "--seeds", str(jobs), "--jobs", str(jobs), "--out", str(out),
            "--set", "run.duration_s=3000", "--set", "run.metrics_end_s=3000",
        ],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        # The results folder's scenario.yaml is the first thing simulate writes.
        while not (out / "scenario.yaml").exists() and proc.poll() is None:
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    doc = json.loads((out / "metrics.json").read_text())
    assert (doc["status"], doc["partial"]) == ("partial", True)
    assert [r["code"] for r in doc["reasons"]][:1] == ["interrupted"]
    assert "Traceback" not in err


def test_a_signal_a_forked_worker_takes_with_its_parents_handler_is_kept_not_raised() -> None:
    # A pool worker forked while the parent's flag handler was in place can get the
    # parent's forwarded SIGINT inside the fork's own handlers, before its initializer
    # sets its own: raising there killed the worker with a traceback (CI, loaded machine).
    inherited = StopRequest()
    inherited._pid = -1  # as if created in the parent this process was forked from
    inherited.handle(signal.SIGINT, None)  # must not raise
    assert not inherited.requested
    with ctrl_c_requests_stop() as stop:  # the worker's engine: it starts stopped
        assert (stop.requested, stop.signum) == (True, signal.SIGINT)
    with ctrl_c_requests_stop() as stop:  # taken once
        assert not stop.requested
