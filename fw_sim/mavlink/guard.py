"""Inbound MAVLink is trusted for nothing: range checks, and one log line per kind of bad input.

Every field a handler uses is checked here before it reaches the vehicle: a NaN, an infinity or
a value outside what the wire type, the projection or ArduPilot's ``Location`` can hold is
refused with the answer ArduPilot gives, counted, and reported by ``BadInputLog`` in one line
(never a traceback). The log is rate-limited by count, not by the clock (the cores never read
one): the 1st, 10th, 100th, ... occurrence of each kind is logged with the running total.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from typing import Final

# ArduPilot's Location holds altitude as centimetres in 24 bits: LOCATION_ALT_MAX_M. AP_Mission
# refuses |z| >= this (MAV_MISSION_INVALID_PARAM7) and commands refuse it (MAV_RESULT_DENIED).
ALT_LIMIT_M: Final = 83_000.0
LAT_LIMIT_E7: Final = 900_000_000
LON_LIMIT_E7: Final = 1_800_000_000
INT32_MIN: Final = -(2**31)
INT32_MAX: Final = 2**31 - 1
UINT16_MAX: Final = 0xFFFF
MSG_ID_MAX: Final = (1 << 24) - 1  # MAVLink 2 message ids are 24 bits


def finite(value: float) -> bool:
    """True for a float or int that is neither NaN nor infinite."""
    return math.isfinite(value)


def as_int(value: float, low: int, high: int) -> int | None:
    """``value`` truncated toward zero (a C cast, as ArduPilot does) if finite and in
    [low, high]; None otherwise."""
    if not math.isfinite(value) or not low <= value <= high:
        return None
    return int(value)


def valid_lat_lon_e7(lat_e7: int, lon_e7: int) -> bool:
    """ArduPilot's ``check_latlng``: |lat| <= 90 degrees, |lon| <= 180 degrees (degE7)."""
    return -LAT_LIMIT_E7 <= lat_e7 <= LAT_LIMIT_E7 and -LON_LIMIT_E7 <= lon_e7 <= LON_LIMIT_E7


def degrees_to_e7(value: float) -> int | None:
    """A float latitude or longitude in degrees as degE7; None if not finite or beyond int32."""
    if not math.isfinite(value):
        return None
    scaled = round(value * 1e7)
    return scaled if INT32_MIN <= scaled <= INT32_MAX else None


def valid_alt(z: float) -> bool:
    """An altitude in metres that ArduPilot's Location can hold."""
    return math.isfinite(z) and abs(z) < ALT_LIMIT_M


class BadInputLog:
    """Counts bad inputs by kind and logs each kind at its 1st, 10th, 100th, ... occurrence.

    One instance may be shared by every endpoint of a process, so a flood that hits fifty
    vehicles still logs one line per kind and decade. ``counts`` is the total per kind.
    """

    def __init__(self, logger: logging.Logger | None = None) -> None:
        self.log = logger or logging.getLogger("fw_sim.bad_input")
        self.counts: Counter[str] = Counter()

    def report(self, kind: str, detail: str) -> None:
        n = self.counts[kind] + 1
        self.counts[kind] = n
        if _is_power_of_ten(n):
            self.log.warning("bad input (%s): %s [%d so far]", kind, detail, n)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
        """One line: every kind with its count, most frequent first."""
        if not self.counts:
            return "no bad input"
        parts = [f"{kind} {n}" for kind, n in self.counts.most_common()]
        return f"{self.total} bad inputs: " + ", ".join(parts)


def _is_power_of_ten(n: int) -> bool:
    while n >= 10 and n % 10 == 0:
        n //= 10
    return n == 1
