"""Cell scans: which cell each UAV is in, scan counts per cell, Jain's fairness index.

A cell is *scanned* when a UAV is in it at a sample and was not in it at its own previous
sample; a UAV's first sample scans its starting cell. "Its previous sample" is the UAV's last
sample while alive (a dead UAV is not sampled). A UAV off the map is in no cell: it scans
nothing there, and scans the cell it re-enters the map through. Two UAVs entering one cell
at the same sample are two scans.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_agent.mobility.grid import Grid

__all__ = ["ScanCounter", "cells_of", "jain_index"]

_OFF_MAP = -1
"""Flat cell index of a position off the map (also "no previous sample")."""


def jain_index(x: ArrayLike) -> float:
    """Jain's fairness index ``(sum x)^2 / (n sum x^2)`` over all ``n`` entries; 0 if all 0.

    1 when every entry is equal and positive, ``1/n`` when a single entry holds everything.
    """
    v = np.asarray(x, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise ValueError("jain_index of an empty vector")
    sq = float(np.dot(v, v))
    if sq == 0.0:
        return 0.0
    total = float(v.sum())
    return total * total / (v.size * sq)


def cells_of(grid: Grid, positions: NDArray[np.float64]) -> NDArray[np.int64]:
    """Flat cell index ``iy * nx + ix`` of each position, or -1 off the map.

    Cells are half-open like :meth:`Grid.cell_of`: the east and north edges are off the map.
    """
    nx, ny = grid.nx, grid.ny
    scaled = np.floor(positions / grid.cell_m)
    ix = scaled[:, 0]
    iy = scaled[:, 1]
    on_map = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    if on_map.all():  # the usual case, without the masked copies below
        every: NDArray[np.int64] = iy.astype(np.int64) * nx + ix.astype(np.int64)
        return every
    flat = np.full(len(positions), _OFF_MAP, dtype=np.int64)
    # Cast only on-map cells: far-off or non-finite floats have no meaningful int value.
    flat[on_map] = iy[on_map].astype(np.int64) * nx + ix[on_map].astype(np.int64)
    return flat


class ScanCounter:
    """Per-cell scan counts over the whole run and over the window, and cells ever scanned."""

    def __init__(self, grid: Grid, n_uavs: int) -> None:
        self._grid = grid
        n_cells = grid.nx * grid.ny
        self._last_cell = np.full(n_uavs, _OFF_MAP, dtype=np.int64)
        self._run = np.zeros(n_cells, dtype=np.int64)
        self._window = np.zeros(n_cells, dtype=np.int64)
        self._ever = np.zeros(n_cells, dtype=np.bool_)
        self._n_ever = 0

    def update(
        self, positions: NDArray[np.float64], alive: NDArray[np.bool_], in_window: bool
    ) -> None:
        """Count the scans of one sample (``in_window``: whether its time is in the window)."""
        idx = np.flatnonzero(alive)
        cell = cells_of(self._grid, positions[idx])
        entered = (cell != _OFF_MAP) & (cell != self._last_cell[idx])
        self._last_cell[idx] = cell
        scanned = cell[entered]
        if scanned.size == 0:
            return
        # A handful of scans per sample: add them in place rather than through a full-map
        # bincount (np.add.at counts a cell entered twice twice).
        np.add.at(self._run, scanned, 1)
        if in_window:
            np.add.at(self._window, scanned, 1)
        fresh = ~self._ever[scanned]
        if fresh.any():
            # A cell entered by two UAVs at once appears twice in ``scanned``: count it once.
            self._ever[scanned] = True
            self._n_ever = int(np.count_nonzero(self._ever))

    @property
    def covered_percent(self) -> float:
        """Percent of the map's cells scanned at least once since the first sample."""
        return 100.0 * self._n_ever / self._ever.size

    @property
    def run_counts(self) -> NDArray[np.int64]:
        """Scans per cell over the whole run, shape ``(ny, nx)`` (a copy)."""
        return self._run.reshape(self._grid.shape).copy()

    @property
    def window_counts(self) -> NDArray[np.int64]:
        """Scans per cell at sample times inside the window, shape ``(ny, nx)`` (a copy)."""
        return self._window.reshape(self._grid.shape).copy()
