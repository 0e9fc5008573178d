"""The search grid: map extent, cell size and conversions between metres and cells.

Positions are local east/north metres with the origin at the map's south-west corner.
Cells are addressed ``(ix, iy)``: ``ix`` counts cells east from the west edge, ``iy`` counts
cells north from the south edge.

Array convention (used by every map in this package): a 2-D array over the grid has shape
``(ny, nx)`` and is indexed ``[iy, ix]``, i.e. rows are northings (row 0 is the southernmost
row) and columns are eastings. This is numpy's row-major order with north "up" when the
array is drawn with ``origin="lower"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Cell = tuple[int, int]
"""A grid cell ``(ix, iy)``; may lie off the map where a function says so."""

Vec2 = tuple[float, float]
"""A point or vector in local ``(east, north)`` metres (or m/s for velocities)."""


@dataclass(frozen=True, slots=True)
class Grid:
    """A rectangular map divided into square cells.

    Attributes:
        width_m: extent east-west, metres.
        height_m: extent north-south, metres.
        cell_m: side of a square cell, metres. Both extents must be whole multiples of it.
    """

    width_m: float = 6000.0
    height_m: float = 6000.0
    cell_m: float = 100.0
    # Worked out once: cell checks read them for every candidate, patch and Hello.
    nx: int = field(init=False, repr=False, compare=False)
    """Number of cells east-west."""
    ny: int = field(init=False, repr=False, compare=False)
    """Number of cells north-south."""

    def __post_init__(self) -> None:
        if not (self.width_m > 0 and self.height_m > 0 and self.cell_m > 0):
            raise ValueError("Grid: width_m, height_m and cell_m must be positive")
        for name, extent in (("width_m", self.width_m), ("height_m", self.height_m)):
            cells = extent / self.cell_m
            if abs(cells - round(cells)) > 1e-9:
                raise ValueError(f"Grid: {name}={extent} is not a multiple of cell_m")
        object.__setattr__(self, "nx", round(self.width_m / self.cell_m))
        object.__setattr__(self, "ny", round(self.height_m / self.cell_m))

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of an array over the grid: ``(ny, nx)``, indexed ``[iy, ix]``."""
        return (self.ny, self.nx)

    def cell_of(self, e: float, n: float) -> Cell:
        """The cell holding point ``(e, n)``; not clamped, so it may be off the map.

        Cells are half-open: ``[ix * cell_m, (ix + 1) * cell_m)``; the east and north map
        edges themselves belong to the off-map cells ``nx`` and ``ny``.
        """
        return (math.floor(e / self.cell_m), math.floor(n / self.cell_m))

    def cell_centre(self, ix: int, iy: int) -> Vec2:
        """Centre of cell ``(ix, iy)`` in metres (also defined for off-map cells)."""
        return ((ix + 0.5) * self.cell_m, (iy + 0.5) * self.cell_m)

    def in_map(self, e: float, n: float) -> bool:
        """True if point ``(e, n)`` lies on the map (half-open, like the cells)."""
        return 0.0 <= e < self.width_m and 0.0 <= n < self.height_m

    def cell_in_map(self, ix: int, iy: int) -> bool:
        """True if cell ``(ix, iy)`` is one of the map's cells."""
        return 0 <= ix < self.nx and 0 <= iy < self.ny

    def clamp_cell(self, ix: int, iy: int) -> Cell:
        """The nearest on-map cell to ``(ix, iy)``."""
        return (min(max(ix, 0), self.nx - 1), min(max(iy, 0), self.ny - 1))

    def distance_to_edge(self, e: float, n: float) -> float:
        """Distance in metres from ``(e, n)`` to the nearest map edge; negative outside."""
        return min(e, self.width_m - e, n, self.height_m - n)
