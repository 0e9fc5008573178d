"""fw_sim over real UDP on loopback, flown by a real pymavlink client.

The host runs on a real-time clock (25x), so on a loaded machine simulated time may advance in
bursts and telemetry samples may be late or lost. Nothing here depends on pacing: waits are for
a simulated time read from the vehicle's own telemetry (with generous wall-clock timeouts that
only bound a hang), and tolerances come from the samples that actually arrived.
"""

from __future__ import annotations

import math
import random
import select
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.gcs_client import GcsClient, waypoint
from fw_sim.geo import GeoFrame
from fw_sim.mavlink.codec import signing_key
from fw_sim.mavlink.flavour import GENERIC
from fw_sim.model.params import AirframeParams, BatteryParams

from .conftest import SimFactory

FRAME = GeoFrame(-35.363261, 149.165230, 584.0)
# Bounds a hang only; a loaded machine may be slow, so this is generous.
WALL_TIMEOUT = 120.0


def local(frame: GeoFrame, msg: object) -> tuple[float, float]:
    return frame.to_local_e7(msg.lat, msg.lon)  # type: ignore[attr-defined]


def positions(gcs: GcsClient, sim_seconds: float) -> list[tuple[float, float, float]]:
    """(t, east, north) from GLOBAL_POSITION_INT over ``sim_seconds`` of simulated time."""
    gcs.drain()
    out: list[tuple[float, float, float]] = []
    end = time.monotonic() + WALL_TIMEOUT
    while time.monotonic() < end:
        m = gcs.recv("GLOBAL_POSITION_INT", 1.0)
        if m is not None:
            e, n = local(FRAME, m)
            out.append((m.time_boot_ms / 1000.0, e, n))
            if out[-1][0] - out[0][0] >= sim_seconds:
                return out
    raise AssertionError(f"no {sim_seconds} s of positions in {WALL_TIMEOUT} s of wall time")


def sim_now(gcs: GcsClient) -> float:
    """The vehicle's simulated time, from the next position report."""
    m = gcs.recv("GLOBAL_POSITION_INT", WALL_TIMEOUT)
    assert m is not None
    return float(m.time_boot_ms) / 1000.0


def wait_sim_time(gcs: GcsClient, t: float) -> None:
    """Return once the vehicle reports a simulated time of at least ``t``."""
    end = time.monotonic() + WALL_TIMEOUT
    while time.monotonic() < end:
        m = gcs.recv("GLOBAL_POSITION_INT", 1.0)
        if m is not None and m.time_boot_ms / 1000.0 >= t:
            return
    raise AssertionError(f"simulated time {t} s not reached in {WALL_TIMEOUT} s of wall time")


def test_heartbeat_says_fixed_wing_ardupilot(sim_factory: SimFactory) -> None:
    rs = sim_factory()
    with rs.client() as gcs:
        hb = gcs.connect()
        assert hb.type == M.MAV_TYPE_FIXED_WING
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == PlaneMode.MANUAL
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert gcs.target_system == 1
        # The default streams a GCS expects all arrive.
        wanted = {
            "GLOBAL_POSITION_INT",
            "ATTITUDE",
            "VFR_HUD",
            "SYS_STATUS",
            "BATTERY_STATUS",
            "GPS_RAW_INT",
            "MISSION_CURRENT",
            "SYSTEM_TIME",
            "NAV_CONTROLLER_OUTPUT",
        }
        seen: set[str] = set()
        end = time.monotonic() + WALL_TIMEOUT
        while not wanted <= seen and time.monotonic() < end:
            m = gcs.recv(sorted(wanted), 1.0)
            if m is not None:
                seen.add(m.get_type())
        assert wanted <= seen
        assert gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == 0
        home = gcs.recv("HOME_POSITION", 3.0)
        assert home is not None
        assert abs(home.latitude - round(-35.363261e7)) <= 1
        # AUTOPILOT_VERSION answers (MAVSDK's Info plugin asks for it), with the flight
        # information bit under whichever name the installed pymavlink gives it.
        assert gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        version = gcs.recv("AUTOPILOT_VERSION", 3.0)
        assert version is not None
        assert version.capabilities & 65536
        assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_five_waypoint_mission_flown_in_order(sim_factory: SimFactory) -> None:
    rs = sim_factory(speedup=25.0, frame=FRAME)
    wps = [
        (0.0, 0.0),
        (0.0, 700.0),
        (700.0, 1100.0),
        (1400.0, 700.0),
        (1400.0, 0.0),
        (700.0, -400.0),
    ]
    with rs.client() as gcs:
        gcs.connect()
        assert (
            gcs.command_long(
                M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000
            )
            == 0
        )
        items = [waypoint(s, *FRAME.to_global(e, n), 100.0) for s, (e, n) in enumerate(wps)]
        assert gcs.upload_mission(items) == M.MAV_MISSION_ACCEPTED
        assert gcs.arm() == M.MAV_RESULT_ACCEPTED
        assert gcs.set_mode(PlaneMode.AUTO) == M.MAV_RESULT_ACCEPTED
        reached: list[int] = []
        # (simulated time, east, north) of every position sample, and for each item reached
        # the index in ``track`` of the first sample after the MISSION_ITEM_REACHED.
        track: list[tuple[float, float, float]] = []
        speeds: list[float] = []
        reach_at: list[int] = []
        end = time.monotonic() + WALL_TIMEOUT
        # One sample after the last reach brackets it too.
        while (len(reached) < 5 or len(track) <= reach_at[-1]) and time.monotonic() < end:
            m = gcs.recv(["MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT", "VFR_HUD"], 1.0)
            if m is None:
                continue
            if m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
                reach_at.append(len(track))
            elif m.get_type() == "VFR_HUD":
                speeds.append(m.airspeed)
            else:
                track.append((m.time_boot_ms / 1000.0, *local(FRAME, m)))
        assert reached == [1, 2, 3, 4, 5]
        # Reached on entering WP_RADIUS (50 m). The reach lies between the last sample before
        # the MISSION_ITEM_REACHED and the first after it (one socket, sent in simulated-time
        # order), so the sample before is within 50 m plus what the plane (20 m/s) flew in the
        # gap between the two samples that actually arrived: 0.1 s at 10 Hz, more if some were
        # lost on a loaded machine.
        for (e, n), k in zip(wps[1:], reach_at, strict=True):
            assert 0 < k < len(track)
            (t0, e0, n0), (t1, _, _) = track[k - 1], track[k]
            assert math.hypot(e0 - e, n0 - n) < 50.0 + 20.0 * (t1 - t0) + 0.5
        assert speeds and all(abs(s - 20.0) < 0.01 for s in speeds[5:])
        # Mission complete: ArduPlane changes to RTL.
        hb = gcs.recv("HEARTBEAT", 5.0, lambda m: m.custom_mode == PlaneMode.RTL)
        assert hb is not None


def test_guided_goto_loiters_at_the_commanded_radius(sim_factory: SimFactory) -> None:
    rs = sim_factory(speedup=25.0, frame=FRAME, airborne=PlaneMode.GUIDED)
    with rs.client() as gcs:
        gcs.connect()
        lat, lon = FRAME.to_global(1500.0, 800.0)
        item = waypoint(0, lat, lon, 120.0)
        item.current = 2
        item.target_system, item.target_component = gcs.target_system, 1
        gcs.mav.send(item)
        ack = gcs.recv("MISSION_ACK", 3.0)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
        wait_sim_time(gcs, sim_now(gcs) + 150.0)  # fly there (1.7 km at 20 m/s)
        radii = [math.hypot(e - 1500.0, n - 800.0) for _, e, n in positions(gcs, 60.0)]
        assert radii and abs(sum(radii) / len(radii) - 100.0) < 5.0  # WP_LOITER_RAD
        # DO_REPOSITION with its own loiter radius, as COMMAND_INT.
        lat_e7, lon_e7 = FRAME.to_global_e7(-500.0, 1200.0)
        result = gcs.command_int(
            M.MAV_CMD_DO_REPOSITION,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            [-1, 0, 180.0, 0],
            lat_e7,
            lon_e7,
            100.0,
        )
        assert result == M.MAV_RESULT_ACCEPTED
        wait_sim_time(gcs, sim_now(gcs) + 170.0)
        radii = [math.hypot(e + 500.0, n - 1200.0) for _, e, n in positions(gcs, 60.0)]
        assert radii and max(abs(r - 180.0) for r in radii) < 5.0


def test_guided_item_refused_outside_guided(sim_factory: SimFactory) -> None:
    rs = sim_factory(airborne=PlaneMode.LOITER)
    with rs.client() as gcs:
        gcs.connect()
        item = waypoint(0, *FRAME.to_global(100.0, 100.0), 100.0)
        item.current = 2
        item.target_system, item.target_component = gcs.target_system, 1
        gcs.mav.send(item)
        ack = gcs.recv("MISSION_ACK", 3.0)
        assert ack is not None and ack.type == M.MAV_MISSION_ERROR


def test_download_equals_upload_and_item0_is_home(sim_factory: SimFactory) -> None:
    rs = sim_factory(frame=FRAME)
    with rs.client() as gcs:
        gcs.connect()
        items = [waypoint(0, 0.0, 0.0, 0.0)]
        items += [waypoint(s, *FRAME.to_global(100.0 * s, 50.0 * s), 80.0 + s) for s in range(1, 6)]
        items.append(
            waypoint(
                6,
                *FRAME.to_global(0, 0),
                100.0,
                command=M.MAV_CMD_NAV_LOITER_TIME,
                params=(30, 0, -120, 0),
            )
        )
        assert gcs.upload_mission(items) == M.MAV_MISSION_ACCEPTED
        got = gcs.download_mission()
        assert len(got) == len(items)
        home_lat, home_lon = FRAME.to_global_e7(0.0, 0.0)
        assert (got[0].x, got[0].y) == (home_lat, home_lon)  # ArduPilot: item 0 is home
        for a, b in zip(items[1:], got[1:], strict=True):
            assert (a.seq, a.command, a.frame, a.x, a.y, a.z, a.param1, a.param3) == (
                b.seq,
                b.command,
                b.frame,
                b.x,
                b.y,
                b.z,
                b.param1,
                b.param3,
            )


def test_dropped_item_is_rerequested(sim_factory: SimFactory) -> None:
    rs = sim_factory(frame=FRAME)
    with rs.client() as gcs:
        gcs.connect()
        items = [waypoint(s, *FRAME.to_global(100.0 * s, 0.0), 100.0) for s in range(6)]
        requests: list[int] = []
        orig_recv = gcs.recv

        def spy(*args: object, **kwargs: object) -> object:
            m = orig_recv(*args, **kwargs)  # type: ignore[arg-type]
            if m is not None and m.get_type() == "MISSION_REQUEST_INT":
                requests.append(m.seq)
            return m

        gcs.recv = spy  # type: ignore[method-assign]
        assert gcs.upload_mission(items, drop=lambda seq: seq == 3) == M.MAV_MISSION_ACCEPTED
        # Asked again after the timeout. A slow answer may be asked for again too, so the
        # order is checked without repeats.
        assert requests.count(3) >= 2
        assert list(dict.fromkeys(requests)) == [0, 1, 2, 3, 4, 5]


def test_parameters_list_read_set(sim_factory: SimFactory) -> None:
    rs = sim_factory(count=2)
    with rs.client(1) as gcs:
        gcs.connect()
        gcs.mav.param_request_list_send(gcs.target_system, 1)
        names = {}
        end = time.monotonic() + WALL_TIMEOUT
        total = None
        while (total is None or len(names) < total) and time.monotonic() < end:
            m = gcs.recv("PARAM_VALUE", 1.0)
            if m is not None:
                names[m.param_id] = m.param_value
                total = m.param_count
        assert {
            "SYSID_THISMAV",
            "WP_LOITER_RAD",
            "WP_RADIUS",
            "AIRSPEED_CRUISE",
            "BATT_CAPACITY",
            "SIM_SPEEDUP",
        } <= set(names)
        assert names["SYSID_THISMAV"] == 2
        gcs.mav.param_set_send(
            gcs.target_system, 1, b"WP_LOITER_RAD", -150.0, M.MAV_PARAM_TYPE_INT16
        )
        m = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "WP_LOITER_RAD")
        assert m is not None and m.param_value == -150.0
        gcs.mav.param_set_send(
            gcs.target_system, 1, b"ROLL_LIMIT_DEG", 120.0, M.MAV_PARAM_TYPE_REAL32
        )
        m = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "ROLL_LIMIT_DEG")
        assert m is not None and m.param_value == 60.0  # out of range: value kept
        gcs.mav.param_request_read_send(gcs.target_system, 1, b"WP_RADIUS", -1)
        m = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "WP_RADIUS")
        assert m is not None and m.param_value == 50.0


def test_commands_are_acknowledged(sim_factory: SimFactory) -> None:
    rs = sim_factory(airborne=PlaneMode.LOITER)
    with rs.client() as gcs:
        gcs.connect()
        assert gcs.command_long(42424) == M.MAV_RESULT_UNSUPPORTED
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_FAILED
        assert gcs.set_mode(PlaneMode.RTL) == M.MAV_RESULT_ACCEPTED
        assert gcs.recv("HEARTBEAT", 3.0, lambda m: m.custom_mode == PlaneMode.RTL) is not None
        assert gcs.set_mode(99) == M.MAV_RESULT_DENIED
        # SET_MODE message: ArduPilot acknowledges it with the message id as command.
        gcs.mav.set_mode_send(
            gcs.target_system, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.CIRCLE
        )
        ack = gcs.recv("COMMAND_ACK", 3.0, lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == 0


def test_empty_battery_silences_the_vehicle(sim_factory: SimFactory) -> None:
    rs = sim_factory(
        speedup=20.0,
        airborne=PlaneMode.LOITER,
        initial_battery=(0.5, 0.5),
        battery=BatteryParams(idle_rate=0.05, speed_rate=0.0, bank_rate=0.0),
    )
    with rs.client() as gcs:
        gcs.connect()
        # 0.5 % at 0.05 %/s: dead at 10 s; telemetry stops with it.
        end = time.monotonic() + WALL_TIMEOUT
        while not rs.sim.vehicles[0].dead and time.monotonic() < end:
            gcs.recv("HEARTBEAT", 0.5)
        assert rs.sim.vehicles[0].dead
        gcs.send_heartbeat()
        time.sleep(0.3)
        gcs.drain()
        assert gcs.recv("HEARTBEAT", 1.5) is None


def test_failure_time_silences_one_vehicle_only(sim_factory: SimFactory) -> None:
    rs = sim_factory(count=2, speedup=20.0, airborne=PlaneMode.LOITER, fail_times={1: 4.0})
    with rs.client(0) as a, rs.client(1) as b:
        a.connect()
        b.connect()
        end = time.monotonic() + WALL_TIMEOUT
        while not rs.sim.vehicles[0].dead and time.monotonic() < end:
            a.recv("HEARTBEAT", 0.5)
        assert rs.sim.vehicles[0].dead  # dies at 4 s
        for c in (a, b):
            c.send_heartbeat()
        time.sleep(0.3)
        for c in (a, b):
            c.drain()
        assert a.recv("HEARTBEAT", 1.5) is None
        assert b.recv("HEARTBEAT", 10.0) is not None
        assert not rs.sim.vehicles[1].dead


def test_signing_rejects_a_wrong_key(sim_factory: SimFactory) -> None:
    key = signing_key("correct horse battery staple")
    assert key is not None
    rs = sim_factory(signing_key=key)
    with rs.client(signing_key=key) as good:
        hb = good.connect()
        assert hb.get_signed()
        assert good.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == 0
    wrong = signing_key("wrong key")
    with rs.client(signing_key=wrong) as bad:
        bad.target_system = 1
        bad.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert bad.recv("COMMAND_ACK", 1.5) is None
    assert rs.sim.endpoints[0].counters["bad_signature"] >= 1
    assert not rs.sim.vehicles[0].armed


def test_garbage_is_counted_and_the_vehicle_keeps_answering(sim_factory: SimFactory) -> None:
    rs = sim_factory()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rng = random.Random(7)
        for _ in range(200):
            blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            sock.sendto(blob, ("127.0.0.1", rs.host.ports[0]))
        # Truncated and corrupted real frames too.
        frame = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(
            M.MAVLink(None, 255, 190)
        )
        sock.sendto(frame[:-3], ("127.0.0.1", rs.host.ports[0]))
        sock.sendto(frame[:-1] + bytes([frame[-1] ^ 0xFF]), ("127.0.0.1", rs.host.ports[0]))
    finally:
        sock.close()
    with rs.client() as gcs:
        gcs.connect()
        assert gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == 0
    assert rs.sim.endpoints[0].counters["bad_frames"] > 0
    assert not rs.sim.vehicles[0].armed  # the corrupted arm command was not obeyed


def _fw_sim_process(count: int, extra: list[str]) -> tuple[subprocess.Popen[str], int]:
    """fw-sim as a real subprocess on a free block of ports (retrying on a clash).

    Ports come from below Linux's ephemeral range so that other sockets of the machine do not
    take them; the process is ready once it logs that it serves its vehicles.
    """
    rng = random.Random()
    for _ in range(20):
        base = rng.randrange(20000, 32000 - 10 * count)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "fw_sim.cli",
                "--count",
                str(count),
                "--base-port",
                str(base),
                "--log-level",
                "INFO",
                *extra,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert proc.stderr is not None
        ready, _, _ = select.select([proc.stderr], [], [], 60.0)
        line = proc.stderr.readline() if ready else ""
        if "vehicle(s)" in line:
            return proc, base
        proc.kill()
        proc.wait()
    raise RuntimeError("no free block of UDP ports found")


def test_fifty_vehicles_in_one_process_all_answer() -> None:
    proc, base = _fw_sim_process(50, ["--airborne", "LOITER", "--duration", "600"])
    try:
        answered = set()
        for k in range(50):
            with GcsClient(f"udpout:127.0.0.1:{base + 10 * k}") as gcs:
                hb = gcs.connect(timeout=15.0)
                assert hb.type == M.MAV_TYPE_FIXED_WING
                gcs.mav.param_request_read_send(gcs.target_system, 1, b"SYSID_THISMAV", -1)
                m = gcs.recv("PARAM_VALUE", 5.0)
                assert m is not None
                answered.add(int(m.param_value))
        assert answered == set(range(1, 51))
        assert proc.poll() is None  # still serving
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_generic_flavour_follows_the_spec(sim_factory: SimFactory) -> None:
    rs = sim_factory(
        flavour=GENERIC,
        frame=FRAME,
        speedup=25.0,
        airframe=AirframeParams(cruise_speed=30.0, max_speed=50.0),
    )
    with rs.client() as gcs:
        hb = gcs.connect()
        assert hb.autopilot == M.MAV_AUTOPILOT_GENERIC
        items = [waypoint(s, *FRAME.to_global(0.0, 600.0 * (s + 1)), 100.0) for s in range(2)]
        assert gcs.upload_mission(items) == M.MAV_MISSION_ACCEPTED
        got = gcs.download_mission()
        assert [(g.x, g.y) for g in got] == [(i.x, i.y) for i in items]  # item 0 is not home
        assert gcs.arm() == 0 and gcs.set_mode(PlaneMode.AUTO) == 0
        reached = gcs.recv("MISSION_ITEM_REACHED", 10.0)
        assert reached is not None and reached.seq == 0  # item 0 is flown
        # No COMMAND_ACK for the SET_MODE message in the spec.
        gcs.mav.set_mode_send(
            gcs.target_system, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.LOITER
        )
        assert gcs.recv("COMMAND_ACK", 1.0) is None


@pytest.mark.parametrize("mission_type", [M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY])
def test_fence_and_rally_are_stored_apart(sim_factory: SimFactory, mission_type: int) -> None:
    rs = sim_factory(frame=FRAME)
    with rs.client() as gcs:
        gcs.connect()
        cmd = (
            M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
            if mission_type == M.MAV_MISSION_TYPE_FENCE
            else M.MAV_CMD_NAV_RALLY_POINT
        )
        items = [waypoint(0, *FRAME.to_global(0, 0), 100.0, command=cmd, params=(500, 0, 0, 0))]
        items[0].mission_type = mission_type
        assert gcs.upload_mission(items, mission_type=mission_type) == M.MAV_MISSION_ACCEPTED
        assert len(gcs.download_mission(mission_type)) == 1
        assert len(gcs.download_mission(M.MAV_MISSION_TYPE_MISSION)) <= 1  # home only
