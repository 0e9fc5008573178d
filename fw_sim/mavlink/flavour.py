"""Per-autopilot conventions on the wire, chosen by name from a registry.

fw_sim announces itself as what it imitates and then behaves like it: as ArduPilot it follows
ArduPilot's documented departures from the MAVLink spec (mission item 0 is home, guided targets
as MISSION_ITEM_INT with current=2, a COMMAND_ACK for SET_MODE); as "generic" it follows the
spec to the letter. docs/fw_sim.md lists every difference.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2


@dataclass(frozen=True, slots=True)
class Flavour:
    name: str
    autopilot: int
    """HEARTBEAT.autopilot (MAV_AUTOPILOT)."""
    item0_is_home: bool
    """Mission item 0 is the home position, and the flight plan starts at item 1."""
    guided_mission_item: bool
    """MISSION_ITEM(_INT) with current=2 is a guided go-to, current=3 an altitude change."""
    ack_set_mode: bool
    """SET_MODE is answered with a COMMAND_ACK whose command is the SET_MODE message id."""
    reposition_as_command_long: bool
    """MAV_CMD_DO_REPOSITION is also accepted in COMMAND_LONG (ArduPilot converts it)."""


ARDUPILOT = Flavour(
    name="ardupilot",
    autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
    item0_is_home=True,
    guided_mission_item=True,
    ack_set_mode=True,
    reposition_as_command_long=True,
)
GENERIC = Flavour(
    name="generic",
    autopilot=mavlink2.MAV_AUTOPILOT_GENERIC,
    item0_is_home=False,
    guided_mission_item=False,
    ack_set_mode=False,
    reposition_as_command_long=False,
)

FLAVOURS: dict[str, Flavour] = {f.name: f for f in (ARDUPILOT, GENERIC)}


def get_flavour(name: str) -> Flavour:
    try:
        return FLAVOURS[name]
    except KeyError:
        raise ValueError(
            f"unknown autopilot flavour {name!r} (one of {', '.join(FLAVOURS)})"
        ) from None
