"""Demand-based distributed TDMA (``algorithms.md``, "MAC and channel"), as numpy functions.

A frame of ``frame_s`` holds :func:`slots_per_frame` data slots of one packet each. Nodes
within ``hops`` (2) hops in the unit-disk graph contend for the same slots
(:func:`conflict_matrix`); beyond that, slots are reused. Within contention, capacity goes
to the nodes with traffic in proportion to their backlog, after each keeps its control
slots (:func:`demand_shares`). See ``docs/radio.md`` for the rule and why it is feasible.

Only the nodes with traffic (``k``, a handful) enter the matrices; the live nodes that can
relay interference (``m``, the whole swarm) appear as a ``k x m`` distance matrix, never
``m x m`` for the default 2 hops.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

#: A contention set whose residual capacity is below this fraction of a frame is full.
FULL_EPS = 1e-9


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


def demand_shares(
    backlog: npt.ArrayLike,
    conflict: npt.ArrayLike,
    slots: float,
    control_slots: int,
    *,
    passes: int = 4,
) -> NDArray[np.float64]:
    """Data slots per node this frame, proportional to backlog within contention.

    ``C_j`` is the row ``j`` of ``conflict`` restricted to nodes with backlog; its data
    capacity is ``S_j = max(0, slots - control_slots * |C_j|)``. Node ``i`` gets
    ``min(b_i, b_i * min_{j in C_i} S_j / B_j)`` with ``B_j = sum_{l in C_j} b_l``: every
    ``C_j`` then sums to ``<= S_j``. Up to ``passes`` further rounds apply the same rule to
    the residual capacities and the residual backlogs of the nodes in no full set, handing
    on what nodes capped at their backlog left. A node with zero backlog gets 0.
    """
    b = np.asarray(backlog, dtype=np.float64).reshape(-1)
    c = np.asarray(conflict, dtype=bool)
    k = len(b)
    if c.shape != (k, k):
        raise ValueError(f"demand_shares: conflict must be ({k}, {k}), got {c.shape}")
    if np.any(b < 0):
        raise ValueError("demand_shares: backlog must be >= 0")
    active = b > 0
    # Contention sets over the nodes with traffic only: an idle node keeps no slots.
    sets = c & active[None, :]
    sets[np.arange(k), np.arange(k)] = active
    capacity = np.maximum(0.0, slots - control_slots * sets.sum(axis=1))
    shares = np.zeros(k)
    demand = b.copy()
    for _ in range(1 + max(0, passes)):
        extra = _proportional(demand, sets, capacity)
        if not np.any(extra > 0):
            break
        shares += extra
        # Residual of every set, clipped against rounding so it never goes negative.
        capacity = np.maximum(0.0, capacity - sets.astype(np.float64) @ extra)
        # A node in a full set can get nothing more; its unmet backlog must not dilute
        # the leftovers of its other sets, so it leaves the residual demand.
        full = capacity <= FULL_EPS * max(1.0, slots)
        held = (sets & full[None, :]).any(axis=1)
        demand = np.where(held, 0.0, np.maximum(0.0, b - shares))
    return shares


def _proportional(
    demand: NDArray[np.float64], sets: NDArray[np.bool_], capacity: NDArray[np.float64]
) -> NDArray[np.float64]:
    """One round of the rule: ``min(d_i, d_i * min_{j in C_i} S_j / D_j)``."""
    total = sets.astype(np.float64) @ demand  # D_j = sum over C_j
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio: NDArray[Any] = np.where(total > 0, capacity / total, np.inf)
    # sets is symmetric, so "j in C_i" is row i as well.
    worst = np.where(sets, ratio[None, :], np.inf).min(axis=1, initial=np.inf)
    return np.asarray(np.minimum(demand, demand * np.where(np.isfinite(worst), worst, 0.0)))
