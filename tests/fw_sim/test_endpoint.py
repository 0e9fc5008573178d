"""The sans-IO vehicle endpoint under a manual clock: no sockets, exact timings."""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.simulation import SimConfig, Simulation

GCS = ("gcs", 1)


def gcs_codec() -> Any:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    return mav


def parse(data: list[tuple[bytes, object]]) -> list[Any]:
    p = gcs_codec()
    out: list[Any] = []
    for blob, _ in data:
        out.extend(p.parse_buffer(blob) or [])
    return out


def test_heartbeat_once_a_second_and_default_rates() -> None:
    sim = Simulation(SimConfig())
    ep = sim.endpoints[0]
    ep.add_peer(GCS, static=True)
    got: list[Any] = []
    t = 0.0
    while t <= 10.0 + 1e-9:
        sim.advance_to(t)
        got.extend(parse(ep.datagrams_to_send(sim.time)))
        t += 0.05
    kinds = [m.get_type() for m in got]
    assert kinds.count("HEARTBEAT") == 11  # t = 0, 1, ..., 10
    assert kinds.count("GLOBAL_POSITION_INT") == 41  # 4 Hz
    assert kinds.count("SYS_STATUS") == 11


def test_set_message_interval_changes_the_rate_and_zero_restores_it() -> None:
    sim = Simulation(SimConfig())
    ep = sim.endpoints[0]
    ep.add_peer(GCS, static=True)
    mav = gcs_codec()
    cmd = M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 50_000, 0, 0, 0, 0, 0
    )
    ep.receive_datagram(cmd.pack(mav), GCS, 0.0)
    assert ep.schedule.interval_of(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.05)
    stop = M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_VFR_HUD, -1, 0, 0, 0, 0, 0
    )
    ep.receive_datagram(stop.pack(mav), GCS, 0.0)
    assert ep.schedule.interval_of(M.MAVLINK_MSG_ID_VFR_HUD) == 0.0
    restore = M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0
    )
    ep.receive_datagram(restore.pack(mav), GCS, 0.0)
    assert ep.schedule.interval_of(M.MAVLINK_MSG_ID_ATTITUDE) == 0.25
    acks = [m for m in parse(ep.datagrams_to_send(0.0)) if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [0, 0, 0]


def test_request_data_stream_sets_a_group() -> None:
    sim = Simulation(SimConfig())
    ep = sim.endpoints[0]
    mav = gcs_codec()
    msg = M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_EXTENDED_STATUS, 10, 1)
    ep.receive_datagram(msg.pack(mav), GCS, 0.0)
    assert ep.schedule.interval_of(M.MAVLINK_MSG_ID_SYS_STATUS) == pytest.approx(0.1)
    assert ep.schedule.interval_of(M.MAVLINK_MSG_ID_GPS_RAW_INT) == pytest.approx(0.1)
    off = M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)
    ep.receive_datagram(off.pack(mav), GCS, 0.0)
    # Every streamed message is off; HOME_POSITION belongs to no stream group.
    assert set(ep.schedule.intervals) == {M.MAVLINK_MSG_ID_HOME_POSITION}


def test_no_peer_means_no_telemetry_is_built() -> None:
    sim = Simulation(SimConfig())
    ep = sim.endpoints[0]
    sim.advance_to(5.0)
    assert ep.datagrams_to_send(sim.time) == []
    assert ep.counters["messages_out"] == 0


def test_messages_for_another_system_are_ignored() -> None:
    sim = Simulation(SimConfig(airborne=PlaneMode.LOITER))
    ep = sim.endpoints[0]
    mav = gcs_codec()
    cmd = M.MAVLink_command_long_message(
        7, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, PlaneMode.RTL, 0, 0, 0, 0, 0
    )
    ep.receive_datagram(cmd.pack(mav), GCS, 0.0)
    assert sim.vehicles[0].mode == PlaneMode.LOITER
    assert not any(m.get_type() == "COMMAND_ACK" for m in parse(ep.datagrams_to_send(0.0)))


def test_flight_termination_acks_then_falls_silent() -> None:
    sim = Simulation(SimConfig(airborne=PlaneMode.LOITER))
    ep = sim.endpoints[0]
    ep.add_peer(GCS)
    mav = gcs_codec()
    cmd = M.MAVLink_command_long_message(1, 1, 185, 0, 1, 0, 0, 0, 0, 0, 0)
    ep.receive_datagram(cmd.pack(mav), GCS, 0.0)
    out = parse(ep.datagrams_to_send(0.0))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [0]
    assert sim.vehicles[0].dead
    sim.advance_to(5.0)
    assert ep.datagrams_to_send(5.0) == []
    assert ep.get_timer() is None


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=400), max_size=8))
def test_random_bytes_never_break_the_endpoint(blobs: list[bytes]) -> None:
    sim = Simulation(SimConfig(airborne=PlaneMode.GUIDED))
    ep = sim.endpoints[0]
    ep.add_peer(GCS)
    for blob in blobs:
        # Random bytes behind a valid MAVLink 2 start marker reach deeper into the parser.
        ep.receive_datagram(blob, GCS, 0.0)
        ep.receive_datagram(b"\xfd" + blob, GCS, 0.0)
    sim.advance_to(1.0)
    # Still alive and still answering a well-formed request.
    mav = gcs_codec()
    req = M.MAVLink_param_request_read_message(1, 1, b"SYSID_THISMAV", -1)
    ep.receive_datagram(req.pack(mav), ("other", 2), 1.0)
    out = parse([(d, p) for d, p in ep.datagrams_to_send(1.0) if p == ("other", 2)])
    assert any(m.get_type() == "PARAM_VALUE" and m.param_id == "SYSID_THISMAV" for m in out)
    assert not sim.vehicles[0].dead
