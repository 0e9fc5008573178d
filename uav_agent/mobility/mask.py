"""TC-Pipe pheromone masks: the 2L x L rectangles of zeroed cells (paper Algorithm 1).

A node on an active route with too few neighbours announces a mask centred on its cell,
its long side perpendicular to the vector from its upstream to its downstream node. Only
the two axis-aligned orientations exist (as in the paper). Every UAV that hears a mask
scores its candidates on ``P = P_R (x) A``: the masked cells read as zero pheromone.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import IntEnum

import numpy as np

from uav_agent.mobility.grid import Cell, Grid, Vec2
from uav_agent.mobility.pheromone import BoolGrid

MASK_HALF_LONG_CELLS = 10
"""Half the long side, in cells: 21 cells = 2L for L = R = 1000 m and 100 m cells."""
MASK_HALF_SHORT_CELLS = 5
"""Half the short side, in cells: 11 cells = L."""


class MaskOrientation(IntEnum):
    """Which way the mask's long side runs (wire value in brackets)."""

    EAST_WEST = 0
    """Long side east-west (21 cells in ix, 11 in iy): the route runs mostly north-south."""
    NORTH_SOUTH = 1
    """Long side north-south (11 cells in ix, 21 in iy): the route runs mostly east-west."""


def orientation_for_route(upstream: Vec2, downstream: Vec2) -> MaskOrientation:
    """Mask orientation perpendicular to the upstream -> downstream vector.

    A route step that is at least as much north-south as east-west gets an east-west mask.
    """
    de = abs(downstream[0] - upstream[0])
    dn = abs(downstream[1] - upstream[1])
    return MaskOrientation.EAST_WEST if dn >= de else MaskOrientation.NORTH_SOUTH


def mask_rectangle(
    grid: Grid,
    centre: Cell,
    orientation: MaskOrientation,
    half_long: int = MASK_HALF_LONG_CELLS,
    half_short: int = MASK_HALF_SHORT_CELLS,
) -> BoolGrid:
    """Boolean grid (``[iy, ix]``, True = masked) of one mask, clipped to the map."""
    hx, hy = (
        (half_long, half_short)
        if orientation == MaskOrientation.EAST_WEST
        else (half_short, half_long)
    )
    cx, cy = centre
    out = np.zeros(grid.shape, dtype=np.bool_)
    x0, x1 = max(cx - hx, 0), min(cx + hx + 1, grid.nx)
    y0, y1 = max(cy - hy, 0), min(cy + hy + 1, grid.ny)
    if x0 < x1 and y0 < y1:
        out[y0:y1, x0:x1] = True
    return out


def combine_masks(
    grid: Grid,
    masks: Iterable[tuple[Cell, MaskOrientation]],
    half_long: int = MASK_HALF_LONG_CELLS,
    half_short: int = MASK_HALF_SHORT_CELLS,
) -> BoolGrid | None:
    """Union of the announced masks, or None when there are none (nothing to mask)."""
    out: BoolGrid | None = None
    for centre, orientation in masks:
        one = mask_rectangle(grid, centre, orientation, half_long, half_short)
        out = one if out is None else (out | one)
    return out
