"""What a simulated autopilot tells the outside world about, drained by the MAVLink endpoint."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Severity(IntEnum):
    """MAV_SEVERITY values."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True, slots=True)
class ItemReached:
    seq: int


@dataclass(frozen=True, slots=True)
class CurrentChanged:
    seq: int


@dataclass(frozen=True, slots=True)
class ModeChanged:
    mode: int


@dataclass(frozen=True, slots=True)
class HomeChanged:
    pass


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class Died:
    reason: str


Event = ItemReached | CurrentChanged | ModeChanged | HomeChanged | StatusText | Died
