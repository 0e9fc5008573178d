"""The distributed TDMA's geometry (``algorithms.md``, "MAC and channel"), as numpy functions.

A frame of ``frame_s`` holds :func:`slots_per_frame` slots of one packet each. Nodes within
``hops`` (``radio.interference_hops``, 2) hops in the unit-disk graph conflict
(:func:`conflict_matrix`): they may not transmit in the same slot; beyond that, slots are
reused. The frame's schedule over those conflicts is :mod:`uav_agent.radio.schedule`.

Only the nodes with traffic (``k``, a handful) enter the matrices; the nodes that can
relay interference (``m``: every node that sends or receives data, ``docs/radio.md``)
appear as a ``k x m`` distance matrix, never ``m x m`` for the default 2 hops.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray


def slots_per_frame(frame_s: float, channel_bps: float, packet_bytes: int) -> float:
    """Data slots (one packet each) in a frame: 0.05 s at 11 Mbit/s, 1500 B -> 45.83."""
    return frame_s * channel_bps / (packet_bytes * 8)


def _within(a: NDArray[np.float64], b: NDArray[np.float64], radius: float) -> NDArray[np.bool_]:
    """``|a_i - b_j| <= radius`` for every pair (unit disk, boundary included)."""
    dx = a[:, None, 0] - b[None, :, 0]
    dy = a[:, None, 1] - b[None, :, 1]
    return np.asarray(np.hypot(dx, dy) <= radius)


def _points(x: npt.ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.size == 0:
        arr = arr.reshape(0, 2)  # no nodes: [] is as good as an empty (0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"conflict_matrix: {name} must be (n, 2), got {np.shape(x)}")
    return arr


def conflict_matrix(
    positions: npt.ArrayLike, others: npt.ArrayLike, radius: float, *, hops: int = 2
) -> NDArray[np.bool_]:
    """``(k, k)`` bool: nodes ``i``, ``j`` of ``positions`` are within ``hops`` hops of each
    other in the unit-disk graph (distance ``<= radius``) over ``others`` (every live node,
    the ``k`` themselves included). For 2 hops: directly in range, or both in range of a
    common node. The diagonal is True; the matrix is symmetric.

    Uses a ``k x m`` in-range matrix ``A``: ``i``, ``j`` share a neighbour iff
    ``(A A^T)_ij > 0``. More than 2 hops needs paths through other nodes, so then the
    ``m x m`` adjacency is built as well (meet in the middle: ``ceil(h/2)`` hops from ``i``,
    ``floor(h/2)`` from ``j``).
    """
    if hops < 1:
        raise ValueError(f"conflict_matrix: hops must be >= 1, got {hops}")
    p = _points(positions, "positions")
    o = _points(others, "others")
    out = _within(p, p, radius)
    if hops >= 2 and len(o):
        near = _within(p, o, radius).astype(np.int64)  # k x m: within 1 hop
        adj = _within(o, o, radius).astype(np.int64) if hops >= 3 else None

        def reach(t: int) -> NDArray[np.int64]:
            """k x m: 1 where the node of ``others`` is within ``t >= 1`` hops."""
            r = near
            for _ in range(t - 1):
                assert adj is not None
                r = np.minimum(r @ adj, 1)
            return r

        out |= (reach(math.ceil(hops / 2)) @ reach(hops // 2).T) > 0
    np.fill_diagonal(out, True)
    return out
