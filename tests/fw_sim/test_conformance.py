"""Where MAVSDK and MAVProxy expect ArduPlane's behaviour: each point in process and over UDP."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.mission import Cmd
from fw_sim.autopilot.modes import PlaneMode
from fw_sim.gcs_client import waypoint
from fw_sim.geo import GeoFrame
from fw_sim.simulation import SimConfig

from .conftest import SimFactory
from .harness import Harness, of_type

FRAME = GeoFrame(-35.363261, 149.165230, 584.0)
WALL_TIMEOUT = 120.0
DO_CHANGE_ALTITUDE = 186


# --- TIMESYNC ------------------------------------------------------------------------------


def test_timesync_request_is_answered_with_our_time_and_the_echoed_ts1() -> None:
    h = Harness()
    h.advance(2.5)
    h.send(M.MAVLink_timesync_message(0, 123_456_789))
    replies = of_type(h.out(), "TIMESYNC")
    assert [(r.tc1, r.ts1) for r in replies] == [(2_500_000_000, 123_456_789)]
    # A reply (tc1 != 0) is not answered: two ends would otherwise ping-pong.
    h.send(M.MAVLink_timesync_message(5, 1))
    assert not of_type(h.out(), "TIMESYNC")


def test_timesync_over_udp(sim_factory: SimFactory) -> None:
    rs = sim_factory()
    with rs.client() as gcs:
        gcs.connect()
        gcs.mav.timesync_send(0, 987_654_321)
        reply = gcs.recv("TIMESYNC", 10.0)
        assert reply is not None
        assert reply.ts1 == 987_654_321 and reply.tc1 > 0


# --- NAV_TAKEOFF and DO_CHANGE_ALTITUDE ----------------------------------------------------


def test_nav_takeoff_while_armed_climbs_to_param7_in_takeoff_mode() -> None:
    h = Harness()
    assert h.command(Cmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 60) == M.MAV_RESULT_FAILED  # disarmed
    assert h.command(Cmd.COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert h.command(Cmd.NAV_TAKEOFF, 0, 0, 0, 0, math.nan, math.nan, 60) == 0
    assert h.vehicle.mode == PlaneMode.TAKEOFF
    got = h.advance(40.0)
    assert of_type(got, "HEARTBEAT")[-1].custom_mode == PlaneMode.TAKEOFF
    assert float(h.sim.fleet.alt[0]) == pytest.approx(60.0, abs=0.5)
    assert of_type(got, "GLOBAL_POSITION_INT")[-1].relative_alt == pytest.approx(60_000, abs=500)
    # param7 unset: the default take-off altitude (cruise altitude).
    assert h.command(Cmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan) == 0
    assert float(h.sim.fleet.alt_target[0]) == h.sim.fleet.airframe.cruise_altitude


def test_do_change_altitude_moves_the_target_in_any_frame() -> None:
    h = Harness(SimConfig(airborne=PlaneMode.LOITER))
    assert h.command(DO_CHANGE_ALTITUDE, 150, M.MAV_FRAME_GLOBAL_RELATIVE_ALT) == 0
    h.advance(20.0)
    assert float(h.sim.fleet.alt[0]) == pytest.approx(150.0, abs=0.5)
    # Frame 0 is above mean sea level: home is at 584 m.
    assert h.command(DO_CHANGE_ALTITUDE, 584 + 120, M.MAV_FRAME_GLOBAL) == 0
    assert float(h.sim.fleet.alt_target[0]) == pytest.approx(120.0)
    assert h.command(DO_CHANGE_ALTITUDE, 100, M.MAV_FRAME_LOCAL_NED) == M.MAV_RESULT_DENIED
    assert (
        h.command_int(DO_CHANGE_ALTITUDE, 0, [130, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT], 0, 0, 0)
        == 0
    )
    assert float(h.sim.fleet.alt_target[0]) == pytest.approx(130.0)


def test_mavsdk_style_takeoff_over_udp(sim_factory: SimFactory) -> None:
    rs = sim_factory(speedup=25.0)
    with rs.client() as gcs:
        gcs.connect()
        assert gcs.arm() == M.MAV_RESULT_ACCEPTED
        # MAVSDK's Action.takeoff() on ArduPilot: COMMAND_LONG NAV_TAKEOFF, param7 the altitude.
        result = gcs.command_long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 40)
        assert result == M.MAV_RESULT_ACCEPTED
        hb = gcs.recv("HEARTBEAT", 10.0, lambda m: m.custom_mode == PlaneMode.TAKEOFF)
        assert hb is not None
        pos = gcs.recv("GLOBAL_POSITION_INT", WALL_TIMEOUT, lambda m: m.relative_alt > 39_000)
        assert pos is not None
        state = gcs.recv("EXTENDED_SYS_STATE", 10.0)
        assert state is not None and state.landed_state == M.MAV_LANDED_STATE_IN_AIR


# --- SYS_STATUS health, EXTENDED_SYS_STATE -------------------------------------------------


def test_sys_status_reports_fence_and_prearm_health_as_ardupilot() -> None:
    h = Harness()
    status = of_type(h.advance(1.0), "SYS_STATUS")[-1]
    fence, prearm = M.MAV_SYS_STATUS_GEOFENCE, M.MAV_SYS_STATUS_PREARM_CHECK
    # No fence enabled: not present, not enabled, but healthy (MAVProxy: no "fence breach").
    assert not status.onboard_control_sensors_present & fence
    assert not status.onboard_control_sensors_enabled & fence
    assert status.onboard_control_sensors_health & fence
    # Pre-arm checks present, enabled and passing: MAVSDK's is_armable.
    assert status.onboard_control_sensors_present & prearm
    assert status.onboard_control_sensors_enabled & prearm
    assert status.onboard_control_sensors_health & prearm
    h.command(Cmd.COMPONENT_ARM_DISARM, 1)
    status = of_type(h.advance(1.0), "SYS_STATUS")[-1]
    assert status.onboard_control_sensors_health & prearm  # healthy when armed too


def test_extended_sys_state_says_on_ground_then_in_air() -> None:
    h = Harness()
    states = of_type(h.advance(1.5), "EXTENDED_SYS_STATE")
    assert states and all(s.vtol_state == M.MAV_VTOL_STATE_UNDEFINED for s in states)
    assert states[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    h.command(Cmd.COMPONENT_ARM_DISARM, 1)
    assert of_type(h.advance(1.5), "EXTENDED_SYS_STATE")[-1].landed_state == (
        M.MAV_LANDED_STATE_IN_AIR
    )
    assert h.command(Cmd.REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE) == 0


# --- missions ------------------------------------------------------------------------------


def _upload(h: Harness, items: list[Any]) -> None:
    h.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    for item in items:
        h.send(item)
    acks = of_type(h.out(), "MISSION_ACK")
    assert [a.type for a in acks] == [M.MAV_MISSION_ACCEPTED]


def test_home_item_0_is_in_frame_global() -> None:
    h = Harness(SimConfig(frame=FRAME))
    h.send(M.MAVLink_mission_request_int_message(1, 1, 0, 0))
    item = of_type(h.out(), "MISSION_ITEM_INT")[0]
    assert item.frame == M.MAV_FRAME_GLOBAL
    assert (item.x, item.y) == FRAME.to_global_e7(0.0, 0.0)
    assert item.z == pytest.approx(584.0)
    h.send(M.MAVLink_mission_request_message(1, 1, 0, 0))
    legacy = of_type(h.out(), "MISSION_ITEM")[0]
    assert legacy.frame == M.MAV_FRAME_GLOBAL and legacy.x == pytest.approx(-35.363261)


def test_mission_current_holds_the_last_item_after_the_mission() -> None:
    h = Harness(SimConfig(frame=FRAME))
    wps = [(0.0, 0.0), (0.0, 600.0), (600.0, 600.0)]
    items = [waypoint(s, *FRAME.to_global(e, n), 100.0) for s, (e, n) in enumerate(wps)]
    for it in items:
        it.target_system, it.target_component = 1, 1
    _upload(h, items)
    h.command(Cmd.COMPONENT_ARM_DISARM, 1)
    h.command(Cmd.DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.AUTO)
    got = h.advance(120.0)
    assert [m.seq for m in of_type(got, "MISSION_ITEM_REACHED")] == [1, 2]
    assert h.vehicle.mode == PlaneMode.RTL
    current = of_type(got, "MISSION_CURRENT")
    assert max(m.seq for m in current) == 2  # never one past the last item
    assert current[-1].seq == 2 and current[-1].mission_state == M.MISSION_STATE_COMPLETE
    # The download marks the held item current, as ArduPilot does.
    h.send(M.MAVLink_mission_request_int_message(1, 1, 2, 0))
    assert of_type(h.out(), "MISSION_ITEM_INT")[0].current == 1
    # AUTO again after the end completes at once (RTL), as before; a new current restarts it.
    h.command(Cmd.DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.AUTO)
    assert h.vehicle.mode == PlaneMode.RTL
    assert h.command(Cmd.DO_SET_MISSION_CURRENT, 1) == 0
    assert not h.vehicle.mission_complete


# --- acknowledgements addressed to the requester -------------------------------------------


def test_set_mode_ack_is_addressed_to_the_sender() -> None:
    h = Harness(SimConfig(airborne=PlaneMode.LOITER))
    h.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.RTL))
    ack = of_type(h.out(), "COMMAND_ACK")[0]
    assert (ack.command, ack.result) == (M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == (255, 190)
    h.send(M.MAVLink_command_long_message(1, 1, 176, 0, 1, PlaneMode.LOITER, 0, 0, 0, 0, 0))
    ack = of_type(h.out(), "COMMAND_ACK")[0]
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_set_mode_ack_over_udp_names_the_gcs(sim_factory: SimFactory) -> None:
    rs = sim_factory(airborne=PlaneMode.LOITER)
    with rs.client() as gcs:
        gcs.connect()
        gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.CIRCLE)
        ack = gcs.recv("COMMAND_ACK", 10.0, lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
        assert ack is not None
        assert ack.target_system == gcs.mav.srcSystem
        assert ack.target_component == gcs.mav.srcComponent
        # A GCS's connect sees a healthy fence and passing pre-arm checks.
        status = gcs.recv("SYS_STATUS", 10.0)
        assert status is not None
        assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
        assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
        end = time.monotonic() + WALL_TIMEOUT
        items: list[Any] = []
        while not items and time.monotonic() < end:
            gcs.mav.mission_request_int_send(1, 1, 0, 0)
            item = gcs.recv("MISSION_ITEM_INT", 2.0)
            if item is not None:
                items.append(item)
        assert items and items[0].frame == M.MAV_FRAME_GLOBAL
