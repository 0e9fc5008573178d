"""Unit-disk neighbour search on a uniform-grid spatial hash, and connected components.

Positions are ``(N, 2)`` arrays of local (east, north) metres. "Within R" is the unit-disk
model's closed disk, ``distance <= R``, evaluated on squared distances
(``dx * dx + dy * dy <= R * R``) so that every caller, and the tests' all-pairs oracle, agree
on the boundary to the last bit.

The hash bins points into square cells slightly larger than R (by the relative slack
``_BIN_SLACK``, so that floating-point rounding in ``floor(x / cell)`` can never put two points
at distance exactly R two bins apart). Any two points within R then lie in the same or in
adjacent bins, so only the 9-bin neighbourhood is compared, never all pairs: the cost is
O(N + pairs in adjacent bins). Everything is vectorised with numpy; no Python loop runs over
points or bins.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["IntArray", "components", "neighbours_within", "pairs_within"]

IntArray = NDArray[np.intp]
"""An array of node indices (or labels)."""

_FloatArray = NDArray[np.float64]

_BIN_SLACK = 1e-6
"""Relative enlargement of a bin over R; valid while |coordinate| / R stays below ~1e9."""

_MAX_KEY = float(2**53)
"""Bin keys are built in float first; beyond 2**53 they are no longer exact integers."""

# Half of the 9-bin neighbourhood: each unordered pair of distinct adjacent bins is visited
# once from its "lower" bin, and (0, 0) pairs a bin with itself (it must come first: see
# pairs_within). The other four offsets are the negatives of the last four, so together they
# cover all 8 neighbours exactly once.
_HALF_NEIGHBOURHOOD: tuple[tuple[int, int], ...] = ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))


def _empty_pairs() -> tuple[IntArray, IntArray]:
    return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)


def _as_points(positions: ArrayLike) -> _FloatArray:
    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"positions must have shape (N, 2), got {pts.shape}")
    return pts


def _check_radius(radius: float) -> float:
    r = float(radius)
    if not (np.isfinite(r) and r > 0.0):
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    return r


def _selected(n: int, alive: ArrayLike | None) -> IntArray:
    """Indices of the points taking part: all, or those where ``alive`` is true."""
    if alive is None:
        return np.arange(n, dtype=np.intp)
    mask = np.asarray(alive)
    if mask.shape != (n,) or mask.dtype != np.bool_:
        raise ValueError(
            f"alive must be a bool array of shape ({n},), got {mask.dtype} {mask.shape}"
        )
    return np.flatnonzero(mask).astype(np.intp)


def _expand_ranges(lo: IntArray, hi: IntArray) -> tuple[IntArray, IntArray]:
    """For ranges ``[lo[k], hi[k])``: the pairs ``(k, m)`` for every ``m`` in range ``k``."""
    counts = np.maximum(hi - lo, 0)
    total = int(counts.sum())
    if total == 0:
        return _empty_pairs()
    src = np.repeat(np.arange(len(lo), dtype=np.intp), counts)
    # Position inside each range: a global counter minus the start offset of its range.
    starts = np.cumsum(counts) - counts
    dst = np.arange(total, dtype=np.intp) - np.repeat(starts, counts) + np.repeat(lo, counts)
    return src, dst.astype(np.intp)


def pairs_within(
    positions: ArrayLike, radius: float, alive: ArrayLike | None = None
) -> tuple[IntArray, IntArray]:
    """All pairs of points at distance ``<= radius``, as index arrays ``(i, j)``.

    Args:
        positions: ``(N, 2)`` metres. Points excluded by ``alive`` may hold anything (NaN);
            the others must be finite.
        radius: R, metres, finite and > 0.
        alive: optional ``(N,)`` bool mask; only points where it is true take part.

    Returns:
        ``(i, j)``: ``intp`` arrays of equal length with ``i < j`` (indices into
        ``positions``), sorted lexicographically by ``(i, j)``; each pair appears once.
    """
    pts = _as_points(positions)
    r = _check_radius(radius)
    idx = _selected(len(pts), alive)
    if len(idx) < 2:
        return _empty_pairs()
    sel = pts[idx]
    if not np.all(np.isfinite(sel)):
        raise ValueError("positions of the selected points must be finite")

    bins = np.floor(sel / (r * (1.0 + _BIN_SLACK)))
    bins -= bins.min(axis=0)
    # One int key per bin, column-major over (bx, by). The +1 / +3 margins keep by +- 1 of
    # every point inside its own column, so a neighbour's key never aliases another column.
    stride = bins[:, 1].max() + 3.0
    if (bins[:, 0].max() + 2.0) * stride >= _MAX_KEY:
        raise ValueError("points spread over too many bins of the given radius")
    bx = bins[:, 0].astype(np.int64)
    by = bins[:, 1].astype(np.int64) + 1
    stride_i = int(stride)
    key = bx * stride_i + by

    order = np.argsort(key, kind="stable")
    skey = key[order]
    spts = sel[order]
    m = len(skey)

    # All five offsets at once: row k of ``target`` is every point's neighbour bin at offset k.
    offsets = np.array([dx * stride_i + dy for dx, dy in _HALF_NEIGHBOURHOOD], dtype=np.int64)
    target = (skey[None, :] + offsets[:, None]).reshape(-1)
    lo = np.searchsorted(skey, target, side="left").astype(np.intp)
    hi = np.searchsorted(skey, target, side="right").astype(np.intp)
    lo[:m] = np.arange(1, m + 1)  # offset (0, 0): only later points, each pair taken once
    ranges, dst = _expand_ranges(lo, hi)
    if len(ranges) == 0:
        return _empty_pairs()
    src = ranges % m  # range k belongs to point k mod m
    diff = spts[src] - spts[dst]
    close = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] <= r * r
    if not np.any(close):
        return _empty_pairs()

    a = idx[order[src[close]]]
    b = idx[order[dst[close]]]
    i = np.minimum(a, b)
    j = np.maximum(a, b)
    lex = np.lexsort((j, i))
    return i[lex].astype(np.intp), j[lex].astype(np.intp)


def neighbours_within(
    positions: ArrayLike,
    point: ArrayLike,
    radius: float,
    alive: ArrayLike | None = None,
) -> IntArray:
    """Indices (ascending) of the points at distance ``<= radius`` from ``point``.

    A single query reads every point once, which is already O(N): building a hash for it
    would cost as much. Points excluded by ``alive`` are never returned.
    """
    pts = _as_points(positions)
    r = _check_radius(radius)
    q = np.asarray(point, dtype=np.float64)
    if q.shape != (2,):
        raise ValueError(f"point must have shape (2,), got {q.shape}")
    idx = _selected(len(pts), alive)
    diff = pts[idx] - q
    close = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] <= r * r
    return idx[close]


def components(n: int, i: ArrayLike, j: ArrayLike) -> IntArray:
    """Connected-component label of each of ``n`` nodes of the graph with edges ``(i, j)``.

    Labels are ``0 .. k-1``, numbered in order of each component's smallest node, so node 0
    is always in component 0 and the result is deterministic. The number of components is
    ``labels.max() + 1`` (0 for ``n == 0``).

    Method: vectorised union-find by hooking and pointer jumping. Every node's parent has an
    index no larger than its own, so the forest has no cycles and each root is its tree's
    smallest node. Each round hooks every root that touches a smaller root through an edge
    onto the smallest such root, then flattens the trees; it stops when no edge joins two
    trees. A chain collapses in one round.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    ei = np.asarray(i, dtype=np.intp).reshape(-1)
    ej = np.asarray(j, dtype=np.intp).reshape(-1)
    if ei.shape != ej.shape:
        raise ValueError("i and j must have the same length")
    if len(ei) and (min(ei.min(), ej.min()) < 0 or max(ei.max(), ej.max()) >= n):
        raise ValueError(f"edge endpoints must lie in [0, {n})")
    parent = np.arange(n, dtype=np.intp)
    while True:
        ri = parent[ei]
        rj = parent[ej]
        joining = ri != rj
        if not np.any(joining):
            break
        ri, rj = ri[joining], rj[joining]
        low = np.minimum(ri, rj)
        np.minimum.at(parent, ri, low)
        np.minimum.at(parent, rj, low)
        while True:  # pointer jumping: every node ends pointing straight at its root
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped
    # Roots are the smallest members, so sorted unique roots number components by them.
    _, labels = np.unique(parent, return_inverse=True)
    return labels.astype(np.intp).reshape(n)
