"""COMMAND_LONG / COMMAND_INT handling: one handler per MAV_CMD, each returning a MAV_RESULT.

Every command addressed to the vehicle gets exactly one COMMAND_ACK; a command with no handler
is answered MAV_RESULT_UNSUPPORTED. Handlers may queue extra messages (a requested message, a
MESSAGE_INTERVAL) through the endpoint they are given.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.autopilot.mission import Cmd
from fw_sim.autopilot.modes import PlaneMode
from fw_sim.autopilot.vehicle import ABSOLUTE_FRAMES, FORCE_DISARM_MAGIC, Target
from fw_sim.mavlink.guard import (
    INT32_MAX,
    INT32_MIN,
    MSG_ID_MAX,
    UINT16_MAX,
    as_int,
    degrees_to_e7,
    valid_alt,
    valid_lat_lon_e7,
)

if TYPE_CHECKING:
    from fw_sim.mavlink.endpoint import VehicleEndpoint

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED
DENIED: int = M.MAV_RESULT_DENIED
FAILED: int = M.MAV_RESULT_FAILED
UNSUPPORTED: int = M.MAV_RESULT_UNSUPPORTED

MAV_CMD_MISSION_START = 300
MAV_CMD_DO_FLIGHTTERMINATION = 185
MAV_CMD_DO_SET_STANDARD_MODE = 262
MAV_CMD_DO_CHANGE_ALTITUDE = 186
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1
# The frames ArduPilot's mavlink_coordinate_frame_to_location_alt_frame knows; a command in any
# other frame is DENIED. Terrain frames are taken as above home (there is no terrain here).
POSITION_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
LOITER_RADIUS_MAX = 65535.0  # ArduPilot keeps a loiter radius in 16 bits
MIN_INTERVAL_US = 1000  # ArduPilot: "don't squash sending message at rate > 1kHz"


@dataclass(frozen=True, slots=True)
class CommandIn:
    """A command from COMMAND_LONG or COMMAND_INT, with positions already in local metres."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    is_int: bool
    frame: int
    peer: Any
    source: tuple[int, int]

    def location(self, ep: VehicleEndpoint) -> Target | None:
        """params 5-7 as a place (COMMAND_INT: degE7; COMMAND_LONG: degrees); None if unset or
        unusable (ArduPilot's ``location_from_command_t``: a valid latitude and longitude, a
        known frame, an altitude a Location holds). A NaN altitude keeps the current one."""
        x, y, z = self.params[4], self.params[5], self.params[6]
        if (x == 0 and y == 0) or self.frame not in POSITION_FRAMES:
            return None
        if self.is_int:
            lat: int | None = as_int(x, INT32_MIN, INT32_MAX)
            lon: int | None = as_int(y, INT32_MIN, INT32_MAX)
        else:
            lat, lon = degrees_to_e7(x), degrees_to_e7(y)
        if lat is None or lon is None or not valid_lat_lon_e7(lat, lon):
            return None
        v = ep.vehicle
        if math.isnan(z):
            target = v.place(lat, lon, 0.0, self.frame)
            return Target(target.east, target.north, float(v.fleet.alt_target[v.i]))
        if not valid_alt(z):
            return None
        target = v.place(lat, lon, z, self.frame)
        return target if valid_alt(target.alt) else None


Handler = Callable[["VehicleEndpoint", CommandIn, float], int]


def _arm_disarm(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    v = ep.vehicle
    if c.params[0] == 1:
        return ACCEPTED if v.arm(now) else FAILED
    if c.params[0] == 0:
        force = as_int(c.params[1], INT32_MIN, INT32_MAX) == FORCE_DISARM_MAGIC
        return ACCEPTED if v.disarm(now, force=force) else FAILED
    return DENIED


def _do_set_mode(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    base = as_int(c.params[0], 0, 255)
    mode = as_int(c.params[1], 0, 2**32 - 1)
    if base is None or mode is None or not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return DENIED
    return ACCEPTED if ep.vehicle.set_mode(mode, now) else DENIED


def _do_reposition(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    if not c.is_int and not ep.flavour.reposition_as_command_long:
        return UNSUPPORTED
    v = ep.vehicle
    target = c.location(ep)
    if target is None:
        return DENIED
    flags = 0 if math.isnan(c.params[1]) else as_int(c.params[1], INT32_MIN, INT32_MAX)
    radius = c.params[2]
    # ArduPlane ignores a NaN radius; one no Location can hold is refused before anything moves.
    radius_ok = math.isnan(radius) or -LOITER_RADIUS_MAX <= radius <= LOITER_RADIUS_MAX
    if flags is None or not radius_ok:
        return DENIED
    if v.mode != PlaneMode.GUIDED:
        if not flags & MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return FAILED
        if not v.set_mode(PlaneMode.GUIDED, now):
            return FAILED
    # ArduPlane: a positive param3 is the loiter radius; param4 0 = clockwise, anything else
    # counter-clockwise (GCS_MAVLINK_Plane::handle_command_int_do_reposition).
    if radius > 0:
        clockwise = c.params[3] == 0 or math.isnan(c.params[3])
        ok = v.guided_goto(target, now, radius=radius, clockwise=clockwise)
    else:
        ok = v.guided_goto(target, now)
    return ACCEPTED if ok else FAILED


def _do_change_speed(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    speed = c.params[1]
    if speed <= 0:
        # -1 / 0 mean "no change" in the spec.
        return ACCEPTED
    # change_speed refuses NaN and infinity with everything else outside the airframe's range.
    return ACCEPTED if ep.vehicle.change_speed(speed) else DENIED


def _do_change_altitude(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    # ArduPlane's handle_command_int_DO_CHANGE_ALTITUDE: param1 the altitude, param2 its frame;
    # accepted in any mode, it moves the altitude of the current target.
    alt = c.params[0]
    frame = as_int(c.params[1], 0, 255)
    if frame is None or frame not in POSITION_FRAMES or not valid_alt(alt):
        return DENIED
    v = ep.vehicle
    rel = alt - v.home_alt_amsl if frame in ABSOLUTE_FRAMES else alt
    if not valid_alt(rel):
        return DENIED
    v.change_altitude(rel)
    return ACCEPTED


def _nav_takeoff(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    # ArduPlane answers NAV_TAKEOFF only on a quadplane; a fixed-wing's nearest behaviour is its
    # TAKEOFF mode, which climbs to TKOFF_ALT. The command's param7 (metres above home, as
    # MAVSDK's takeoff() sends it to ArduPilot) is the altitude, NaN or <= 0 the default.
    v = ep.vehicle
    alt = c.params[6]
    if not math.isnan(alt) and not valid_alt(alt):
        return DENIED
    if not v.armed:
        return FAILED
    return ACCEPTED if v.takeoff(alt if alt > 0 else None, now) else FAILED


def _do_set_mission_current(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    seq = as_int(c.params[0], 0, UINT16_MAX)
    if seq is None:
        return DENIED
    ok = ep.vehicle.set_current(seq)
    if ok:
        ep.queue_now(ep.build("MISSION_CURRENT", now))
    return ACCEPTED if ok else DENIED


def _mission_start(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    v = ep.vehicle
    first = as_int(c.params[0], 0, UINT16_MAX)
    if first is None:
        return DENIED
    if not v.armed:
        return DENIED
    if first > 0 and not v.set_current(first):
        return DENIED
    return ACCEPTED if v.set_mode(PlaneMode.AUTO, now) else FAILED


def _rtl(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    return ACCEPTED if ep.vehicle.set_mode(PlaneMode.RTL, now) else FAILED


def _loiter_unlim(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    return ACCEPTED if ep.vehicle.set_mode(PlaneMode.LOITER, now) else FAILED


def _set_home(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    v = ep.vehicle
    if c.params[0] == 1:
        v.set_home(None)
        return ACCEPTED
    target = c.location(ep)
    if target is None:
        return DENIED
    z = c.params[6]
    absolute = c.frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) and not math.isnan(z)
    v.set_home(Target(target.east, target.north, 0.0), alt_amsl=z if absolute else None)
    return ACCEPTED


def _flight_termination(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    # ArduPilot terminates on param1 > 0.5; NaN compares false, so it terminates nothing.
    if not c.params[0] >= 0.5:
        return ACCEPTED
    # The ack must leave before the vehicle falls silent.
    ep.kill_after_flush = "flight termination"
    return ACCEPTED


def _set_message_interval(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    msg_id = as_int(c.params[0], 0, MSG_ID_MAX)
    # ArduPilot casts param2 to int32: an interval that does not fit is no interval.
    us = as_int(c.params[1], INT32_MIN, INT32_MAX)
    if msg_id is None or us is None:
        return DENIED
    interval: float | None
    if us == 0:
        interval = None
    elif us < 0:
        interval = 0.0
    else:
        interval = max(us, MIN_INTERVAL_US) / 1e6
    return ACCEPTED if ep.schedule.set_interval(msg_id, interval, now) else DENIED


def _get_message_interval(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    # MESSAGE_INTERVAL carries the id in 16 bits and the interval in int32 microseconds.
    msg_id = as_int(c.params[0], 0, UINT16_MAX)
    if msg_id is None:
        return DENIED
    interval = ep.schedule.interval_of(msg_id)
    us = min(round(interval * 1e6), INT32_MAX) if interval else -1
    ep.queue_now(M.MAVLink_message_interval_message(msg_id, us))
    return ACCEPTED


def _request_message(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    msg_id = as_int(c.params[0], 0, MSG_ID_MAX)
    if msg_id is None:
        return DENIED
    msg = ep.build_by_id(msg_id, now)
    if msg is None:
        return UNSUPPORTED
    ep.queue_now(msg)
    return ACCEPTED


def _request_capabilities(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    ep.queue_now(ep.build_by_id(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now))
    return ACCEPTED


def _get_home(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    ep.queue_now(ep.build("HOME_POSITION", now))
    return ACCEPTED


HANDLERS: dict[int, Handler] = {
    Cmd.COMPONENT_ARM_DISARM: _arm_disarm,
    Cmd.DO_SET_MODE: _do_set_mode,
    Cmd.DO_REPOSITION: _do_reposition,
    Cmd.DO_CHANGE_SPEED: _do_change_speed,
    MAV_CMD_DO_CHANGE_ALTITUDE: _do_change_altitude,
    Cmd.NAV_TAKEOFF: _nav_takeoff,
    Cmd.DO_SET_MISSION_CURRENT: _do_set_mission_current,
    Cmd.DO_SET_HOME: _set_home,
    Cmd.NAV_RETURN_TO_LAUNCH: _rtl,
    Cmd.NAV_LOITER_UNLIM: _loiter_unlim,
    MAV_CMD_MISSION_START: _mission_start,
    MAV_CMD_DO_FLIGHTTERMINATION: _flight_termination,
    Cmd.SET_MESSAGE_INTERVAL: _set_message_interval,
    Cmd.GET_MESSAGE_INTERVAL: _get_message_interval,
    Cmd.REQUEST_MESSAGE: _request_message,
    Cmd.REQUEST_AUTOPILOT_CAPABILITIES: _request_capabilities,
    Cmd.GET_HOME_POSITION: _get_home,
}


def handle_command(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    handler = HANDLERS.get(c.command)
    if handler is None:
        return UNSUPPORTED
    return handler(ep, c, now)
