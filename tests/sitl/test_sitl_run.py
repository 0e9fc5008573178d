"""End-to-end SITL runs: real fw-sim and uav-agent subprocesses, real Zenoh and MAVLink on
loopback, the ground station in this process (``gcs.sitl.run``)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest
import zenoh
from pymavlink import mavutil

from gcs.sitl.run import LiveStatus, SitlOptions, SitlRun
from uav_agent.adapters.zenoh_mesh import close_session, zenoh_config
from uav_agent.config import load_scenario
from uav_agent.security import RunKey

pytestmark = pytest.mark.timeout(300)

SCENARIO = "scenarios/sitl-small.yaml"


def _scenario(duration: float, *extra: str) -> Any:
    return load_scenario(
        SCENARIO,
        [f"run.duration_s={duration}", f"run.metrics_end_s={duration}", *extra],
    )


def _free_endpoint() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _orphans(marker: str) -> list[int]:
    """Processes whose command line mentions ``marker`` (the run's own folder)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if marker in cmdline:
            found.append(int(entry.name))
    return found


def _last_fix_s(out: Path, sysid: int) -> float:
    """Boot time of the last position in a UAV's telemetry log."""
    log = mavutil.mavlink_connection(str(out / "tlogs" / f"uav{sysid:03d}.tlog"))
    last = 0.0
    while (msg := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        last = msg.time_boot_ms / 1000.0
    log.close()
    return last


def _metrics(out: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / "metrics.json").read_text())
    return data


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def test_five_uavs_find_a_target_route_data_to_the_bs_and_leave_no_orphan(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = SitlRun(_scenario(90.0), SitlOptions(out_dir=out, seed=1)).run()
    assert not result.partial
    assert result.sim_time_s == pytest.approx(90.0)
    events = _events(out)
    kinds = {e["kind"] for e in events}
    assert "target_found" in kinds
    assert "flow_started" in kinds
    metrics = _metrics(out)
    summary = metrics["summary"]
    assert summary["flows"]["mean"] >= 1
    assert summary["pdr"]["mean"] > 50.0  # data reached the BS over the mesh
    assert summary["coverage"]["mean"] > 0
    assert summary["route_length"]["mean"] >= 1
    counters = metrics["extra"]["counters"]["1"]
    assert counters["bursts_in"] > 0 and counters["acks_in"] > 0
    assert metrics["extra"]["sitl"]["reports_missing"] == []
    # The agents' routing counters, summed from their final reports (the RREQ flood's
    # echoes and duplicates at least).
    routing = metrics["extra"]["routing_counters"]["1"]
    assert routing == result.routing_counters
    assert any(k.startswith("rreq_") and v > 0 for k, v in routing.items()), routing
    # The route map, from the agents' own parts at the window's middle.
    assert (out / "route_map.png").stat().st_size > 10_000
    # One telemetry log per UAV, readable by pymavlink.
    for k in range(1, 6):
        log = mavutil.mavlink_connection(str(out / "tlogs" / f"uav{k:03d}.tlog"))
        msg = log.recv_match(type="GLOBAL_POSITION_INT")
        assert msg is not None and msg.get_srcSystem() == k
        log.close()
    assert _orphans(str(out)) == []


def test_an_agent_killed_mid_run_is_a_failure_and_the_others_carry_on(tmp_path: Path) -> None:
    out = tmp_path / "run"
    killed: list[int] = []

    def progress(st: LiveStatus) -> None:
        if st.t >= 30.0 and not killed and "uav002" in st.pids:
            killed.append(st.pids["uav002"])
            os.kill(st.pids["uav002"], signal.SIGKILL)

    result = SitlRun(_scenario(60.0), SitlOptions(out_dir=out, seed=1), progress).run()
    assert killed
    assert not result.partial
    assert result.sim_time_s == pytest.approx(60.0)
    failed = [e for e in _events(out) if e["kind"] == "uav_failed"]
    assert [(e["node"], e["reason"]) for e in failed] == [(2, "crash")]
    assert 30.0 <= failed[0]["t"] <= 35.0
    sitl = _metrics(out)["extra"]["sitl"]
    assert sitl["reports_missing"] == [2]
    assert sitl["failures"]["2"]["reason"] == "crash"
    # The others flew on to the end (each sent its final report) and so did their planes,
    # while the killed agent's plane died with it.
    assert _last_fix_s(out, 3) >= 59.0
    assert _last_fix_s(out, 2) < 32.0
    assert _orphans(str(out)) == []


def test_malformed_mesh_frames_and_acks_are_counted_and_dropped(tmp_path: Path) -> None:
    out = tmp_path / "run"
    endpoint = _free_endpoint()
    key = RunKey(bytes(range(32)))
    sent: list[bool] = []
    session: list[zenoh.Session] = []

    def progress(st: LiveStatus) -> None:
        if st.t >= 10.0 and not sent:
            # The router's credentials (derived from the run key) let it in.
            s = zenoh.open(zenoh_config("client", listen=[], connect=[endpoint], key=key))
            session.append(s)
            s.put("swarm/mesh/node/3", b"\x00garbage")
            s.put("swarm/mesh/node/3", b"ZM\x02" + bytes(60))
            s.put("swarm/sync/ack/3", b"{not json")
            sent.append(True)

    run = SitlRun(
        _scenario(30.0),
        SitlOptions(out_dir=out, seed=1, zenoh_endpoint=endpoint, run_key=key),
        progress,
    )
    try:
        result = run.run()
    finally:
        for s in session:
            close_session(s)
    assert sent and not result.partial
    counters = _metrics(out)["extra"]["counters"]["1"]
    assert counters["mesh_auth_truncated"] >= 1
    assert counters["mesh_auth_malformed"] >= 1
    assert result.counters.get("sync_auth_truncated", 0) >= 1
    assert run.auth_rejected >= 3
    assert _metrics(out)["extra"]["sitl"]["auth_rejected"] == run.auth_rejected
    assert _orphans(str(out)) == []


def test_a_signed_run_flies_and_a_crash_still_kills_its_signed_vehicle(tmp_path: Path) -> None:
    out = tmp_path / "run"
    key = bytes(range(32))
    killed: list[int] = []

    cmdlines: list[bytes] = []

    def progress(st: LiveStatus) -> None:
        if st.t >= 10.0 and not killed and "uav004" in st.pids:
            for pid in st.pids.values():
                with contextlib.suppress(OSError):
                    cmdlines.append(Path(f"/proc/{pid}/cmdline").read_bytes())
            killed.append(st.pids["uav004"])
            os.kill(st.pids["uav004"], signal.SIGKILL)

    result = SitlRun(
        _scenario(20.0), SitlOptions(out_dir=out, seed=1, signing_key=key), progress
    ).run()
    assert not result.partial and killed
    # The children got the key by path: no command line on the host shows it.
    assert cmdlines and not any(key.hex().encode() in c for c in cmdlines)
    counters = _metrics(out)["extra"]["counters"]["1"]
    assert counters["process_telemetry"] >= 4 * 90  # every UAV heard its autopilot
    assert counters.get("mavlink_frames_bad_signature", 0) == 0
    # The monitor's signed PARAM_SET was accepted: the crashed agent's plane fell silent.
    assert _last_fix_s(out, 4) < 12.0 < _last_fix_s(out, 3)
    assert _orphans(str(out)) == []


def test_lockstep_runs_are_repeatable(tmp_path: Path) -> None:
    summaries = []
    events = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        SitlRun(_scenario(60.0), SitlOptions(out_dir=out, seed=1)).run()
        summaries.append(_metrics(out)["summary"])
        events.append((out / "events.jsonl").read_text())
    assert summaries[0]["flows"]["mean"] >= 1  # data flowed: the data plane is covered too
    assert summaries[0] == summaries[1]
    assert events[0] == events[1]


def test_the_oracle_rule_gets_the_ground_station_s_global_view_every_step(tmp_path: Path) -> None:
    # mobility.connectivity=oracle: the ground station serves every UAV's true position and
    # next waypoint (from the Acks) before each STEP phase, outside the range gate.
    out = tmp_path / "oracle"
    SitlRun(_scenario(40.0, "mobility.connectivity=oracle"), SitlOptions(out_dir=out, seed=1)).run()
    data = _metrics(out)
    assert data["partial"] is False
    counters = data["extra"]["counters"]["1"]  # seed 1, summed over the agents
    assert counters["process_oracle_views"] > 0
    assert "process_oracle_missing" not in counters  # every STEP phase had its view
    # Each agent takes one view per STEP phase, as it takes its telemetry.
    assert counters["process_oracle_views"] >= counters["process_telemetry"]
    decisions = [e for e in _events(out) if e["kind"] == "waypoint"]
    assert any(e["reason"] == "best-connected" for e in decisions)


def test_scenario_failures_stop_the_drawn_agent_and_vehicle_at_their_time(tmp_path: Path) -> None:
    out = tmp_path / "run"
    scenario = _scenario(
        40.0,
        "failures.fraction=0.2",
        "failures.window_start_s=10",
        "failures.window_end_s=30",
    )
    result = SitlRun(scenario, SitlOptions(out_dir=out, seed=1)).run()
    assert not result.partial
    ((node, when),) = result.failures.items()  # one UAV of five
    failed = [e for e in _events(out) if e["kind"] == "uav_failed"]
    assert [(e["node"], e["reason"]) for e in failed] == [(node, "failure")]
    # Stopped at the first tick at or after its drawn time, which is the engine's draw.
    import numpy as np

    from gcs.engine.world import draw_world
    from uav_agent.core.seeds import node_seeds

    world_seq, _, _ = node_seeds(1, 5)
    drawn = draw_world(scenario, np.random.default_rng(world_seq)).failures
    assert set(drawn) == {node}
    assert drawn[node] <= when < drawn[node] + 0.2 + 1e-9
    # The stopped agent still reported (nothing lost), and its plane fell silent with it.
    assert _metrics(out)["extra"]["sitl"]["reports_missing"] == []
    assert _last_fix_s(out, node) <= drawn[node] + 0.3
    assert _orphans(str(out)) == []


def test_ctrl_c_on_gcs_run_stops_everything_and_writes_partial_results(tmp_path: Path) -> None:
    import sys

    from tests.sitl.progress import RunWatcher

    out = tmp_path / "run"
    run = RunWatcher(
        [sys.executable, "-m", "gcs.cli", "run", SCENARIO, "--out", str(out)], new_session=True
    )
    try:
        # Running: the clock has moved (as its live line shows, whatever the machine's load).
        run.wait_for_sim_time(2.0)
        run.proc.send_signal(signal.SIGINT)
    finally:
        code, _, err = run.finish()
    assert code == 130, err
    metrics = _metrics(out)
    assert metrics["partial"] is True
    assert metrics["status"] == "partial"
    assert [r["code"] for r in metrics["reasons"]] == ["interrupted"]
    assert 0 < metrics["extra"]["sim_time_s"]["1"] < 300
    assert _orphans(str(out)) == []


def test_a_paced_run_gives_the_lockstep_run_s_results(tmp_path: Path) -> None:
    # --speedup only paces the same lockstep clock: the results cannot depend on it.
    outs = []
    for k, speedup in enumerate((None, 40.0)):
        out = tmp_path / f"run{k}"
        r = SitlRun(_scenario(20.0), SitlOptions(out_dir=out, seed=2, speedup=speedup)).run()
        assert not r.partial
        outs.append(out)
    assert _metrics(outs[0])["extra"]["sitl"]["mode"] == "lockstep"
    assert _metrics(outs[1])["extra"]["sitl"]["mode"] == "paced x40.0"
    assert _metrics(outs[0])["summary"] == _metrics(outs[1])["summary"]
    assert (outs[0] / "events.jsonl").read_text() == (outs[1] / "events.jsonl").read_text()


def test_a_report_s_routing_counters_keep_only_counts() -> None:
    from gcs.sitl.run import _tally

    raw = {"rreq_echo": 3, "x": -1, "y": 1.5, "z": True, "w": "7", 4: 4, "rreq_duplicate": 0}
    assert _tally(raw) == {"rreq_echo": 3, "rreq_duplicate": 0}
    assert _tally(["not", "a", "dict"]) == {}
    assert _tally(None) == {}
