"""The SITL telemetry monitor against real fw_sim vehicles over loopback UDP, and hostile input."""

from __future__ import annotations

import itertools
import logging
import math
import socket
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.clock import ScaledClock
from fw_sim.geo import GeoFrame
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import UdpHost
from gcs.sitl.telemetry import TelemetryMonitor

FRAME = GeoFrame(-35.363261, 149.165230, 584.0)
T0 = 1_700_000_000.0  # Unix time of simulated time 0 in these runs
WALL_GUARD_S = 60.0  # only a guard against a hang, never a measurement


@dataclass
class Sitl:
    sim: Simulation
    host: UdpHost
    clock: ScaledClock
    thread: threading.Thread

    def stop(self) -> None:
        """Stop the vehicles; everything they sent is in the monitor's socket afterwards."""
        self.host.stop()
        self.thread.join(timeout=10)
        assert not self.thread.is_alive()


@contextmanager
def sitl(monitor: TelemetryMonitor, count: int, speedup: float = 20.0) -> Iterator[Sitl]:
    """fw_sim vehicles in a thread, pushing to the monitor as fw-sim --gcs would."""
    config = SimConfig(count=count, airborne=PlaneMode.GUIDED, speedup=speedup)
    sim = Simulation(config, unix_time_at_start=T0)
    clock = ScaledClock(speedup)
    # port_step=0: every vehicle binds its own ephemeral port.
    host = UdpHost(sim, clock, base_port=0, port_step=0, gcs=[monitor.address])
    thread = threading.Thread(target=host.run, daemon=True)
    thread.start()
    try:
        yield Sitl(sim, host, clock, thread)
    finally:
        host.stop()
        thread.join(timeout=10)
        host.close()


def pump(monitor: TelemetryMonitor, clock: ScaledClock, done: Callable[[], bool]) -> None:
    """Poll with the simulated clock as ``now`` until ``done()``; fails after a wall guard."""
    deadline = time.monotonic() + WALL_GUARD_S
    while not done():
        assert time.monotonic() < deadline, "condition not reached"
        monitor.wait(0.05)
        monitor.poll(clock.now())


def fixes(monitor: TelemetryMonitor, sysid: int) -> int:
    tr = monitor.truth(sysid)
    return 0 if tr is None else tr.fixes


def read_tlog(path: Path) -> list[Any]:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    log.close()
    return out


def vehicle_codec(sysid: int) -> Any:
    return M.MAVLink(None, srcSystem=sysid, srcComponent=1)


def frame(msg: Any, sysid: int = 1) -> bytes:
    return bytes(msg.pack(vehicle_codec(sysid)))


def heartbeat(sysid: int = 1) -> bytes:
    return frame(
        M.MAVLink_heartbeat_message(
            M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
        ),
        sysid,
    )


def global_position(east: float, north: float, sysid: int = 1, *, alt: float = 120.0) -> bytes:
    lat, lon = FRAME.to_global_e7(east, north)
    amsl_mm = int((FRAME.origin_alt + alt) * 1000)
    msg = M.MAVLink_global_position_int_message(
        1000, lat, lon, amsl_mm, int(alt * 1000), 300, -400, 0, 9000
    )
    return frame(msg, sysid)


# --- against real fw_sim vehicles -----------------------------------------------------------------


def test_truth_matches_the_simulator_and_each_tlog_holds_its_vehicle(tmp_path: Path) -> None:
    with (
        TelemetryMonitor(FRAME, [1, 2], tlog_dir=tmp_path, unix_time_at_start=T0) as monitor,
        sitl(monitor, 2) as run,
    ):
        # A static --gcs peer gets the streams without asking for them.
        pump(monitor, run.clock, lambda: min(fixes(monitor, 1), fixes(monitor, 2)) >= 12)
        run.stop()
        end = run.clock.now()
        monitor.poll(end)
        sim = run.sim
        ages: dict[int, float] = {}
        for i, sysid in enumerate((1, 2)):
            tr = monitor.truth(sysid)
            assert tr is not None and tr.time_boot_s is not None and tr.fix_s is not None
            # Carry the last fix forward to the sim's time. How old it may be is checked
            # below against the fix intervals the tlog sampled: a host behind its clock on
            # a loaded machine skips slots, so no fixed bound holds.
            age = sim.time - tr.time_boot_s
            assert age >= 0.0
            ages[sysid] = age
            east = tr.position[0] + tr.velocity[0] * age
            north = tr.position[1] + tr.velocity[1] * age
            # Straight-line carry: off by at most half the turn acceleration (60 deg bank)
            # times age squared, plus the 1e-7 deg fix resolution.
            turn = 0.5 * 9.81 * math.tan(math.radians(60.0)) * age**2
            assert math.hypot(east - sim.fleet.east[i], north - sim.fleet.north[i]) < 1.0 + turn
            assert math.hypot(*tr.velocity) == pytest.approx(sim.fleet.speed[i], abs=0.05)
            assert tr.alt_m == pytest.approx(sim.fleet.alt[i], abs=0.01)
            assert tr.battery_pct == pytest.approx(sim.fleet.battery[i], abs=1.0)
            assert tr.heard_s >= tr.fix_s
            assert monitor.vehicle_address(sysid) == ("127.0.0.1", run.host.ports[i])
        assert np.allclose(
            monitor.positions([2, 1]),
            [monitor.truth(2).position, monitor.truth(1).position],  # type: ignore[union-attr]
        )
        assert monitor.counters["bad_frames"] == 0
        assert monitor.counters["unknown_sysid"] == 0
        truths = {s: monitor.truth(s) for s in (1, 2)}
    total = 0
    for sysid in (1, 2):
        msgs = read_tlog(tmp_path / f"uav{sysid:03d}.tlog")
        total += len(msgs)
        assert {m.get_srcSystem() for m in msgs} == {sysid}
        kinds = [m.get_type() for m in msgs]
        assert "BAD_DATA" not in kinds
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "SYS_STATUS", "ATTITUDE"} <= set(kinds)
        stamps = [m._timestamp for m in msgs]
        assert stamps == sorted(stamps)
        assert stamps[0] >= T0 and stamps[-1] <= T0 + end + 1e-3
        gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
        tr = truths[sysid]
        assert tr is not None
        assert len(gpi) == tr.fixes
        assert FRAME.to_local_e7(gpi[-1].lat, gpi[-1].lon) == pytest.approx(tr.position)
        # The last fix is no older than the longest gap between two fixes the run had
        # (one 4 Hz period when the host kept up), plus a physics step.
        boots = [m.time_boot_ms / 1000.0 for m in gpi]
        longest = max(b - a for a, b in itertools.pairwise(boots))
        assert ages[sysid] <= longest + 0.05 + 1e-9
    assert total == monitor.counters["frames"]


def test_set_param_sim_fail_time_silences_the_vehicle() -> None:
    with TelemetryMonitor(FRAME, [1, 2]) as monitor, sitl(monitor, 2) as run:
        # Nothing polled yet: no address to send to.
        assert monitor.set_param(2, "SIM_FAIL_TIME", 0.05) is False
        assert monitor.set_param(9, "SIM_FAIL_TIME", 0.05) is False  # not a vehicle of the run
        assert monitor.counters["send_no_address"] == 2
        pump(monitor, run.clock, lambda: min(fixes(monitor, 1), fixes(monitor, 2)) >= 1)
        # A fail time already past kills the vehicle at its next step.
        assert monitor.set_param(2, "SIM_FAIL_TIME", 0.05) is True
        pump(monitor, run.clock, lambda: monitor.param_value(2, "SIM_FAIL_TIME") is not None)
        assert monitor.param_value(2, "SIM_FAIL_TIME") == pytest.approx(0.05)
        dead = monitor.truth(2)
        assert dead is not None
        # Vehicle 1 goes on talking for three more simulated seconds; vehicle 2 never again.
        pump(monitor, run.clock, lambda: monitor.truth(1).heard_s > dead.heard_s + 3.0)  # type: ignore[union-attr]
        after = monitor.truth(2)
        assert after is not None
        assert after.heard_s == dead.heard_s
        assert after.fixes == dead.fixes
        assert run.sim.vehicles[1].dead and not run.sim.vehicles[0].dead


def test_request_streams_sets_group_and_per_message_rates(tmp_path: Path) -> None:
    with (
        TelemetryMonitor(FRAME, [1, 2], tlog_dir=tmp_path, unix_time_at_start=T0) as monitor,
        sitl(monitor, 2) as run,
    ):
        pump(monitor, run.clock, lambda: min(fixes(monitor, 1), fixes(monitor, 2)) >= 1)
        with pytest.raises(ValueError, match="whole Hz"):
            monitor.request_streams(1, 2.5)
        with pytest.raises(ValueError):
            monitor.request_streams(1, -1.0)
        assert monitor.request_streams(1, 10)  # REQUEST_DATA_STREAM, all groups
        assert monitor.request_streams(2, 0.5, message_ids=[M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT])
        asked = run.clock.now()
        # Measure from the first fix a second after the requests took effect.
        pump(monitor, run.clock, lambda: monitor.truth(2).time_boot_s > asked + 1.0)  # type: ignore[union-attr,operator]
        start = {s: monitor.truth(s) for s in (1, 2)}

        def measured_for(seconds: float) -> bool:
            for s in (1, 2):
                now, then = monitor.truth(s), start[s]
                assert now is not None and then is not None
                assert now.time_boot_s is not None and then.time_boot_s is not None
                if now.time_boot_s < then.time_boot_s + seconds:
                    return False
            return True

        pump(monitor, run.clock, lambda: measured_for(8.0))
        assert monitor.counters["stream_requests"] == 2
        since = {s: start[s].time_boot_s for s in (1, 2)}  # type: ignore[union-attr]
    # The rate in effect, from the fixes the tlogs sampled: the median interval between two
    # fixes is the stream's period. A host behind its clock on a loaded machine skips a slot
    # now and then (a longer interval) or catches one up (a shorter one), which moves a
    # count-based rate but not the median.
    periods: list[tuple[float, list[float]]] = []
    for s in (1, 2):
        boots = [
            m.time_boot_ms / 1000.0
            for m in read_tlog(tmp_path / f"uav{s:03d}.tlog")
            if m.get_type() == "GLOBAL_POSITION_INT" and m.time_boot_ms / 1000.0 >= since[s]
        ]
        assert len(boots) >= 3, boots
        gaps = [round(b - a, 3) for a, b in itertools.pairwise(boots)]
        periods.append((statistics.median(gaps), gaps))
    assert periods[0][0] == pytest.approx(0.1, abs=0.011), periods[0]  # 10 Hz, not 4 Hz
    assert periods[1][0] == pytest.approx(2.0, abs=0.051), periods[1]  # 0.5 Hz


# --- hostile and hand-made input ------------------------------------------------------------------


@pytest.fixture
def fake_vehicle() -> Iterator[socket.socket]:
    """A UDP socket standing in for a vehicle: it can send anything and hears the replies."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    try:
        yield sock
    finally:
        sock.close()


def deliver(monitor: TelemetryMonitor, sock: socket.socket, datagrams: list[bytes]) -> None:
    for d in datagrams:
        sock.sendto(d, monitor.address)
    target = monitor.counters["datagrams"] + len(datagrams)
    deadline = time.monotonic() + WALL_GUARD_S
    t = 0.0
    while monitor.counters["datagrams"] < target:
        assert time.monotonic() < deadline, "datagrams lost on loopback"
        monitor.wait(0.05)
        t += 1.0
        monitor.poll(t)


def test_garbage_is_counted_and_dropped_and_good_frames_survive(
    tmp_path: Path, fake_vehicle: socket.socket, caplog: pytest.LogCaptureFixture
) -> None:
    hb = heartbeat(1)
    bad_crc = hb[:-1] + bytes([hb[-1] ^ 0xFF])
    unknown_id = bytearray(hb)
    unknown_id[7:10] = (60000).to_bytes(3, "little")  # no such message: its CRC is unknowable
    datagrams = [
        b"",
        b"hello, this is not MAVLink",
        hb[:-3],  # truncated
        bad_crc,
        global_position(100.0, 200.0) + b"\xfd\x09\x00",  # a good frame, then a cut-off one
        heartbeat(77),  # not a vehicle of this run
        heartbeat(77),
        bytes(unknown_id),
        hb,  # the parse recovered after every one of the above
    ]
    with (
        caplog.at_level(logging.WARNING, logger="gcs.sitl.telemetry"),
        TelemetryMonitor(FRAME, [1, 2], tlog_dir=tmp_path) as monitor,
    ):
        deliver(monitor, fake_vehicle, datagrams)
        c = monitor.counters
        assert c["frames"] == 4  # GPI and HEARTBEAT of 1, two HEARTBEATs of 77
        assert c["bad_frames"] >= 4  # text, truncated, bad CRC, cut-off tail
        assert c["unknown_sysid"] == 2
        assert c["unknown_messages"] == 1
        tr = monitor.truth(1)
        assert tr is not None and tr.fixes == 1
        assert tr.position == pytest.approx((100.0, 200.0), abs=0.02)
        assert monitor.truth(2) is None
        assert monitor.truth(77) is None
    warnings = [r for r in caplog.records if "77" in r.getMessage()]
    assert len(warnings) == 1
    msgs = read_tlog(tmp_path / "uav001.tlog")
    assert [m.get_type() for m in msgs] == ["GLOBAL_POSITION_INT", "HEARTBEAT"]
    assert (tmp_path / "uav002.tlog").stat().st_size == 0


def test_sends_mavlink2_to_the_address_the_vehicle_spoke_from(fake_vehicle: socket.socket) -> None:
    with TelemetryMonitor(FRAME, [1]) as monitor:
        deliver(monitor, fake_vehicle, [heartbeat(1)])
        assert monitor.vehicle_address(1) == fake_vehicle.getsockname()
        parser = M.MAVLink(None)

        def reply() -> Any:
            data, addr = fake_vehicle.recvfrom(65535)
            assert addr == monitor.address
            assert data[0] == 0xFD  # MAVLink 2 from the very first frame
            (msg,) = parser.parse_buffer(data)
            assert (msg.get_srcSystem(), msg.get_srcComponent()) == (255, 190)
            return msg

        assert monitor.set_param(1, "SIM_FAIL_TIME", 5.0)
        ps = reply()
        assert ps.get_type() == "PARAM_SET"
        assert (ps.target_system, ps.target_component, ps.param_id) == (1, 1, "SIM_FAIL_TIME")
        assert ps.param_value == 5.0
        assert monitor.request_streams(1, 4)
        rds = reply()
        assert rds.get_type() == "REQUEST_DATA_STREAM"
        assert (rds.req_stream_id, rds.req_message_rate, rds.start_stop) == (
            M.MAV_DATA_STREAM_ALL,
            4,
            1,
        )
        assert monitor.request_streams(1, 0.5, message_ids=[M.MAVLINK_MSG_ID_ATTITUDE])
        cmd = reply()
        assert cmd.command == M.MAV_CMD_SET_MESSAGE_INTERVAL
        assert (cmd.param1, cmd.param2) == (M.MAVLINK_MSG_ID_ATTITUDE, 2_000_000)
        with pytest.raises(ValueError):
            monitor.set_param(1, "A_NAME_LONGER_THAN_16", 1.0)


def test_truth_fields_positions_and_close() -> None:
    monitor = TelemetryMonitor(FRAME, [1, 2, 3])
    try:
        peer = ("127.0.0.1", 5)
        assert monitor.receive_datagram(global_position(30.0, -40.0, 1, alt=150.0), peer, 2.0) == 1
        monitor.receive_datagram(heartbeat(2), peer, 3.0)
        sys_status = M.MAVLink_sys_status_message(0, 0, 0, 0, 11000, 0, -1, 0, 0, 0, 0, 0, 0)
        monitor.receive_datagram(frame(sys_status, 1), peer, 4.0)
        assert monitor.truth(1).battery_pct is None  # type: ignore[union-attr]  # -1: unknown
        sys_status.battery_remaining = 57
        monitor.receive_datagram(frame(sys_status, 1), peer, 4.5)
        other = M.MAVLink_battery_status_message(1, 0, 0, 0, [0] * 10, 0, 0, 0, 10)
        monitor.receive_datagram(frame(other, 1), peer, 5.0)  # battery 1: not the primary
        no_fix = M.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0)
        monitor.receive_datagram(frame(no_fix, 1), peer, 6.0)
        tr = monitor.truth(1)
        assert tr is not None
        assert tr.position == pytest.approx((30.0, -40.0), abs=0.02)
        assert tr.velocity == pytest.approx((-4.0, 3.0))  # vy east -400 cm/s, vx north 300
        assert tr.alt_m == pytest.approx(150.0)
        assert tr.battery_pct == 57.0
        assert (tr.heard_s, tr.fix_s, tr.time_boot_s, tr.fixes) == (6.0, 2.0, 1.0, 1)
        assert monitor.counters["no_position"] == 1
        heard_only = monitor.truth(2)
        assert heard_only is not None and heard_only.fixes == 0
        assert math.isnan(heard_only.position[0]) and heard_only.heard_s == 3.0
        assert monitor.truth(3) is None
        pos = monitor.positions([1, 2, 3, 42])
        assert pos.shape == (4, 2)
        assert pos[0] == pytest.approx((30.0, -40.0), abs=0.02)
        assert np.isnan(pos[1:]).all()
    finally:
        monitor.close()
    monitor.close()  # idempotent
    assert monitor.closed
    with pytest.raises(ValueError):
        monitor.poll(7.0)
    with TelemetryMonitor(FRAME, [1]) as m:
        assert m.address[0] == "127.0.0.1"  # loopback only unless told otherwise
    assert m.closed


def test_rejects_bad_sysids() -> None:
    with pytest.raises(ValueError):
        TelemetryMonitor(FRAME, [1, 1])
    with pytest.raises(ValueError):
        TelemetryMonitor(FRAME, [0])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.binary(max_size=80),
            st.sampled_from([heartbeat(1), heartbeat(2), global_position(5.0, 6.0, 2)]),
        ),
        min_size=1,
        max_size=6,
    ),
    st.integers(0, 3),
)
def test_any_datagram_mix_never_crashes_and_tlogs_hold_whole_frames(
    tmp_path_factory: pytest.TempPathFactory, parts: list[bytes], cut: int
) -> None:
    tmp = tmp_path_factory.mktemp("fuzz")
    data = b"".join(parts)
    with TelemetryMonitor(FRAME, [1, 2], tlog_dir=tmp, unix_time_at_start=T0) as monitor:
        peer = ("127.0.0.1", 9)
        monitor.receive_datagram(data, peer, 1.0)
        monitor.receive_datagram(data[: len(data) - cut], peer, 2.0)
        monitor.receive_datagram(heartbeat(1), peer, 3.0)
        assert monitor.truth(1) is not None
        frames = monitor.counters["frames"] - monitor.counters["unknown_sysid"]
    got = 0
    for sysid in (1, 2):
        path = tmp / f"uav{sysid:03d}.tlog"
        if path.stat().st_size == 0:
            continue
        msgs = read_tlog(path)
        got += len(msgs)
        assert {m.get_srcSystem() for m in msgs} == {sysid}
        assert all(m.get_type() != "BAD_DATA" for m in msgs)
    assert got == frames
