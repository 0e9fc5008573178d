"""ArduPlane's flight modes as they appear in HEARTBEAT.custom_mode (ArduPlane mode numbers)."""

from __future__ import annotations

from enum import IntEnum


class PlaneMode(IntEnum):
    MANUAL = 0
    CIRCLE = 1
    STABILIZE = 2
    TRAINING = 3
    ACRO = 4
    FBWA = 5
    FBWB = 6
    CRUISE = 7
    AUTOTUNE = 8
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    AVOID_ADSB = 14
    GUIDED = 15
    INITIALISING = 16


# Modes with no pilot input and no navigation target: the model flies wings level.
WINGS_LEVEL_MODES = frozenset(
    {
        PlaneMode.MANUAL,
        PlaneMode.STABILIZE,
        PlaneMode.TRAINING,
        PlaneMode.ACRO,
        PlaneMode.FBWA,
        PlaneMode.FBWB,
        PlaneMode.CRUISE,
        PlaneMode.AUTOTUNE,
    }
)
SUPPORTED_MODES = WINGS_LEVEL_MODES | {
    PlaneMode.CIRCLE,
    PlaneMode.AUTO,
    PlaneMode.RTL,
    PlaneMode.LOITER,
    PlaneMode.TAKEOFF,
    PlaneMode.GUIDED,
}
# Modes whose HEARTBEAT base_mode carries MAV_MODE_FLAG_AUTO_ENABLED / GUIDED_ENABLED.
AUTO_MODES = frozenset(
    {PlaneMode.AUTO, PlaneMode.RTL, PlaneMode.LOITER, PlaneMode.TAKEOFF, PlaneMode.CIRCLE}
)
GUIDED_MODES = frozenset({PlaneMode.GUIDED, PlaneMode.AUTO, PlaneMode.RTL, PlaneMode.LOITER})


def parse_mode(text: str) -> PlaneMode:
    """A mode from its name (case-insensitive) or number; ValueError naming the choices."""
    key = text.strip().upper()
    if key.isdigit():
        try:
            return PlaneMode(int(key))
        except ValueError:
            pass
    elif key in PlaneMode.__members__:
        return PlaneMode[key]
    names = ", ".join(m.name for m in sorted(SUPPORTED_MODES))
    raise ValueError(f"unknown flight mode {text!r} (one of {names})")
