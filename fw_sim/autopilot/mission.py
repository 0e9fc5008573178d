"""Mission items and the per-type mission store of one simulated autopilot.

A mission item is kept exactly as it travelled on the wire (MISSION_ITEM_INT fields), so that a
download returns what was uploaded bit for bit. The navigator interprets items; the mission
protocol only moves them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum


class MissionType(IntEnum):
    """MAV_MISSION_TYPE values."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class Cmd(IntEnum):
    """The MAV_CMD values this autopilot interprets inside a mission or as a command."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_LOITER_TO_ALT = 31
    DO_SET_MODE = 176
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_REPOSITION = 192
    DO_SET_MISSION_CURRENT = 224
    COMPONENT_ARM_DISARM = 400
    REQUEST_MESSAGE = 512
    SET_MESSAGE_INTERVAL = 511
    GET_MESSAGE_INTERVAL = 510
    REQUEST_AUTOPILOT_CAPABILITIES = 520
    REQUEST_PROTOCOL_VERSION = 519
    GET_HOME_POSITION = 410
    PREFLIGHT_STORAGE = 245
    FENCE_POLYGON_VERTEX_INCLUSION = 5001
    FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    FENCE_CIRCLE_INCLUSION = 5003
    FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


# Commands the navigator knows how to fly or execute when they appear in a flight plan.
MISSION_COMMANDS: frozenset[int] = frozenset(
    {
        Cmd.NAV_WAYPOINT,
        Cmd.NAV_LOITER_UNLIM,
        Cmd.NAV_LOITER_TURNS,
        Cmd.NAV_LOITER_TIME,
        Cmd.NAV_RETURN_TO_LAUNCH,
        Cmd.NAV_TAKEOFF,
        Cmd.NAV_LAND,
        Cmd.DO_JUMP,
        Cmd.DO_CHANGE_SPEED,
        Cmd.DO_SET_HOME,
    }
)
FENCE_COMMANDS: frozenset[int] = frozenset(
    {
        Cmd.FENCE_POLYGON_VERTEX_INCLUSION,
        Cmd.FENCE_POLYGON_VERTEX_EXCLUSION,
        Cmd.FENCE_CIRCLE_INCLUSION,
        Cmd.FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS: frozenset[int] = frozenset({Cmd.NAV_RALLY_POINT})

ACCEPTED_COMMANDS: dict[MissionType, frozenset[int]] = {
    MissionType.MISSION: MISSION_COMMANDS,
    MissionType.FENCE: FENCE_COMMANDS,
    MissionType.RALLY: RALLY_COMMANDS,
}


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One item as carried by MISSION_ITEM_INT (x, y in degE7 for global frames, z in metres)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = int(MissionType.MISSION)

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)


@dataclass(slots=True)
class MissionStore:
    """The stored plans of one vehicle, one list per mission type, plus the current item.

    Stores are replaced whole: an upload builds a new list and swaps it in only when every item
    has arrived and been accepted, so a failed upload leaves the old plan untouched.
    """

    capacity: int = 700
    plans: dict[MissionType, list[MissionItem]] = field(
        default_factory=lambda: {
            t: [] for t in (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)
        }
    )
    # Bumped on every change of a plan, so that observers (the navigator) notice replacement.
    generation: int = 0

    def items(self, mission_type: MissionType) -> list[MissionItem]:
        return self.plans[mission_type]

    def replace(self, mission_type: MissionType, items: list[MissionItem]) -> None:
        self.plans[mission_type] = list(items)
        self.generation += 1

    def clear(self, mission_type: MissionType) -> None:
        types = list(self.plans) if mission_type == MissionType.ALL else [mission_type]
        for t in types:
            self.plans[t] = []
        self.generation += 1
