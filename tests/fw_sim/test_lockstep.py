"""Lockstep time (fw-sim --lockstep-port): STEP/DONE over real UDP, pymavlink as the GCS."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.clock import ManualClock
from fw_sim.gcs_client import GcsClient
from fw_sim.lockstep import ControlError, Step, Stop, parse_control
from fw_sim.mavlink.telemetry import ID, StreamSchedule
from fw_sim.simulation import SimConfig, Simulation, whole_steps
from fw_sim.udp import UdpHost, bind_udp

FW_SIM = [sys.executable, "-m", "fw_sim.cli"]
GPI = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
REPLY_TIMEOUT = 5.0


@dataclasses.dataclass
class Lockstep:
    """A lockstep UdpHost served from a thread, and a launcher's control socket to it."""

    sim: Simulation
    host: UdpHost
    control: socket.socket
    thread: threading.Thread

    def send(self, text: str | bytes) -> str:
        self.control.send(text.encode("ascii") if isinstance(text, str) else text)
        reply, _ = self.control.recvfrom(1024)
        return reply.decode("ascii")

    def step(self, t: float | str) -> None:
        text = t if isinstance(t, str) else repr(t)
        assert self.send(f"STEP {text}") == f"DONE {text}"

    def gcs(self, k: int = 0) -> GcsClient:
        gcs = GcsClient(f"udpout:127.0.0.1:{self.host.ports[k]}")
        gcs.target_system = self.sim.endpoints[k].sysid
        gcs.send_heartbeat()  # the vehicle answers whoever talks to it
        return gcs


@contextmanager
def lockstep_host(config: SimConfig, until: float | None = None) -> Iterator[Lockstep]:
    sim = Simulation(config, unix_time_at_start=time.time())
    host = UdpHost(sim, ManualClock(), base_port=0)
    server = bind_udp("127.0.0.1", 0, what="lockstep control", flag="--lockstep-port")
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(REPLY_TIMEOUT)
    client.connect(server.getsockname())
    thread = threading.Thread(
        target=host.run_lockstep, args=(server,), kwargs={"until": until}, daemon=True
    )
    thread.start()
    try:
        yield Lockstep(sim, host, client, thread)
    finally:
        host.stop()
        thread.join(timeout=10)
        client.close()
        server.close()
        host.close()


def take(gcs: GcsClient) -> list[Any]:
    """Every message already in the GCS's socket buffer, without waiting."""
    out = []
    while (m := gcs.conn.recv_match(blocking=False)) is not None:
        if m.get_type() != "BAD_DATA":
            out.append(m)
    return out


def of_type(msgs: list[Any], kind: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == kind]


# --- the protocol, sans-IO -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "empty datagram"),
        (b"HELLO", "unknown command 'HELLO'"),
        (b"step 1", "unknown command 'step'"),
        (b"STEP", "STEP takes one time"),
        (b"STEP 1 2", "STEP takes one time"),
        (b"STEP abc", "is not a number"),
        (b"STEP nan", "is not a number"),
        (b"STEP inf", "is not a number"),
        (b"STEP 1_0", "is not a number"),
        (b"STEP 0.5", "time cannot go back"),
        (b"STEP 1e300", "beyond the longest run"),
        (b"STOP now", "STOP takes no argument"),
        (b"\xff\xfe", "not ASCII"),
        (b"STEP " + b"9" * 600, "too long"),
    ],
)
def test_bad_control_datagrams_are_refused_with_a_reason(data: bytes, reason: str) -> None:
    with pytest.raises(ControlError, match=reason) as err:
        parse_control(data, now=1.0)
    assert "\n" not in str(err.value)


def test_good_control_datagrams() -> None:
    assert parse_control(b"STEP 12.50\n", now=1.0) == Step(12.5, "12.50")
    assert parse_control(b"STEP 1", now=1.0) == Step(1.0, "1")
    assert parse_control(b"STEP 1e1", now=1.0) == Step(10.0, "1e1")
    assert parse_control(b"STOP", now=1.0) == Stop()


@pytest.mark.parametrize(
    ("hz", "dt", "start"),
    [(5.0, 0.05, 0.0), (10.0, 0.02, 0.0), (4.0, 0.05, 3.35), (50.0, 0.02, 0.0), (1.0, 0.01, 7.0)],
)
def test_a_stream_stepped_at_its_interval_gives_one_message_every_step(
    hz: float, dt: float, start: float
) -> None:
    # STEP times as a launcher adds them up, and simulated time as the simulation makes it
    # (whole steps * dt): hours of steps, so that float error has time to pile up.
    schedule = StreamSchedule({}, 0.0)
    per_step = round(1.0 / hz / dt)
    steps0 = round(start / dt)
    schedule.set_interval(GPI, 1.0 / hz, steps0 * dt)
    launcher_t = steps0 * dt
    for k in range(1, 50_001):
        launcher_t += 1.0 / hz
        steps = whole_steps(launcher_t, dt)
        assert steps == steps0 + k * per_step, f"STEP {launcher_t!r} (#{k})"
        assert schedule.due(steps * dt) == [GPI], f"STEP {launcher_t!r} (#{k})"


def test_one_message_per_step_through_the_simulation() -> None:
    # The same through Simulation.advance_to and the endpoint, one physics step per STEP.
    sim = Simulation(SimConfig(dt=0.2, airborne=PlaneMode.LOITER))
    ep = sim.endpoints[0]
    ep.add_peer("gcs")
    ep.schedule.set_group_rate(M.MAV_DATA_STREAM_POSITION, 5.0, 0.0)
    built: list[float] = []
    original = ep.build_by_id

    def spy(msg_id: int, now: float) -> Any:
        if msg_id == GPI:
            built.append(now)
        return original(msg_id, now)

    ep.build_by_id = spy  # type: ignore[method-assign]
    t = 0.0
    for k in range(1, 3001):
        t += 0.2
        sim.advance_to(t)
        assert len(built) == k, f"STEP {t!r} (#{k})"
        ep.datagrams_to_send(sim.time)


# --- over UDP, host in a thread ------------------------------------------------------------


@pytest.mark.parametrize("how", ["SET_MESSAGE_INTERVAL", "REQUEST_DATA_STREAM"])
def test_step_moves_time_exactly_and_a_5hz_stream_gives_one_message_per_step(how: str) -> None:
    with lockstep_host(SimConfig(airborne=PlaneMode.LOITER)) as ls, ls.gcs() as gcs:
        if how == "SET_MESSAGE_INTERVAL":
            # Answered between steps, with no STEP needed.
            assert gcs.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, GPI, 200_000, timeout=2) == 0
        else:
            gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 5, 1)
        t = 0.0
        system_times = 0
        for k in range(1, 101):
            t += 0.2  # as a launcher adds up its steps: 0.6000000000000001, 1.5999999999...
            ls.step(t)
            msgs = take(gcs)
            gpi = of_type(msgs, "GLOBAL_POSITION_INT")
            assert len(gpi) == 1, f"STEP {t!r} (#{k}) gave {len(gpi)} GLOBAL_POSITION_INT"
            assert gpi[0].time_boot_ms == round(t * 1000)
            for st in of_type(msgs, "SYSTEM_TIME"):
                system_times += 1
                assert st.time_boot_ms == round(t * 1000)
        assert ls.sim.time == pytest.approx(20.0)
        assert system_times >= 19  # 1 Hz


def test_time_stands_still_without_step_but_the_gcs_is_answered() -> None:
    with lockstep_host(SimConfig(airborne=PlaneMode.LOITER)) as ls, ls.gcs() as gcs:
        for t in ("0", "0.25", "0.5"):
            ls.step(t)
        assert of_type(take(gcs), "GLOBAL_POSITION_INT")
        time.sleep(0.3)
        assert take(gcs) == []  # no telemetry without a STEP
        east = float(ls.sim.fleet.east[0])
        gcs.mav.param_request_read_send(1, 1, b"WP_LOITER_RAD", -1)
        reply = gcs.recv("PARAM_VALUE", 3.0)
        assert reply is not None and reply.param_value == 100.0
        time.sleep(0.2)
        assert [m.get_type() for m in take(gcs)] == []
        assert ls.sim.time == 0.5 and float(ls.sim.fleet.east[0]) == east
        # A STEP to the current time moves nothing either.
        ls.step("0.5")
        assert ls.sim.time == 0.5 and float(ls.sim.fleet.east[0]) == east
        ls.step("0.75")
        assert of_type(take(gcs), "GLOBAL_POSITION_INT")[0].time_boot_ms == 750


def _first_step_roll(with_waypoint: bool) -> tuple[float, list[str], float]:
    """Roll (degrees) after the first 0.05 s step, what came back, heading after 2 s."""
    with lockstep_host(SimConfig(airborne=PlaneMode.GUIDED)) as ls, ls.gcs() as gcs:
        assert gcs.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, ID["ATTITUDE"], 50_000) == 0
        if with_waypoint:
            lat, lon = ls.sim.config.frame.to_global(2000.0, 0.0)  # 2 km east: turn right
            gcs.mav.send(
                M.MAVLink_mission_item_int_message(
                    1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 100, 0
                )
            )
        ls.step("0.05")  # sent just before, so applied before this step's physics
        msgs = take(gcs)
        att = of_type(msgs, "ATTITUDE")
        assert len(att) == 1 and att[0].time_boot_ms == 50
        for k in range(2, 41):
            ls.step(round(k * 0.05, 2))
        gpi = of_type(take(gcs), "GLOBAL_POSITION_INT")[-1]
        assert gpi.time_boot_ms == 2000
        return math.degrees(att[0].roll), [m.get_type() for m in msgs], gpi.hdg / 100.0


def test_a_command_sent_before_a_step_is_applied_in_that_step() -> None:
    roll, kinds, heading = _first_step_roll(with_waypoint=True)
    assert "MISSION_ACK" in kinds
    assert roll == pytest.approx(4.5, abs=0.1)  # the first step already banks toward it
    assert 30.0 < heading < 70.0
    roll0, kinds0, heading0 = _first_step_roll(with_waypoint=False)
    assert "MISSION_ACK" not in kinds0
    assert roll0 < 0  # circling where GUIDED began
    assert heading0 < 10.0 or heading0 > 350.0


def test_duration_ends_the_run_after_the_step_that_reaches_it() -> None:
    with lockstep_host(SimConfig(), until=1.0) as ls:
        ls.step("0.5")
        assert ls.thread.is_alive()
        ls.step("1.0")  # answered, then the run ends
        ls.thread.join(timeout=5)
        assert not ls.thread.is_alive()
        assert ls.sim.time == pytest.approx(1.0)


def test_malformed_datagrams_get_err_and_the_host_goes_on() -> None:
    with lockstep_host(SimConfig()) as ls:
        ls.step("1")
        for bad in (b"HELLO", b"STEP", b"STEP x", b"STEP 0.5", b"\x00\xff", b""):
            assert ls.send(bad).startswith("ERR ")
        assert ls.host.counters["control_errors"] == 6
        ls.step("2")
        assert ls.sim.time == pytest.approx(2.0)
        assert ls.send("STOP") == "BYE"
        ls.thread.join(timeout=5)
        assert not ls.thread.is_alive()


# --- the fw-sim command --------------------------------------------------------------------


def _wait_for(path: Path, proc: subprocess.Popen[str], timeout: float = 10.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            data: dict[str, Any] = json.loads(path.read_text())
            return data
        if proc.poll() is not None:
            raise AssertionError(f"fw-sim exited early: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("no ready file")


@contextmanager
def fw_sim(*args: str) -> Iterator[subprocess.Popen[str]]:
    proc = subprocess.Popen(
        [*FW_SIM, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def test_fw_sim_lockstep_ready_file_errors_and_stop(tmp_path: Path) -> None:
    ready = tmp_path / "ready.json"
    with fw_sim(
        "--count",
        "2",
        "--base-port",
        "0",
        "--lockstep-port",
        "0",
        "--ready-file",
        str(ready),
        "--airborne",
        "GUIDED",
    ) as proc:
        info = _wait_for(ready, proc)
        assert set(info) == {"lockstep_port", "ports"}
        ports = info["ports"]
        assert len(ports) == 2 and len(set(ports)) == 2
        assert not list(tmp_path.glob(".*.tmp"))
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ctl,
            GcsClient(f"udpout:127.0.0.1:{ports[1]}") as gcs,
        ):
            ctl.settimeout(REPLY_TIMEOUT)
            ctl.connect(("127.0.0.1", info["lockstep_port"]))

            def send(data: bytes) -> bytes:
                ctl.send(data)
                return ctl.recv(1024)

            gcs.target_system = 2
            gcs.send_heartbeat()
            assert send(b"STEP 0") == b"DONE 0"
            hb = of_type(take(gcs), "HEARTBEAT")
            assert hb and hb[0].custom_mode == PlaneMode.GUIDED
            assert send(b"STEP 1.0") == b"DONE 1.0"
            for bad in (b"HELLO", b"STEP -1", b"STEP soon", b"\xff" * 3000, b"STEP 0.5"):
                assert send(bad).startswith(b"ERR ")
            # Still serving: MAVLink between steps, and time.
            assert gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, ID["HOME_POSITION"]) == 0
            assert send(b"STEP 1.5") == b"DONE 1.5"
            gpi = of_type(take(gcs), "GLOBAL_POSITION_INT")
            assert gpi and gpi[-1].time_boot_ms == 1500
            assert send(b"STOP") == b"BYE"
        assert proc.wait(timeout=10) == 0
        _, err = proc.communicate(timeout=5)
    assert f"lockstep control on 127.0.0.1:{info['lockstep_port']}" in err
    assert err.count("lockstep: refused") == 5
    assert "Traceback" not in err


def test_fw_sim_lockstep_stops_on_sigterm(tmp_path: Path) -> None:
    ready = tmp_path / "ready.json"
    with fw_sim("--base-port", "0", "--lockstep-port", "0", "--ready-file", str(ready)) as proc:
        info = _wait_for(ready, proc)
        assert info["ports"] and info["lockstep_port"] > 0
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0


def test_fw_sim_lockstep_port_in_use_is_reported() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        out = subprocess.run(
            [*FW_SIM, "--base-port", "0", "--lockstep-port", str(port)],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
    assert out.returncode == 2
    assert f"127.0.0.1:{port} (lockstep control) is already in use" in out.stderr


def test_help_explains_lockstep_and_layout() -> None:
    out = subprocess.run(
        [*FW_SIM, "--help"], capture_output=True, text=True, timeout=30, check=False
    )
    assert out.returncode == 0
    for words in ("--lockstep-port", "--ready-file", "--layout", "STEP", "DONE", "STOP"):
        assert words in out.stdout
