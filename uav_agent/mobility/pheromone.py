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

import threading
from collections.abc import Sequence
from functools import lru_cache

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

# Fast-path constants. extract_patch clamps *after* scaling: since v -> fl(fl(63 v) + eps) is
# monotonic, clamping that to [fl(0 * 63 + eps), fl(1 * 63 + eps)] gives the same floats as
# clipping v to [0, 1] first; both are then positive, so astype's truncation is floor.
_CODE_LO = 0.0 * QUANT_LEVELS + _QUANT_EPS
_CODE_HI = 1.0 * QUANT_LEVELS + _QUANT_EPS
# dequantise() of every code, so that merge_patch looks values up instead of dividing; an
# index of 64 or more raises IndexError, which doubles as merge_patch's range check.
_DEQUANTISED: FloatGrid = np.arange(QUANT_LEVELS + 1, dtype=np.float64) / QUANT_LEVELS
_DEQUANTISED.flags.writeable = False
_UINT8 = np.dtype(np.uint8)
_PATCH_CELLS = PATCH_SIZE * PATCH_SIZE
# Deferred merges are applied once this many are pending even if nothing reads the map, so
# that a map nobody reads (or evaporates) does not pile them up.
_MAX_PENDING = 64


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


def quantise_bits(values: NDArray[np.floating], bits: int) -> NDArray[np.uint16]:
    """:func:`quantise` at ``bits`` bits (up to 16): ``floor(v * (2^bits - 1))`` of ``v``
    clipped to ``[0, 1]``, floored for the same reason."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    return np.floor(v * float((1 << bits) - 1) + _QUANT_EPS).astype(np.uint16)


def dequantise_bits(codes: NDArray[np.integer], bits: int) -> FloatGrid:
    """Values for ``bits``-bit codes (``code / (2^bits - 1)``)."""
    return np.asarray(codes, dtype=np.float64) / float((1 << bits) - 1)


def unit_map(values: NDArray[np.floating]) -> FloatGrid:
    """``values`` as a read-only float64 array clipped to ``[0, 1]``, ready for
    :meth:`PheromoneMap.merge_unit_map` (the clip :meth:`PheromoneMap.merge_map` applies)."""
    out = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    out.flags.writeable = False
    return out


@lru_cache(maxsize=1024)
def dequantised_patch(codes: tuple[int, ...]) -> FloatGrid:
    """The values of a Hello's 25 patch codes as a read-only 5 x 5 array (``[dy + 2, dx + 2]``).

    Bitwise :func:`dequantise` of the codes. Memoised: a broadcast Hello reaches every
    receiver as the same codes, so the table look-up is done once per patch, not once per
    receiver (the result is shared, hence read-only).
    """
    if len(codes) != _PATCH_CELLS:
        raise ValueError(f"dequantised_patch: {len(codes)} codes != {_PATCH_CELLS}")
    try:
        # bytes() takes exactly the ints 0..255; an index of 64 or more makes take() raise.
        patch = _DEQUANTISED.take(np.frombuffer(bytes(codes), dtype=np.uint8))
    except (IndexError, ValueError):
        patch = None
    if patch is None:
        raise ValueError("dequantised_patch: codes must lie in 0..63")
    patch = patch.reshape(PATCH_SIZE, PATCH_SIZE)
    patch.flags.writeable = False
    return patch


@lru_cache(maxsize=4096)
def _patch_cells(
    cx: int, cy: int, nx: int, ny: int
) -> tuple[NDArray[np.intp], tuple[slice, slice] | None] | None:
    """Where a 5 x 5 patch centred on ``(cx, cy)`` lands on an ``(ny, nx)`` map.

    ``(flat, part)``: ``flat`` holds the flat (C order) map index of each on-map cell of the
    patch, in the order of ``patch[part].ravel()`` (``part`` None: the whole patch is on the
    map). None when no cell of the patch is on the map (the cells of ``_patch_window``).
    Flat, because concatenating 1-D arrays costs half what flattening 2-D ones does.
    """
    window = _patch_window(cx, cy, nx, ny)
    if window is None:
        return None
    ys, xs, py, px = window
    rows = np.arange(ys.start, ys.stop, dtype=np.intp)[:, None] * nx
    flat = (rows + np.arange(xs.start, xs.stop, dtype=np.intp)).ravel()
    flat.flags.writeable = False
    return flat, (None if flat.size == _PATCH_CELLS else (py, px))


def _patch_window(cx: int, cy: int, nx: int, ny: int) -> tuple[slice, slice, slice, slice] | None:
    """Slices of an ``(ny, nx)`` map and of a 5 x 5 patch centred on ``(cx, cy)`` for the part
    of the patch on the map, ``(map rows, map columns, patch rows, patch columns)``; None when
    no cell of the patch is on the map."""
    x0, x1 = max(cx - PATCH_RADIUS, 0), min(cx + PATCH_RADIUS + 1, nx)
    y0, y1 = max(cy - PATCH_RADIUS, 0), min(cy + PATCH_RADIUS + 1, ny)
    if x0 >= x1 or y0 >= y1:
        return None
    ox, oy = cx - PATCH_RADIUS, cy - PATCH_RADIUS
    return slice(y0, y1), slice(x0, x1), slice(y0 - oy, y1 - oy), slice(x0 - ox, x1 - ox)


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


def _pad3(rows: list[list[float]], ox: int, oy: int) -> list[list[float]]:
    """A 3 x 3 block of zeros with ``rows`` (the on-map part) placed at offset ``(ox, oy)``."""
    out = [[0.0, 0.0, 0.0] for _ in range(3)]
    for r, row in enumerate(rows):
        out[oy + r][ox : ox + len(row)] = row
    return out


class PheromoneMap:
    """One node's repel-pheromone map.

    Args:
        grid: the map's grid.
        evaporation: E, the fraction lost per second.
        diffusion: D, the fraction spread to the 8 neighbours per second.
        values: optional initial values, shape ``grid.shape``; copied and clipped to [0, 1].

    Patch merges are deferred: :meth:`merge_patch` and :meth:`merge_dequantised` queue the
    patch, and every method that reads the values (or changes them other than by ``deposit``)
    first applies the queue in one ``np.maximum.at``. That is exact: the queue is applied in
    the order of the merges, so each cell goes through the same ``np.maximum`` calls in the
    same order, and the only thing that may come between (a deposit, which sets 1.0)
    commutes with a max against a value <= 1.0. So every read gives the very floats of
    merging at once. A UAV hears about four Hellos between two evaporation steps: one
    numpy call for the four instead of four.
    """

    __slots__ = (
        "_pending_cells",
        "_pending_values",
        "_values",
        "diffusion",
        "evaporation",
        "grid",
    )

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
            # C order: _apply_pending indexes the map flat, through a view.
            arr = np.array(values, dtype=np.float64, order="C")
            if arr.shape != grid.shape:
                raise ValueError(f"PheromoneMap: values shape {arr.shape} != {grid.shape}")
            self._values = np.clip(arr, 0.0, 1.0)
        # Deferred patch merges (see the class docstring): flat map indices and the values
        # to max into them (1-D arrays), in the order the merges were made.
        self._pending_cells: list[NDArray[np.intp]] = []
        self._pending_values: list[FloatGrid] = []

    @property
    def values(self) -> FloatGrid:
        """A read-only view of the map, indexed ``[iy, ix]``.

        It shows the map as it is now; later patch merges reach it only once another read
        (or an evaporation step, which replaces the array) applies them.
        """
        if self._pending_cells:
            self._apply_pending()
        view = self._values.view()
        view.flags.writeable = False
        return view

    def value(self, cell: Cell) -> float:
        """Raw value at an on-map cell."""
        if self._pending_cells:
            self._apply_pending()
        ix, iy = cell
        return float(self._values[iy, ix])

    def deposit(self, cell: Cell) -> None:
        """The UAV entered ``cell``: set it to 1.0 (set, not add). Off-map cells are ignored.

        Pending merges need not be applied first: they max in values <= 1.0, which leave
        a 1.0 as it is, whichever comes first.
        """
        ix, iy = cell
        if self.grid.cell_in_map(ix, iy):
            self._values[iy, ix] = 1.0

    def evaporate_and_diffuse(self, current_cell: Cell | None = None) -> None:
        """One 1-second step: ``P <- (1-E)((1-D) P + (D/8) sum8(P))``, then re-deposit.

        ``sum8`` is over the previous map (all cells update together) with zero padding.
        ``current_cell`` is the node's own cell, set back to 1.0 after the step (None for a
        node that deposits nothing, or is off the map).

        The step is the same floating-point operations, in the same order, as
        ``(1 - E) * ((1 - D) * P + (D / 8) * neighbour_sum(P))`` (so bitwise the same map),
        done in preallocated buffers (see :class:`_DiffusionBuffers`).
        """
        if self._pending_cells:
            self._apply_pending()
        e, d = self.evaporation, self.diffusion
        prev = self._values
        self._values = _diffusion_buffers(prev.shape).step(prev, 1.0 - e, 1.0 - d, d / 8.0)
        if current_cell is not None:
            self.deposit(current_cell)

    def extract_patch(self, centre: Cell) -> NDArray[np.uint8]:
        """6-bit codes of the 5 x 5 cells around ``centre``, indexed ``[dy + 2, dx + 2]``.

        Off-map cells read as code 0, which a max-merge ignores. Same codes as
        :func:`quantise` of the window (see ``_CODE_LO`` for why the clamp comes last).
        """
        if self._pending_cells:
            self._apply_pending()
        window = self._interior_window(centre)
        if window is not None:
            scaled = window * QUANT_LEVELS
        else:
            scaled = np.zeros((PATCH_SIZE, PATCH_SIZE), dtype=np.float64)
            ys, xs, py, px = self._window(centre)
            scaled[py, px] = self._values[ys, xs]
            np.multiply(scaled, QUANT_LEVELS, out=scaled)
        np.add(scaled, _QUANT_EPS, out=scaled)
        np.maximum(scaled, _CODE_LO, out=scaled)
        np.minimum(scaled, _CODE_HI, out=scaled)
        return scaled.astype(np.uint8)

    def merge_patch(self, centre: Cell, codes: NDArray[np.integer]) -> None:
        """Merge a received 5 x 5 patch of 6-bit codes centred on ``centre`` (element-wise
        max); cells of the patch that fall off this map are dropped."""
        arr = np.asarray(codes)
        if arr.shape != (PATCH_SIZE, PATCH_SIZE):
            raise ValueError(f"merge_patch: patch shape {arr.shape} != (5, 5)")
        if arr.dtype != _UINT8:  # not what Hello.patch_array gives: the general path
            if arr.min() < 0 or arr.max() > QUANT_LEVELS:
                raise ValueError("merge_patch: codes must lie in 0..63")
            self._merge_now(centre, dequantise(arr))
            return
        try:
            patch = _DEQUANTISED.take(arr)  # bitwise dequantise(arr); uint8 is never < 0
        except IndexError:
            patch = None
        if patch is None:
            raise ValueError("merge_patch: codes must lie in 0..63")
        self.merge_dequantised(centre, patch)

    def merge_dequantised(self, centre: Cell, patch: FloatGrid) -> None:
        """Merge a 5 x 5 patch of values, such as :func:`dequantised_patch` gives, centred on
        ``centre`` (element-wise max; cells off this map are dropped).

        The values must lie in ``[0, 1]`` (see the class docstring). ``patch`` is kept, not
        copied, until the merge is applied: it must not change (a read-only array is best).
        """
        cx, cy = centre
        if type(cx) is not int or type(cy) is not int:
            # numpy integers (whose arithmetic can wrap around): merge_patch's general path
            self._merge_now(centre, patch)
            return
        nx, ny = self.grid.nx, self.grid.ny
        cells = _patch_cells(cx, cy, nx, ny)
        if cells is None:
            return
        flat, part = cells
        self._pending_cells.append(flat)
        self._pending_values.append(patch.ravel() if part is None else patch[part].ravel())
        if len(self._pending_cells) >= _MAX_PENDING:
            self._apply_pending()

    def _merge_now(self, centre: Cell, patch: FloatGrid) -> None:
        """Max ``patch`` into the map at once, clipped to the map by ``_window``."""
        if self._pending_cells:
            self._apply_pending()  # keeps the merges in order (not needed, but plain)
        ys, xs, py, px = self._window(centre)
        self._values[ys, xs] = np.maximum(self._values[ys, xs], patch[py, px])

    def _apply_pending(self) -> None:
        """Apply the deferred patch merges, in the order they were made.

        ``np.maximum.at`` maxes each value into its cell in turn, so a cell that several
        patches cover gets the same ``maximum(maximum(v, a), b)`` as merging them one by
        one. ``_values`` is always C-contiguous (built by zeros, clip or copy), so the
        reshape is a view of it.
        """
        cells, values = self._pending_cells, self._pending_values
        flat = self._values.reshape(-1)
        if len(cells) == 1:
            np.maximum.at(flat, cells[0], values[0])
        else:
            np.maximum.at(flat, np.concatenate(cells), np.concatenate(values))
        cells.clear()
        values.clear()

    def merge_map(self, other: NDArray[np.floating]) -> None:
        """Whole-map merge (the authors' code): element-wise max with another map."""
        self.merge_unit_map(unit_map(other))

    def merge_unit_map(self, values: FloatGrid) -> None:
        """:meth:`merge_map` of float64 values already in ``[0, 1]`` (a received map
        dequantised and clipped once for all its receivers: :func:`unit_map`)."""
        if values.shape != self.grid.shape:
            raise ValueError(f"merge_map: shape {values.shape} != {self.grid.shape}")
        if self._pending_cells:
            self._apply_pending()
        np.maximum(self._values, values, out=self._values)

    def scoring_map(self, mask: BoolGrid | None = None) -> FloatGrid:
        """The smoothed map that candidates are scored on, clipped to ``[0, 1]``.

        ``mask`` (shape ``grid.shape``, True = masked) zeroes cells *before* smoothing: the
        paper's ``P = P_R (x) A``, the TC-Pipe attraction.
        """
        if self._pending_cells:
            self._apply_pending()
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
        return np.array(self.smoothed_at(cells, mask), dtype=np.float64)

    def smoothed_at(self, cells: Sequence[Cell], mask: BoolGrid | None = None) -> list[float]:
        """:meth:`candidate_pheromone` as a list of floats, bitwise the same values.

        Only the cells asked for are smoothed (a handful of candidates, where
        :meth:`scoring_map` would smooth the whole grid), each with the operations of
        :func:`smooth` and :func:`neighbour_sum` on the same operands in the same order:
        row sums ``(left + centre) + right``, box ``(south + middle) + north``, then
        ``((box - v) + 4 v) / 12``, clipped to ``[0, 1]``. Plain float arithmetic is the same
        IEEE double arithmetic as numpy's element-wise loops.
        """
        if mask is not None and mask.shape != self.grid.shape:
            raise ValueError(f"scoring_map: mask shape {mask.shape} != {self.grid.shape}")
        if self._pending_cells:
            self._apply_pending()
        values = self._values
        nx, ny = self.grid.nx, self.grid.ny
        out: list[float] = []
        for ix, iy in cells:
            if not (0 <= ix < nx and 0 <= iy < ny):
                out.append(1.0)
                continue
            x0, y0 = max(ix - 1, 0), max(iy - 1, 0)
            x1, y1 = min(ix + 2, nx), min(iy + 2, ny)
            rows: list[list[float]] = values[y0:y1, x0:x1].tolist()
            if mask is not None:  # np.where(mask, 0.0, values) of scoring_map
                for row, masked in zip(rows, mask[y0:y1, x0:x1].tolist(), strict=True):
                    for k, m in enumerate(masked):
                        if m:
                            row[k] = 0.0
            if x1 - x0 < 3 or y1 - y0 < 3:  # at an edge: the zero padding
                rows = _pad3(rows, x0 - (ix - 1), y0 - (iy - 1))
            (a, b, c), (d, v, f), (g, h, i) = rows
            box = (((a + b) + c) + ((d + v) + f)) + ((g + h) + i)
            s = ((box - v) + 4.0 * v) / 12.0
            out.append(0.0 if s < 0.0 else 1.0 if s > 1.0 else s)  # np.clip(s, 0.0, 1.0)
        return out

    def copy(self) -> PheromoneMap:
        """An independent copy."""
        if self._pending_cells:
            self._apply_pending()
        return PheromoneMap(self.grid, self.evaporation, self.diffusion, self._values)

    def _window(self, centre: Cell) -> tuple[slice, slice, slice, slice]:
        """Slices of the map and of a 5 x 5 patch for the part of the patch on the map."""
        window = _patch_window(centre[0], centre[1], self.grid.nx, self.grid.ny)
        if window is None:  # patch entirely off the map: empty slices
            return slice(0, 0), slice(0, 0), slice(0, 0), slice(0, 0)
        return window

    def _interior_window(self, centre: Cell) -> FloatGrid | None:
        """The map's 5 x 5 cells around ``centre`` (a view) if they all lie on the map, else
        None: the caller's general path. A centre of numpy integers (whose arithmetic can
        wrap around) also gets None, so that the general path treats it as it always has."""
        cx, cy = centre
        if type(cx) is not int or type(cy) is not int:
            return None
        nx, ny = self.grid.nx, self.grid.ny
        if PATCH_RADIUS <= cx < nx - PATCH_RADIUS and PATCH_RADIUS <= cy < ny - PATCH_RADIUS:
            return self._values[
                cy - PATCH_RADIUS : cy + PATCH_RADIUS + 1, cx - PATCH_RADIUS : cx + PATCH_RADIUS + 1
            ]
        return None


class _DiffusionBuffers:
    """Scratch arrays for :meth:`PheromoneMap.evaporate_and_diffuse` on an ``(ny, nx)`` map.

    The map is copied into a zero-bordered array of ``ny + 2`` rows of ``w >= nx + 2``
    columns (``w`` a multiple of 8, so that a row offset keeps SIMD loads aligned), and every
    sum runs over that array flattened: the horizontal neighbours of flat index ``f`` are
    ``f - 1, f + 1`` and the vertical ones ``f - w, f + w``. One contiguous 1-D ufunc call per
    operation replaces ``neighbour_sum``'s 2-D strided ones and its temporaries. Entries
    outside the map's cells (the border, and columns past ``nx + 1``) end up holding sums of
    unrelated cells and are never read back. The slices are made once, here.
    """

    __slots__ = (
        "_box_span",
        "_h_left",
        "_h_mid",
        "_h_right",
        "_h_sum",
        "_map_in_pad",
        "_prev_span",
        "_result",
        "_result_span",
        "_v_down",
        "_v_mid",
        "_v_up",
    )

    def __init__(self, ny: int, nx: int) -> None:
        w = (nx + 2 + 7) // 8 * 8
        rows = ny + 2
        n = rows * w
        pad = np.zeros((rows, w), dtype=np.float64)  # border cells stay 0.0: the zero padding
        rows_sum = np.zeros(n, dtype=np.float64)  # row sums ([0], [n - 1] are never written)
        box = np.zeros(n, dtype=np.float64)
        flat = pad.reshape(n)
        self._map_in_pad = pad[1 : ny + 1, 1 : nx + 1]
        # Row sums (p[:, k-1] + p[:, k]) + p[:, k+1], for centres 1 .. n-2.
        self._h_left, self._h_mid, self._h_right = flat[: n - 2], flat[1 : n - 1], flat[2:]
        self._h_sum = rows_sum[1 : n - 1]
        # Box sums (rows[i-1] + rows[i]) + rows[i+1], for centres in rows 1 .. ny.
        self._v_down, self._v_mid, self._v_up = (
            rows_sum[: n - 2 * w],
            rows_sum[w : n - w],
            rows_sum[2 * w :],
        )
        self._box_span = box[w : n - w]
        self._prev_span = flat[w : n - w]
        self._result_span = rows_sum[w : n - w]  # the row sums are spent by then
        self._result = rows_sum.reshape(rows, w)[1 : ny + 1, 1 : nx + 1]

    def step(self, prev: FloatGrid, keep: float, stay: float, spread: float) -> FloatGrid:
        """``keep * (stay * prev + spread * neighbour_sum(prev))`` as a new array.

        Operand order follows ``neighbour_sum`` and the expression exactly, so each cell's
        value is computed by the same IEEE operations on the same operands.
        """
        self._map_in_pad[...] = prev
        add, subtract, multiply = np.add, np.subtract, np.multiply
        # The third argument of each ufunc call is its output (positional: a little cheaper).
        h = self._h_sum
        add(self._h_left, self._h_mid, h)
        add(h, self._h_right, h)
        box = self._box_span
        add(self._v_down, self._v_mid, box)
        add(box, self._v_up, box)
        subtract(box, self._prev_span, box)  # neighbour_sum(prev)
        multiply(spread, box, box)
        out = self._result_span
        multiply(stay, self._prev_span, out)
        add(out, box, out)
        multiply(keep, out, out)
        result: FloatGrid = self._result.copy()
        return result


_buffers = threading.local()


def _diffusion_buffers(shape: tuple[int, ...]) -> _DiffusionBuffers:
    """This thread's scratch for maps of ``shape``: shared by all maps, so it stays in cache."""
    try:
        by_shape: dict[tuple[int, ...], _DiffusionBuffers] = _buffers.by_shape
    except AttributeError:
        by_shape = _buffers.by_shape = {}
    buffers = by_shape.get(shape)
    if buffers is None:
        ny, nx = shape
        buffers = by_shape[shape] = _DiffusionBuffers(ny, nx)
    return buffers
