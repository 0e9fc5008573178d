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
from fw_sim.autopilot.vehicle import FORCE_DISARM_MAGIC, Target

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
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1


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
        """params 5-7 as a place (COMMAND_INT: degE7; COMMAND_LONG: degrees); None if unset."""
        x, y, z = self.params[4], self.params[5], self.params[6]
        if (x == 0 and y == 0) or math.isnan(x) or math.isnan(y):
            return None
        v = ep.vehicle
        if not self.is_int:
            x, y = round(x * 1e7), round(y * 1e7)
        if math.isnan(z):
            target = v.place(int(x), int(y), 0.0, self.frame)
            return Target(target.east, target.north, float(v.fleet.alt_target[v.i]))
        return v.place(int(x), int(y), z, self.frame)


Handler = Callable[["VehicleEndpoint", CommandIn, float], int]


def _arm_disarm(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    v = ep.vehicle
    if c.params[0] == 1:
        return ACCEPTED if v.arm(now) else FAILED
    if c.params[0] == 0:
        force = int(c.params[1]) == FORCE_DISARM_MAGIC
        return ACCEPTED if v.disarm(now, force=force) else FAILED
    return DENIED


def _do_set_mode(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    if not int(c.params[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return DENIED
    return ACCEPTED if ep.vehicle.set_mode(int(c.params[1]), now) else DENIED


def _do_reposition(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    if not c.is_int and not ep.flavour.reposition_as_command_long:
        return UNSUPPORTED
    v = ep.vehicle
    target = c.location(ep)
    if target is None:
        return DENIED
    flags = 0 if math.isnan(c.params[1]) else int(c.params[1])
    if v.mode != PlaneMode.GUIDED:
        if not flags & MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return FAILED
        if not v.set_mode(PlaneMode.GUIDED, now):
            return FAILED
    radius = c.params[2]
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
    return ACCEPTED if ep.vehicle.change_speed(speed) else DENIED


def _do_set_mission_current(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    seq = int(c.params[0])
    ok = ep.vehicle.set_current(seq)
    if ok:
        ep.queue_now(ep.build("MISSION_CURRENT", now))
    return ACCEPTED if ok else DENIED


def _mission_start(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    v = ep.vehicle
    if not v.armed:
        return DENIED
    first = int(c.params[0])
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
    alt_amsl = c.params[6] if c.frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else None
    v.set_home(Target(target.east, target.north, 0.0), alt_amsl=alt_amsl)
    return ACCEPTED


def _flight_termination(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    if c.params[0] < 0.5:
        return ACCEPTED
    # The ack must leave before the vehicle falls silent.
    ep.kill_after_flush = "flight termination"
    return ACCEPTED


def _set_message_interval(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    msg_id = int(c.params[0])
    us = c.params[1]
    interval: float | None
    if us == 0:
        interval = None
    elif us < 0:
        interval = 0.0
    else:
        interval = us / 1e6
    return ACCEPTED if ep.schedule.set_interval(msg_id, interval, now) else DENIED


def _get_message_interval(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    msg_id = int(c.params[0])
    interval = ep.schedule.interval_of(msg_id)
    ep.queue_now(
        M.MAVLink_message_interval_message(msg_id, round(interval * 1e6) if interval else -1)
    )
    return ACCEPTED


def _request_message(ep: VehicleEndpoint, c: CommandIn, now: float) -> int:
    msg = ep.build_by_id(int(c.params[0]), now)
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
