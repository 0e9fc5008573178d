"""Compass sectors and the candidate cells BS-CAP picks its next waypoint from.

Sector ``k`` (0..7) is centred on compass bearing ``45 k`` degrees (0 = north, clockwise)
and covers ``[45 k - 22.5, 45 k + 22.5)`` degrees. Sector ``k`` steps one cell along
``SECTOR_OFFSETS[k]``: N, NE, E, SE, S, SW, W, NW.
"""

from __future__ import annotations

import math

from uav_agent.mobility.grid import Cell

SECTOR_OFFSETS: tuple[Cell, ...] = (
    (0, 1),
    (1, 1),
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
)
"""Cell step ``(dx, dy)`` per sector: N, NE, E, SE, S, SW, W, NW."""

FORWARD_SECTOR_DELTAS: tuple[int, ...] = (-2, -1, 0, 1, 2)
"""The five BS-CAP candidates: -90, -45, 0, +45, +90 degrees (no reversal)."""

CANDIDATE_STEP_CELLS = 2
"""A candidate is the centre of the cell two cells away."""


def sector_of_heading(heading_rad: float) -> int:
    """Compass sector 0..7 of a heading in radians clockwise from north."""
    # Rounded to 1e-9 degrees so that a boundary given in radians (e.g. radians(22.5))
    # lands in the sector the half-open rule says, not one float step below it.
    deg = round(math.degrees(heading_rad) % 360.0, 9)
    return math.floor((deg + 22.5) / 45.0) % 8


def candidate_cell(cell: Cell, sector: int, step: int = CANDIDATE_STEP_CELLS) -> Cell:
    """The cell ``step`` cells from ``cell`` in compass sector ``sector``."""
    dx, dy = SECTOR_OFFSETS[sector % 8]
    return (cell[0] + step * dx, cell[1] + step * dy)


def forward_sectors(
    heading_rad: float, deltas: tuple[int, ...] = FORWARD_SECTOR_DELTAS
) -> tuple[int, ...]:
    """The candidate sectors for a heading: its sector shifted by each of ``deltas``
    (default the five from -90 to +90 degrees)."""
    k = sector_of_heading(heading_rad)
    return tuple((k + d) % 8 for d in deltas)


def all_sectors() -> tuple[int, ...]:
    """All eight sectors, for the start and edge rules."""
    return tuple(range(8))
