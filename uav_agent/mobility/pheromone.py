"""The repel-pheromone map every UAV (and the BS) keeps over the grid (BS-CAP).

Arrays are indexed ``[iy, ix]`` (see :mod:`uav_agent.mobility.grid`). Values lie in
``[0, 1]``: entering a cell sets it to 1; every second the map evaporates and diffuses;
maps are shared as 6-bit 5 x 5 patches in Hellos and merged by element-wise maximum.

Edges: cells beyond the map are treated as zero (zero padding) both when diffusing and when
smoothing with the scoring kernel. Diffusion therefore leaks a little pheromone out of the
map at its edges instead of reflecting it; the paper is silent, and the authors' code
(which pads the map with a ring of never-visited cells) behaves the same way to first order.
A *candidate* waypoint off the map is a different matter: it scores as fully covered (1.0)
so that it is never chosen.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_agent.mobility.grid import Cell, Grid

FloatGrid = NDArray[np.float64]
BoolGrid = NDArray[np.bool_]

PATCH_RADIUS = 2
"""A Hello patch covers the cells within 2 cells of the sender's cell: 5 x 5."""
PATCH_SIZE = 2 * PATCH_RADIUS + 1
QUANT_LEVELS = 63
"""6-bit quantisation: codes 0..63 stand for the values code / 63."""

# Guards floor() against values such as 32/63 that come back a hair under the code after
# a float round trip; far below one quantum (1/63), so it never rounds a value up.
_QUANT_EPS = 1e-9


def quantise(values: NDArray[np.floating] | float) -> NDArray[np.uint8]:
    """6-bit codes for pheromone values: ``floor(v * 63)`` of ``v`` clipped to ``[0, 1]``.

    Floor, not round-to-nearest, so a merged value never exceeds what the sender held.
    With rounding, two UAVs exchanging patches every 2 s would keep values below about 0.3
    from ever evaporating (each echo rounds the decayed value back up a level).
    """
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.floor(v * QUANT_LEVELS + _QUANT_EPS).astype(np.uint8)


def dequantise(codes: NDArray[np.integer]) -> FloatGrid:
    """Values for 6-bit codes (``code / 63``)."""
    return np.asarray(codes, dtype=np.float64) / QUANT_LEVELS


def neighbour_sum(values: FloatGrid) -> FloatGrid:
    """Sum of the 8 neighbours of every cell, with zero padding beyond the edges."""
    ny, nx = values.shape
    p = np.zeros((ny + 2, nx + 2), dtype=np.float64)
    p[1:-1, 1:-1] = values
    # The 3 x 3 box sum is separable: three shifted rows, then three shifted columns.
    rows = p[:, :-2] + p[:, 1:-1] + p[:, 2:]
    box = rows[:-2] + rows[1:-1] + rows[2:]
    result: FloatGrid = box - values
    return result


def smooth(values: FloatGrid) -> FloatGrid:
    """The map convolved with ``(1/12) [[1,1,1],[1,4,1],[1,1,1]]``, zero padding.

    That kernel is the 3 x 3 box sum plus three more times the centre, over 12.
    """
    return (neighbour_sum(values) + 4.0 * values) / 12.0


class PheromoneMap:
    """One node's repel-pheromone map.

    Args:
        grid: the map's grid.
        evaporation: E, the fraction lost per second.
        diffusion: D, the fraction spread to the 8 neighbours per second.
        values: optional initial values, shape ``grid.shape``; copied and clipped to [0, 1].
    """

    __slots__ = ("_values", "diffusion", "evaporation", "grid")

    def __init__(
        self,
        grid: Grid,
        evaporation: float = 0.006,
        diffusion: float = 0.006,
        values: ArrayLike | None = None,
    ) -> None:
        if not (0.0 <= evaporation <= 1.0 and 0.0 <= diffusion <= 1.0):
            raise ValueError("PheromoneMap: evaporation and diffusion must lie in [0, 1]")
        self.grid = grid
        self.evaporation = evaporation
        self.diffusion = diffusion
        if values is None:
            self._values: FloatGrid = np.zeros(grid.shape, dtype=np.float64)
        else:
            arr = np.array(values, dtype=np.float64)
            if arr.shape != grid.shape:
                raise ValueError(f"PheromoneMap: values shape {arr.shape} != {grid.shape}")
            self._values = np.clip(arr, 0.0, 1.0)

    @property
    def values(self) -> FloatGrid:
        """A read-only view of the map, indexed ``[iy, ix]``."""
        view = self._values.view()
        view.flags.writeable = False
        return view

    def value(self, cell: Cell) -> float:
        """Raw value at an on-map cell."""
        ix, iy = cell
        return float(self._values[iy, ix])

    def deposit(self, cell: Cell) -> None:
        """The UAV entered ``cell``: set it to 1.0 (set, not add). Off-map cells are ignored."""
        ix, iy = cell
        if self.grid.cell_in_map(ix, iy):
            self._values[iy, ix] = 1.0

    def evaporate_and_diffuse(self, current_cell: Cell | None = None) -> None:
        """One 1-second step: ``P <- (1-E)((1-D) P + (D/8) sum8(P))``, then re-deposit.

        ``sum8`` is over the previous map (all cells update together) with zero padding.
        ``current_cell`` is the node's own cell, set back to 1.0 after the step (None for a
        node that deposits nothing, or is off the map).
        """
        e, d = self.evaporation, self.diffusion
        prev = self._values
        self._values = (1.0 - e) * ((1.0 - d) * prev + (d / 8.0) * neighbour_sum(prev))
        if current_cell is not None:
            self.deposit(current_cell)

    def extract_patch(self, centre: Cell) -> NDArray[np.uint8]:
        """6-bit codes of the 5 x 5 cells around ``centre``, indexed ``[dy + 2, dx + 2]``.

        Off-map cells read as code 0, which a max-merge ignores.
        """
        patch = np.zeros((PATCH_SIZE, PATCH_SIZE), dtype=np.float64)
        ys, xs, py, px = self._window(centre)
        patch[py, px] = self._values[ys, xs]
        return quantise(patch)

    def merge_patch(self, centre: Cell, codes: NDArray[np.integer]) -> None:
        """Merge a received 5 x 5 patch of 6-bit codes centred on ``centre`` (element-wise
        max); cells of the patch that fall off this map are dropped."""
        arr = np.asarray(codes)
        if arr.shape != (PATCH_SIZE, PATCH_SIZE):
            raise ValueError(f"merge_patch: patch shape {arr.shape} != (5, 5)")
        if arr.min() < 0 or arr.max() > QUANT_LEVELS:
            raise ValueError("merge_patch: codes must lie in 0..63")
        ys, xs, py, px = self._window(centre)
        self._values[ys, xs] = np.maximum(self._values[ys, xs], dequantise(arr[py, px]))

    def merge_map(self, other: NDArray[np.floating]) -> None:
        """Whole-map merge (the authors' code): element-wise max with another map."""
        arr = np.asarray(other, dtype=np.float64)
        if arr.shape != self.grid.shape:
            raise ValueError(f"merge_map: shape {arr.shape} != {self.grid.shape}")
        np.maximum(self._values, np.clip(arr, 0.0, 1.0), out=self._values)

    def scoring_map(self, mask: BoolGrid | None = None) -> FloatGrid:
        """The smoothed map that candidates are scored on, clipped to ``[0, 1]``.

        ``mask`` (shape ``grid.shape``, True = masked) zeroes cells *before* smoothing: the
        paper's ``P = P_R (x) A``, the TC-Pipe attraction.
        """
        base = self._values
        if mask is not None:
            if mask.shape != self.grid.shape:
                raise ValueError(f"scoring_map: mask shape {mask.shape} != {self.grid.shape}")
            base = np.where(mask, 0.0, base)
        return np.clip(smooth(base), 0.0, 1.0)

    def candidate_pheromone(
        self, cells: list[Cell], mask: BoolGrid | None = None
    ) -> NDArray[np.float64]:
        """Kernel-smoothed pheromone at each cell; a cell off the map reads 1.0."""
        scored = self.scoring_map(mask)
        out = np.ones(len(cells), dtype=np.float64)
        for k, (ix, iy) in enumerate(cells):  # a handful of candidates, not the grid
            if self.grid.cell_in_map(ix, iy):
                out[k] = scored[iy, ix]
        return out

    def copy(self) -> PheromoneMap:
        """An independent copy."""
        return PheromoneMap(self.grid, self.evaporation, self.diffusion, self._values)

    def _window(self, centre: Cell) -> tuple[slice, slice, slice, slice]:
        """Slices of the map and of a 5 x 5 patch for the part of the patch on the map."""
        cx, cy = centre
        x0, x1 = max(cx - PATCH_RADIUS, 0), min(cx + PATCH_RADIUS + 1, self.grid.nx)
        y0, y1 = max(cy - PATCH_RADIUS, 0), min(cy + PATCH_RADIUS + 1, self.grid.ny)
        if x0 >= x1 or y0 >= y1:  # patch entirely off the map: empty slices
            return slice(0, 0), slice(0, 0), slice(0, 0), slice(0, 0)
        ox, oy = cx - PATCH_RADIUS, cy - PATCH_RADIUS
        return (
            slice(y0, y1),
            slice(x0, x1),
            slice(y0 - oy, y1 - oy),
            slice(x0 - ox, x1 - ox),
        )
