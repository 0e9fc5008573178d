"""The vehicle's parameter table: a few real ArduPlane names, each with type, range and unit.

The table is what PARAM_REQUEST_LIST enumerates; a successful set calls the vehicle back so the
value takes effect at once. Order is fixed (insertion order) so that ``param_index`` is stable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import IntEnum


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values used here."""

    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    default: float
    minimum: float
    maximum: float
    ptype: ParamType = ParamType.REAL32
    unit: str = ""
    doc: str = ""

    def coerce(self, value: float) -> float:
        """The value as the vehicle would store it, or ValueError when out of range."""
        if not math.isfinite(value):
            raise ValueError(f"{self.name}: {value} is not a value")
        if self.ptype != ParamType.REAL32:
            value = float(round(value))
        if not self.minimum <= value <= self.maximum:
            raise ValueError(
                f"{self.name}: {value:g} is outside [{self.minimum:g}, {self.maximum:g}]"
            )
        return value


class ParamTable:
    """Named values with specs; ``on_change`` is told of each accepted change."""

    def __init__(
        self, specs: list[ParamSpec], on_change: Callable[[str, float], None] | None = None
    ) -> None:
        if len({s.name for s in specs}) != len(specs):
            raise ValueError("duplicate parameter names")
        for s in specs:
            if len(s.name) > 16:
                raise ValueError(f"parameter name {s.name!r} is longer than 16 characters")
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values = {s.name: s.coerce(s.default) for s in specs}
        self.on_change = on_change

    def __len__(self) -> int:
        return len(self._order)

    def __iter__(self) -> Iterator[str]:
        return iter(self._order)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def index(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def set(self, name: str, value: float) -> float:
        """Store ``value`` (KeyError if unknown, ValueError if out of range); returns it."""
        stored = self._specs[name].coerce(value)
        self._values[name] = stored
        if self.on_change is not None:
            self.on_change(name, stored)
        return stored

    def preset(self, name: str, value: float) -> None:
        """Set at start-up without telling anyone (command-line values)."""
        self._values[name] = self._specs[name].coerce(value)


def plane_param_specs(
    sysid: int,
    cruise_speed: float,
    max_bank_deg: float,
    l1_period: float,
    l1_damping: float,
    capacity_mah: float,
    speedup: float,
    loiter_radius: float,
    wp_radius: float,
) -> list[ParamSpec]:
    """The parameters fw_sim exposes, named as ArduPlane names them."""
    return [
        ParamSpec(
            "SYSID_THISMAV",
            sysid,
            1,
            255,
            ParamType.INT16,
            "",
            "MAVLink system id of this vehicle (applies after a restart)",
        ),
        ParamSpec("SYSID_MYGCS", 255, 1, 255, ParamType.INT16, "", "System id of the GCS"),
        ParamSpec(
            "AIRSPEED_CRUISE", cruise_speed, 5, 100, ParamType.REAL32, "m/s", "Cruise airspeed"
        ),
        ParamSpec("AIRSPEED_MIN", 10, 5, 100, ParamType.INT16, "m/s", "Minimum airspeed"),
        ParamSpec("AIRSPEED_MAX", 50, 5, 100, ParamType.INT16, "m/s", "Maximum airspeed"),
        ParamSpec(
            "ROLL_LIMIT_DEG", max_bank_deg, 1, 89, ParamType.REAL32, "deg", "Bank angle limit"
        ),
        ParamSpec("NAVL1_PERIOD", l1_period, 1, 60, ParamType.REAL32, "s", "L1 control period"),
        ParamSpec(
            "NAVL1_DAMPING", l1_damping, 0.6, 1.0, ParamType.REAL32, "", "L1 control damping ratio"
        ),
        ParamSpec(
            "WP_RADIUS", wp_radius, 1, 32767, ParamType.INT16, "m", "Waypoint acceptance radius"
        ),
        ParamSpec(
            "WP_LOITER_RAD",
            loiter_radius,
            -32767,
            32767,
            ParamType.INT16,
            "m",
            "Loiter radius; negative loiters counter-clockwise",
        ),
        ParamSpec(
            "RTL_RADIUS",
            0,
            -32767,
            32767,
            ParamType.INT16,
            "m",
            "Loiter radius at home after RTL (0: use WP_LOITER_RAD)",
        ),
        ParamSpec(
            "BATT_CAPACITY", capacity_mah, 0, 1e6, ParamType.INT32, "mAh", "Battery capacity"
        ),
        ParamSpec("BATT_MONITOR", 4, 0, 30, ParamType.INT8, "", "Battery monitor type"),
        ParamSpec("INITIAL_MODE", 0, 0, 24, ParamType.INT8, "", "Mode at boot"),
        ParamSpec(
            "SIM_SPEEDUP",
            speedup,
            0.01,
            1000,
            ParamType.REAL32,
            "",
            "Simulation speed-up over real time (the whole process)",
        ),
        ParamSpec(
            "SIM_FAIL_TIME",
            0,
            0,
            1e7,
            ParamType.REAL32,
            "s",
            "Simulated time at which this vehicle dies (0: never)",
        ),
    ]
