"""Telemetry: which messages a vehicle streams, how often, and how each is built.

Rates are per message id, as SET_MESSAGE_INTERVAL sets them; REQUEST_DATA_STREAM sets a whole
ArduPilot stream group at once. Deadlines are absolute simulated times, so the schedule is the
same whatever the adapter's timing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.autopilot.modes import AUTO_MODES, GUIDED_MODES, WINGS_LEVEL_MODES, PlaneMode
from fw_sim.autopilot.vehicle import SimVehicle

M = mavlink2
ID = {
    "HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
    "SYSTEM_TIME": M.MAVLINK_MSG_ID_SYSTEM_TIME,
    "GPS_RAW_INT": M.MAVLINK_MSG_ID_GPS_RAW_INT,
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "GLOBAL_POSITION_INT": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "MISSION_CURRENT": M.MAVLINK_MSG_ID_MISSION_CURRENT,
    "NAV_CONTROLLER_OUTPUT": M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
    "VFR_HUD": M.MAVLINK_MSG_ID_VFR_HUD,
    "BATTERY_STATUS": M.MAVLINK_MSG_ID_BATTERY_STATUS,
    "HOME_POSITION": M.MAVLINK_MSG_ID_HOME_POSITION,
    "AUTOPILOT_VERSION": M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
}

# Default rates in Hz when nobody asked for anything (HEARTBEAT is separate: always 1 Hz).
DEFAULT_RATES: dict[int, float] = {
    ID["SYS_STATUS"]: 1.0,
    ID["SYSTEM_TIME"]: 1.0,
    ID["GPS_RAW_INT"]: 1.0,
    ID["GLOBAL_POSITION_INT"]: 4.0,
    ID["ATTITUDE"]: 4.0,
    ID["VFR_HUD"]: 4.0,
    ID["MISSION_CURRENT"]: 1.0,
    ID["NAV_CONTROLLER_OUTPUT"]: 1.0,
    ID["BATTERY_STATUS"]: 1.0,
    ID["HOME_POSITION"]: 0.1,
    ID["EXTENDED_SYS_STATE"]: 1.0,
}

# ArduPilot's stream groups (GCS_Mavlink.cpp's STREAM_* lists), restricted to what we send.
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        ID["SYS_STATUS"],
        ID["MISSION_CURRENT"],
        ID["GPS_RAW_INT"],
        ID["NAV_CONTROLLER_OUTPUT"],
        ID["EXTENDED_SYS_STATE"],
    ),
    M.MAV_DATA_STREAM_POSITION: (ID["GLOBAL_POSITION_INT"],),
    M.MAV_DATA_STREAM_EXTRA1: (ID["ATTITUDE"],),
    M.MAV_DATA_STREAM_EXTRA2: (ID["VFR_HUD"],),
    M.MAV_DATA_STREAM_EXTRA3: (ID["SYSTEM_TIME"], ID["BATTERY_STATUS"]),
}
STREAM_GROUPS[M.MAV_DATA_STREAM_ALL] = tuple(
    sorted({m for group in STREAM_GROUPS.values() for m in group})
)

Builder = Callable[[SimVehicle, float], Any]

DUE_EPSILON = 1e-6
"""Seconds: a deadline this little after ``now`` is due at ``now``. Simulated time is a whole
number of physics steps times ``dt`` and deadlines are multiples of an interval, so the two
disagree in the last bits (12 * 0.05 = 0.6000000000000001); without the slack a 5 Hz stream
stepped at exactly 0.2 s would now and then slip a message to the next step."""


def _boot_ms(v: SimVehicle, now: float) -> int:
    # The 1e-6 ms keeps 803 * 0.02 s (16.059999999999999) from truncating to 16059 ms.
    return int((now - v.boot_time) * 1000 + 1e-6) & 0xFFFFFFFF


def _usec(now: float) -> int:
    return int(now * 1e6 + 1e-3)


SENSORS: int = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
    | M.MAV_SYS_STATUS_AHRS
)


def build_sys_status(v: SimVehicle, now: float) -> Any:
    # As GCS::update_sensor_status_flags: the fence is healthy unless breached (fences are
    # stored, never enforced, so never breached; MAVProxy says "fence breach" at connect when
    # the health bit is missing), and the pre-arm check is present, enabled (ARMING_CHECK is
    # on by default) and healthy when armed or when the checks pass (MAVSDK's is_armable),
    # which for a live simulated vehicle they always do.
    present = SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
    enabled = SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
    health = SENSORS | M.MAV_SYS_STATUS_GEOFENCE
    if not v.dead:
        health |= M.MAV_SYS_STATUS_PREARM_CHECK
    fleet = v.fleet
    i = v.i
    voltage, current = battery_electrics(v)
    return M.MAVLink_sys_status_message(
        present,
        enabled,
        health,
        100,
        _clamp(int(voltage * 1000), 0, 0xFFFF),
        _clamp(int(current * 100), -1, 0x7FFF),
        _clamp(round(fleet.battery[i]), -1, 100),
        0,
        0,
        0,
        0,
        0,
        0,
    )


def _clamp(value: int, low: int, high: int) -> int:
    """A value inside its wire field: a parameter may legitimately ask for more (a 10^6 mAh
    BATT_CAPACITY makes the current overflow int16 centiamps)."""
    return low if value < low else high if value > high else value


def battery_electrics(v: SimVehicle) -> tuple[float, float]:
    """Pack voltage (V) and current (A) implied by the charge and the drain rate."""
    bp = v.fleet.battery_params
    pct = float(v.fleet.battery[v.i])
    voltage = bp.voltage_empty + (bp.voltage_full - bp.voltage_empty) * pct / 100.0
    # drain %/s of capacity (mAh) -> A: pct/100 * mAh/1000 * 3600 per second.
    current = float(v.fleet.drain[v.i]) / 100.0 * v.params["BATT_CAPACITY"] / 1000.0 * 3600.0
    return voltage, current


def build_battery_status(v: SimVehicle, now: float) -> Any:
    voltage, current = battery_electrics(v)
    cells = [_clamp(int(voltage * 1000), 0, 0xFFFE)] + [65535] * 9
    pct = float(v.fleet.battery[v.i])
    consumed = _clamp(int(v.params["BATT_CAPACITY"] * (100.0 - pct) / 100.0), -1, 2**31 - 1)
    return M.MAVLink_battery_status_message(
        0,
        M.MAV_BATTERY_FUNCTION_ALL,
        M.MAV_BATTERY_TYPE_LIPO,
        32767,
        cells,
        _clamp(int(current * 100), -1, 0x7FFF),
        consumed,
        -1,
        _clamp(round(pct), -1, 100),
    )


def build_system_time(v: SimVehicle, now: float) -> Any:
    # No wall clock in the core: the Unix time is the run's start plus simulated time, and
    # stays 0 ("unknown") when the adapter gave no start.
    unix_us = int((v.unix_time_at_boot + now) * 1e6) if v.unix_time_at_boot else 0
    return M.MAVLink_system_time_message(unix_us, _boot_ms(v, now))


def build_gps_raw_int(v: SimVehicle, now: float) -> Any:
    fleet = v.fleet
    i = v.i
    lat, lon = v.frame.to_global_e7(float(fleet.east[i]), float(fleet.north[i]))
    alt_mm = int((v.home_alt_amsl + float(fleet.alt[i])) * 1000)
    cog = int(math.degrees(float(fleet.heading[i])) * 100) % 36000
    return M.MAVLink_gps_raw_int_message(
        _usec(now),
        M.GPS_FIX_TYPE_3D_FIX,
        lat,
        lon,
        alt_mm,
        80,
        120,
        int(float(fleet.speed[i]) * 100),
        cog,
        16,
    )


def build_attitude(v: SimVehicle, now: float) -> Any:
    fleet = v.fleet
    i = v.i
    yaw = float(fleet.heading[i])
    if yaw > math.pi:
        yaw -= 2 * math.pi
    return M.MAVLink_attitude_message(
        _boot_ms(v, now), float(fleet.bank[i]), 0.0, yaw, 0.0, 0.0, float(fleet.yaw_rate[i])
    )


def build_global_position_int(v: SimVehicle, now: float) -> Any:
    fleet = v.fleet
    i = v.i
    lat, lon = v.frame.to_global_e7(float(fleet.east[i]), float(fleet.north[i]))
    ve, vn = fleet.velocity(i)
    alt = float(fleet.alt[i])
    hdg = int(math.degrees(float(fleet.heading[i])) * 100) % 36000
    return M.MAVLink_global_position_int_message(
        _boot_ms(v, now),
        lat,
        lon,
        int((v.home_alt_amsl + alt) * 1000),
        int(alt * 1000),
        int(vn * 100),
        int(ve * 100),
        int(-float(fleet.climb[i]) * 100),
        hdg,
    )


def build_vfr_hud(v: SimVehicle, now: float) -> Any:
    fleet = v.fleet
    i = v.i
    speed = float(fleet.speed[i])
    throttle = 60 if v.flying else 0
    return M.MAVLink_vfr_hud_message(
        speed,
        speed,
        int(math.degrees(float(fleet.heading[i]))) % 360,
        throttle,
        v.home_alt_amsl + float(fleet.alt[i]),
        float(fleet.climb[i]),
    )


def build_nav_controller_output(v: SimVehicle, now: float) -> Any:
    fleet = v.fleet
    i = v.i
    bearing = math.degrees(math.atan2(fleet.be[i] - fleet.east[i], fleet.bn[i] - fleet.north[i]))
    active = v.mode not in WINGS_LEVEL_MODES and v.flying
    return M.MAVLink_nav_controller_output_message(
        math.degrees(float(fleet.bank[i])),
        0.0,
        round(bearing) if active else 0,
        round(bearing) if active else 0,
        min(int(fleet.dist_to_target[i]), 65535) if active else 0,
        float(fleet.alt_target[i] - fleet.alt[i]),
        0.0,
        float(fleet.xtrack_error[i]),
    )


def build_mission_current(v: SimVehicle, now: float) -> Any:
    items = v.mission_items()
    if not items:
        state = M.MISSION_STATE_NO_MISSION
    elif v.mode == PlaneMode.AUTO:
        state = M.MISSION_STATE_ACTIVE
    elif v.mission_complete or v.current_seq() >= len(items):
        state = M.MISSION_STATE_COMPLETE
    else:
        state = M.MISSION_STATE_NOT_STARTED if v.current_seq() <= 1 else M.MISSION_STATE_PAUSED
    # The spec's total leaves out a home item 0, and is UINT16_MAX with no mission at all.
    total = len(items) - 1 if v.item0_is_home else len(items)
    if total <= 0:
        total = 0xFFFF
    return M.MAVLink_mission_current_message(
        _clamp(v.current_seq(), 0, 0xFFFF), total, state, 1 if v.mode == PlaneMode.AUTO else 0
    )


def build_extended_sys_state(v: SimVehicle, now: float) -> Any:
    # GCS_MAVLINK_Plane: no quadplane, so the VTOL state is undefined; landed is IN_AIR while
    # flying, else ON_GROUND.
    landed = M.MAV_LANDED_STATE_IN_AIR if v.flying else M.MAV_LANDED_STATE_ON_GROUND
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)


def build_home_position(v: SimVehicle, now: float) -> Any:
    lat, lon = v.frame.to_global_e7(v.home.east, v.home.north)
    return M.MAVLink_home_position_message(
        lat,
        lon,
        int(v.home_alt_amsl * 1000),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        _usec(now),
    )


def base_mode(v: SimVehicle) -> int:
    flags: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if v.armed:
        flags |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if v.mode in AUTO_MODES:
        flags |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode in GUIDED_MODES:
        flags |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode == PlaneMode.MANUAL:
        flags |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    elif v.mode in WINGS_LEVEL_MODES:
        flags |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    return flags


def build_heartbeat(v: SimVehicle, now: float, autopilot: int) -> Any:
    if v.battery < 10.0:
        state = M.MAV_STATE_CRITICAL
    elif v.armed:
        state = M.MAV_STATE_ACTIVE
    else:
        state = M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_FIXED_WING, autopilot, base_mode(v), int(v.mode), state, 3
    )


BUILDERS: dict[int, Builder] = {
    ID["SYS_STATUS"]: build_sys_status,
    ID["SYSTEM_TIME"]: build_system_time,
    ID["GPS_RAW_INT"]: build_gps_raw_int,
    ID["ATTITUDE"]: build_attitude,
    ID["GLOBAL_POSITION_INT"]: build_global_position_int,
    ID["VFR_HUD"]: build_vfr_hud,
    ID["MISSION_CURRENT"]: build_mission_current,
    ID["NAV_CONTROLLER_OUTPUT"]: build_nav_controller_output,
    ID["BATTERY_STATUS"]: build_battery_status,
    ID["HOME_POSITION"]: build_home_position,
    ID["EXTENDED_SYS_STATE"]: build_extended_sys_state,
}


class StreamSchedule:
    """Per-message intervals and next-send deadlines, all in simulated seconds.

    A stream's deadlines are ``anchor + n * interval`` (the anchor being when its rate was
    set), computed afresh each time rather than summed, so they do not drift however long
    the run: a stream stepped at exactly its interval gives exactly one message per step.
    """

    def __init__(self, rates: dict[int, float] | None = None, start: float = 0.0) -> None:
        self._defaults = dict(DEFAULT_RATES if rates is None else rates)
        self.intervals: dict[int, float] = {
            mid: 1.0 / hz for mid, hz in self._defaults.items() if hz > 0
        }
        self.next_due: dict[int, float] = dict.fromkeys(self.intervals, start)
        self._anchor: dict[int, float] = dict.fromkeys(self.intervals, start)
        self._slot: dict[int, int] = dict.fromkeys(self.intervals, 0)

    def set_interval(self, msg_id: int, interval: float | None, now: float) -> bool:
        """interval None restores the default; <= 0 stops the message. False if unknown."""
        if msg_id not in BUILDERS:
            return False
        if interval is None:
            hz = self._defaults.get(msg_id, 0.0)
            interval = 1.0 / hz if hz > 0 else 0.0
        if interval <= 0:
            self.intervals.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
            self._anchor.pop(msg_id, None)
            self._slot.pop(msg_id, None)
        else:
            self.intervals[msg_id] = interval
            self.next_due[msg_id] = now
            self._anchor[msg_id] = now
            self._slot[msg_id] = 0
        return True

    def interval_of(self, msg_id: int) -> float:
        return self.intervals.get(msg_id, 0.0)

    def set_group_rate(self, stream_id: int, hz: float, now: float) -> bool:
        group = STREAM_GROUPS.get(stream_id)
        if group is None:
            return False
        for mid in group:
            self.set_interval(mid, 1.0 / hz if hz > 0 else 0.0, now)
        return True

    def due(self, now: float) -> list[int]:
        """Message ids due at ``now``; their deadlines move on to the next slot after it."""
        out: list[int] = []
        limit = now + DUE_EPSILON
        for mid, t in self.next_due.items():
            if t <= limit:
                out.append(mid)
                interval = self.intervals[mid]
                anchor = self._anchor[mid]
                slot = self._slot[mid] + 1
                if anchor + slot * interval <= limit:
                    # Skip missed slots instead of bursting after a stall.
                    slot = math.floor((limit - anchor) / interval) + 1
                    while anchor + slot * interval <= limit:
                        slot += 1
                self._slot[mid] = slot
                self.next_due[mid] = anchor + slot * interval
        return out

    def next_deadline(self) -> float | None:
        return min(self.next_due.values()) if self.next_due else None
