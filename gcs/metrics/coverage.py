"""Cell scans: which cell each UAV is in, the scans of a run, Jain's fairness index.

Only a UAV in the search role scans (docs/results.md): a target UAV circling its target, a
relay circling its point and a UAV gone home do not cover the map, however many laps they
fly over the same cells. A cell is *scanned* when a searching UAV is in it at a sample and
was not in it at its own previous sample; a UAV's first sample as a searcher (at the start,
or when a relay is released) scans the cell it is in. "Its previous sample" is the UAV's last
sample while alive and searching. A UAV off the map is in no cell: it scans nothing there,
and scans the cell it re-enters the map through. Two UAVs entering one cell at the same
sample are two scans.

The scans are kept as a log (sample index, cell), so that the counts over any window can be
taken after the run: the paper's window starts when the last target is found, which is only
known once it is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_agent.mobility.grid import Grid

__all__ = ["ScanLog", "cells_of", "jain_index"]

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


class ScanLog:
    """Every scan of a run as (sample index, flat cell), and the cells ever scanned."""

    def __init__(self, grid: Grid, n_uavs: int) -> None:
        self._grid = grid
        self._n_cells = grid.nx * grid.ny
        self._last_cell = np.full(n_uavs, _OFF_MAP, dtype=np.int64)
        self._ever = np.zeros(self._n_cells, dtype=np.bool_)
        self._n_ever = 0
        self._samples = 0
        # One chunk per sample that scanned something: a few cells each.
        self._chunks: list[NDArray[np.int64]] = []
        self._chunk_sample: list[int] = []

    def update(
        self,
        positions: NDArray[np.float64],
        alive: NDArray[np.bool_],
        searching: NDArray[np.bool_] | None = None,
    ) -> None:
        """Log the scans of the next sample (``searching``: None means every alive UAV)."""
        k = self._samples
        self._samples += 1
        scanning = alive if searching is None else alive & searching
        if searching is not None:
            # Alive but not searching: it forgets its cell, so that searching again scans the
            # cell it is in. (A dead UAV never comes back: its entry does not matter.)
            self._last_cell[alive & ~searching] = _OFF_MAP
        idx = np.flatnonzero(scanning)
        cell = cells_of(self._grid, positions[idx])
        entered = (cell != _OFF_MAP) & (cell != self._last_cell[idx])
        self._last_cell[idx] = cell
        scanned = cell[entered]
        if scanned.size == 0:
            return
        self._chunks.append(scanned)
        self._chunk_sample.append(k)
        fresh = ~self._ever[scanned]
        if fresh.any():
            # A cell entered by two UAVs at once appears twice in ``scanned``: count it once.
            self._ever[scanned] = True
            self._n_ever = int(np.count_nonzero(self._ever))

    @property
    def samples(self) -> int:
        """Samples logged so far."""
        return self._samples

    @property
    def covered_percent(self) -> float:
        """Percent of the map's cells scanned at least once since the first sample."""
        return 100.0 * self._n_ever / self._n_cells

    def counts(self, sample_mask: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
        """Scans per cell, shape ``(ny, nx)``: of every sample, or of those ``sample_mask``
        (one bool per logged sample) selects."""
        if not self._chunks:
            return np.zeros(self._grid.shape, dtype=np.int64)
        cells = np.concatenate(self._chunks)
        if sample_mask is not None:
            if sample_mask.shape != (self._samples,):
                raise ValueError(f"sample_mask must have shape ({self._samples},)")
            sizes = np.fromiter((len(c) for c in self._chunks), np.int64, len(self._chunks))
            chosen = sample_mask[np.asarray(self._chunk_sample, dtype=np.int64)]
            cells = cells[np.repeat(chosen, sizes)]
        flat = np.bincount(cells, minlength=self._n_cells).astype(np.int64)
        return flat.reshape(self._grid.shape)
