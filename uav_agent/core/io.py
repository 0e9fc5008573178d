"""The values that cross the agent core's boundary: telemetry in, frames and commands out.

Everything is a frozen value in local east/north metres and SI units; the MAVLink and mesh
adapters translate to and from the wire.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

from uav_agent.mobility.grid import Vec2


class Telemetry(NamedTuple):
    """The UAV's own state as its autopilot reports it.

    A named tuple, not a frozen dataclass like the others: one is built per UAV per
    telemetry instant, and a tuple is built in half the time.
    """

    position: Vec2
    velocity: Vec2
    altitude_m: float
    battery_pct: float


@dataclass(frozen=True, slots=True)
class Frame:
    """A mesh frame to send: ``dest`` None broadcasts to every node in range."""

    data: bytes
    dest: int | None = None


@dataclass(frozen=True, slots=True)
class GoTo:
    """Fly toward ``point``; ``aim`` is the guided target actually commanded (see AgentParams)."""

    point: Vec2
    aim: Vec2
    altitude_m: float


@dataclass(frozen=True, slots=True)
class Loiter:
    """Circle ``centre`` at ``radius_m`` (clockwise seen from above when ``clockwise``)."""

    centre: Vec2
    radius_m: float
    altitude_m: float
    clockwise: bool = True


Command = GoTo | Loiter


@dataclass(frozen=True, slots=True)
class Record:
    """Something worth logging or measuring: ``kind`` and plain JSON-able details."""

    time_s: float
    node_id: int
    kind: str
    details: dict[str, Any]
