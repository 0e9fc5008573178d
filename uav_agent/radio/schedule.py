"""The distributed TDMA's frame schedule: conflict-free slots, shared by demand.

``algorithms.md`` ("MAC and channel", revised 2026-12-18): no two conflicting nodes (within
``interference_hops``, :func:`uav_agent.radio.tdma.conflict_matrix`) transmit in the same
slot, slots are reused beyond, shares follow demand, and each node with traffic keeps
``control_slots`` a frame. :func:`frame_schedule` builds one frame's schedule in four steps
(``docs/radio.md`` has the arithmetic):

1. **Order.** A maximum cardinality search over the conflict graph of the nodes with
   demand (ties to the lower index). For a chordal graph (a chain's 2-hop conflicts are an
   interval graph) the neighbours a node meets earlier in this order form a clique.
2. **Targets.** ``K_v`` is node ``v`` and its earlier neighbours. Every clique lies in some
   ``K_v`` (take its last member), so keeping each ``K_v`` within the frame is necessary for
   any schedule, and for a chordal graph it is also sufficient. Within those sets the data
   capacity ``slots - control |K_v|`` goes out in proportion to demand (and a few rounds
   hand on what nodes capped at their demand left over).
3. **First fit.** In the order, each node takes the lowest free slots: ``control`` plus the
   whole part of its target. The earlier neighbours of ``v`` hold at most the sum of their
   targets, so ``v`` always finds its own: feasible by construction, on any graph.
4. **Fill.** Slots still free around a node (not held by it or any conflicting node) go to
   the nodes with unmet demand, most unmet first: spatial reuse the targets missed on a
   graph that is not chordal, and the slots the rounding left.

A node's slots are bits of a Python int (bit ``s`` = slot ``s``): a frame is ~91 slots, so
a whole frame's free/blocked arithmetic is one integer operation, and the loops run over the
``k`` nodes with demand only (a handful), never over slots. Deterministic: no random draw,
ties go to the lower index (callers sort nodes by id).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from uav_agent.radio.tdma import conflict_matrix

#: A set whose residual data capacity is below this many slots is full.
FULL_EPS = 1e-9

#: A target within this much of a whole slot counts as the slot (0.4 + 0.4 + 0.2 sums).
TARGET_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class FrameSchedule:
    """One frame's slots: node ``i`` transmits in the slots set in ``masks[i]`` (bit ``s``
    is slot ``s`` of ``slots``); its first ``control`` slots carry control, the rest data."""

    slots: int
    control: int
    masks: tuple[int, ...]

    @property
    def slot_counts(self) -> NDArray[np.int64]:
        """Slots per node, control included."""
        return np.array([m.bit_count() for m in self.masks], dtype=np.int64)

    @property
    def data_slots(self) -> NDArray[np.float64]:
        """Data slots per node: its slots beyond its control slots (0 for a node without)."""
        return np.maximum(0.0, self.slot_counts.astype(np.float64) - self.control)

    def slot_matrix(self) -> NDArray[np.bool_]:
        """``(k, slots)`` bool: node ``i`` transmits in slot ``s``."""
        out = np.zeros((len(self.masks), self.slots), dtype=bool)
        for i, m in enumerate(self.masks):
            out[i] = [(m >> s) & 1 for s in range(self.slots)]
        return out

    def conflicts(self, conflict: npt.ArrayLike) -> list[tuple[int, int]]:
        """Pairs ``i < j`` that conflict and share a slot (empty for a valid schedule)."""
        c = np.asarray(conflict, dtype=bool)
        return [
            (i, j)
            for i, j in zip(*np.nonzero(np.triu(c, 1)), strict=True)
            if self.masks[int(i)] & self.masks[int(j)]
        ]


def whole_slots(slots_per_frame: float) -> int:
    """Whole slots in a frame: 91 of the 91.67 slot times of 0.1 s at 11 Mbit/s and 1.5 kB
    (the fraction is guard time; a slot carries a whole packet)."""
    return max(0, int(np.floor(slots_per_frame + TARGET_EPS)))


def frame_schedule(
    demand: npt.ArrayLike,
    conflict: npt.ArrayLike,
    slots: int,
    control_slots: int,
    *,
    due: Sequence[Sequence[tuple[int, int]]] | None = None,
    passes: int = 1,
) -> FrameSchedule:
    """One frame's conflict-free schedule of ``slots`` whole slots (module docstring).

    ``demand`` is the data slots each node could use this frame (its backlog; a node with
    0 takes no slot at all, control included); ``conflict`` the symmetric ``(k, k)``
    conflict matrix. Node ``i`` gets at most ``control_slots + demand_i`` slots, no two
    conflicting nodes share one, and every node with demand gets its ``control_slots``
    whenever the nodes it conflicts with leave room (always, unless more than
    ``slots / control_slots`` of them conflict pairwise).

    ``due`` (one per node: its demand split by deadline class, ``(class, packets)`` pairs,
    e.g. :meth:`~uav_agent.radio.layer.RadioLayer.due_split`) makes the shares earliest
    deadline first across nodes, as the queue is within one: where a set cannot hold every
    demand, the packets due first take their slots, and only packets of the same class share
    in proportion. None: every packet equally urgent (demand-weighted shares throughout).
    Why (``docs/radio.md``, "Overload"): with shares by demand alone an overloaded chain
    queues at every node of its bottleneck, each up to the hold limit, and a packet that
    crosses six such queues arrives past its TTL; served oldest first, the packets already
    on their way pass, and the queue forms at the bottleneck's entry only.
    """
    d = np.asarray(demand, dtype=np.float64).reshape(-1)
    c = np.asarray(conflict, dtype=bool)
    k = len(d)
    if c.shape != (k, k):
        raise ValueError(f"frame_schedule: conflict must be ({k}, {k}), got {c.shape}")
    if slots < 0 or control_slots < 0:
        raise ValueError(f"frame_schedule: need slots, control_slots >= 0: {slots=}")
    cap = max(0, slots - control_slots)
    want_all = d.tolist()
    masks = [0] * k
    active: list[int] = []
    want: list[float] = []
    for i, x in enumerate(want_all):
        if not (x >= 0 and math.isfinite(x)):
            raise ValueError(f"frame_schedule: demand must be finite and >= 0, got {x}")
        if x > 0:
            active.append(i)
            want.append(float(min(math.floor(x + TARGET_EPS), cap)))
    if slots == 0 or not active:
        return FrameSchedule(slots, control_slots, tuple(masks))
    sub = c if len(active) == k else c[np.ix_(active, active)]
    g = _graph(np.packbits(sub).tobytes(), len(active))
    capacity = [max(0.0, slots - control_slots * len(members)) for members in g.sets]
    first: list[int] | None = None
    if due is None:
        target = _targets(want, g, capacity, float(slots), passes)
    else:
        if len(due) != k:
            raise ValueError(f"frame_schedule: need {k} deadline splits, got {len(due)}")
        split = [sorted((int(c), int(n)) for c, n in due[i]) for i in active]
        for i, pairs in zip(active, split, strict=True):
            total = sum(n for _, n in pairs)
            if total < want_all[i] - TARGET_EPS or any(n < 0 for _, n in pairs):
                raise ValueError(
                    f"frame_schedule: node {i}'s deadline split {pairs} misses its demand"
                )
        first = [pairs[0][0] for pairs in split]
        target = _targets_by_deadline(want, split, g, capacity, float(slots), passes)
    full = (1 << slots) - 1
    nbrs = g.nbrs
    local = [0] * len(active)
    for v in g.order:  # first fit: only earlier neighbours hold slots yet
        blocked = 0
        for u in nbrs[v]:
            blocked |= local[u]
        local[v] = _lowest(full & ~blocked, math.floor(target[v] + TARGET_EPS) + control_slots)
    unmet = [int(w) + control_slots - m.bit_count() for w, m in zip(want, local, strict=True)]
    short = [i for i, u in enumerate(unmet) if u > 0]
    if first is None:
        short.sort(key=lambda i: (-unmet[i], i))
    else:
        short.sort(key=lambda i: (first[i], -unmet[i], i))
    for v in short:
        blocked = local[v]
        for u in nbrs[v]:
            blocked |= local[u]
        local[v] |= _lowest(full & ~blocked, unmet[v])
    for i, m in zip(active, local, strict=True):
        masks[i] = m
    return FrameSchedule(slots, control_slots, tuple(masks))


@dataclass(frozen=True, slots=True)
class _Graph:
    """What a schedule needs of a conflict graph, worked out once per graph."""

    nbrs: tuple[tuple[int, ...], ...]
    """Conflicting nodes of each node, itself excluded."""
    order: tuple[int, ...]
    """Maximum cardinality search order."""
    sets: tuple[tuple[int, ...], ...]
    """``K_v``: ``v`` itself and the conflicting nodes earlier in the order."""
    sets_of: tuple[tuple[int, ...], ...]
    """For each node ``i``, the ``v`` with ``i`` in ``K_v``."""


@functools.lru_cache(maxsize=64)
def _graph(packed: bytes, n: int) -> _Graph:
    """The order and sets of the ``n``-node conflict graph packed in ``packed`` (row-major
    bits of the matrix). Positions barely move in a frame, so the graph of the nodes with
    traffic is usually the last frame's: memoised (a pure function of its arguments)."""
    c = np.unpackbits(np.frombuffer(packed, dtype=np.uint8), count=n * n).reshape(n, n) > 0
    np.fill_diagonal(c, False)
    nbrs = tuple(tuple(np.flatnonzero(row).tolist()) for row in c)
    order = _mcs_order(nbrs)
    rank = [0] * n
    for r, v in enumerate(order):
        rank[v] = r
    sets = tuple((v, *(u for u in nbrs[v] if rank[u] < rank[v])) for v in range(n))
    of: list[list[int]] = [[] for _ in range(n)]
    for v, members in enumerate(sets):
        for u in members:
            of[u].append(v)
    return _Graph(nbrs, tuple(order), sets, tuple(tuple(x) for x in of))


def _mcs_order(nbrs: tuple[tuple[int, ...], ...]) -> list[int]:
    """Maximum cardinality search: repeatedly the unvisited node with the most visited
    neighbours, ties to the lower index. Each node's earlier neighbours form a clique when
    the graph is chordal (the visit order reversed is a perfect elimination order)."""
    n = len(nbrs)
    weight = [0] * n
    left = set(range(n))
    order: list[int] = []
    while left:
        v = min(left, key=lambda i: (-weight[i], i))
        left.remove(v)
        order.append(v)
        for u in nbrs[v]:
            weight[u] += 1
    return order


def _targets_by_deadline(
    want: list[float],
    due: list[list[tuple[int, int]]],
    g: _Graph,
    capacity: list[float],
    slots: float,
    passes: int,
) -> list[float]:
    """Data slots per node, earliest deadline first across nodes: ``due[i]`` splits node
    ``i``'s demand by deadline class (``(class, packets)``, ascending); class by class, the
    nodes with packets in it take them whole where their sets have room, and share it in
    proportion to those packets where not (:func:`_group_targets`). ``capacity`` (each
    set's data slots) is used up in place. A node whose set is full gets nothing in later
    classes, as EDF within its queue would serve its older packets first anyway."""
    classes: dict[int, list[tuple[int, int]]] = {}
    for i, pairs in enumerate(due):
        for c, n in pairs:
            if n > 0:
                classes.setdefault(c, []).append((i, n))
    shares = [0.0] * len(want)
    left = list(want)
    sets_of = g.sets_of
    for c in sorted(classes):
        group = [(i, min(float(n), left[i])) for i, n in classes[c] if left[i] > 0]
        if len(group) == 1:  # the usual case: what _group_targets gives one node, directly
            i, w = group[0]
            x = min(w, min([capacity[v] for v in sets_of[i]]))
            if x > 0:
                shares[i] += x
                left[i] -= x
                for v in sets_of[i]:
                    capacity[v] = max(0.0, capacity[v] - x)
        elif group:
            for i, x in _group_targets(group, g, capacity, slots, passes):
                shares[i] += x
                left[i] = max(0.0, left[i] - x)
    return shares


def _group_targets(
    group: list[tuple[int, float]], g: _Graph, capacity: list[float], slots: float, passes: int
) -> list[tuple[int, float]]:
    """Proportional shares (:func:`_targets`) for the nodes of ``group`` only (``(node,
    demand)``), over the sets they are in, ``capacity`` used up in place.

    Plain Python over those sets (``sum |K_v|`` terms a round): they are a handful of small
    tuples, where a numpy call costs more than the arithmetic it would vectorise.
    """
    sets_of = g.sets_of
    members = [i for i, _ in group]
    want = dict(group)
    touched = sorted({v for i in members for v in sets_of[i]})
    shares = dict.fromkeys(members, 0.0)
    demand = dict(want)
    full_at = FULL_EPS * max(1.0, slots)
    for _ in range(1 + max(0, passes)):
        total = dict.fromkeys(touched, 0.0)
        for i in members:
            for v in sets_of[i]:
                total[v] += demand[i]
        extra = dict.fromkeys(members, 0.0)
        for i in members:
            di = demand[i]
            if di > 0:
                worst = min([capacity[v] / total[v] for v in sets_of[i]])
                extra[i] = di if worst >= 1.0 else di * worst
        if not any(extra.values()):
            break
        used = dict.fromkeys(touched, 0.0)
        for i in members:
            for v in sets_of[i]:
                used[v] += extra[i]
        for v in touched:
            capacity[v] = max(0.0, capacity[v] - used[v])
        done = True
        for i in members:
            shares[i] += extra[i]
            # A node in a full set can get nothing more: its unmet demand leaves the
            # residual, else it would dilute the leftovers of its other sets.
            if any([capacity[v] <= full_at for v in sets_of[i]]):
                demand[i] = 0.0
            else:
                demand[i] = max(0.0, want[i] - shares[i])
                done = done and demand[i] == 0.0
        if done:
            break
    return [(i, shares[i]) for i in members]


def _targets(
    want: list[float], g: _Graph, capacity: list[float], slots: float, passes: int
) -> list[float]:
    """Data slots per node in proportion to demand within every set ``K_v``:
    ``x_i = min(d_i, d_i min_{v: i in K_v} S_v / D_v)`` with ``S_v`` the set's data
    capacity (``capacity[v]``, at most ``slots - control |K_v|``, used up in place) and
    ``D_v`` the demand of ``K_v``; then up to ``passes`` rounds on the residual capacities
    and the residual demand of the nodes in no full set. Every ``K_v`` sums to at most
    ``S_v``. (:func:`_group_targets` over every node with demand.)
    """
    shares = [0.0] * len(want)
    group = [(i, w) for i, w in enumerate(want) if w > 0]
    for i, x in _group_targets(group, g, capacity, slots, passes):
        shares[i] = x
    return shares


def _lowest(free: int, count: int) -> int:
    """The ``count`` lowest set bits of ``free`` (all of them if it has fewer)."""
    if count <= 0 or not free:
        return 0
    low = free & -free
    run = (low << count) - low  # ``count`` bits from the lowest free one: the usual case
    if free & run == run:
        return run
    if free.bit_count() <= count:
        return free
    lo, hi = count, free.bit_length()  # the prefix of ``lo`` bits holds >= count set bits
    while lo < hi:
        mid = (lo + hi) // 2
        if (free & ((1 << mid) - 1)).bit_count() >= count:
            hi = mid
        else:
            lo = mid + 1
    return free & ((1 << lo) - 1)


def frame_shares(
    transmitters: npt.ArrayLike,
    listeners: npt.ArrayLike,
    demand: npt.ArrayLike,
    radius_m: float,
    *,
    slots_per_frame: float,
    control_slots: int,
    hops: int,
    due: Sequence[Sequence[tuple[int, int]]] | None = None,
) -> NDArray[np.float64]:
    """The data slots of each transmitter this frame: the radio model's TDMA, one code for
    the in-process engine and the SITL channel emulator.

    ``transmitters`` are the positions of the nodes with demand (``demand`` packets queued
    each), ``listeners`` those of the other nodes a data frame can be meant for (the BS);
    two transmitters conflict when they are within ``hops`` hops of each other through
    transmitters and listeners (:func:`~uav_agent.radio.tdma.conflict_matrix`). A node
    that neither sends nor receives data relays no conflict: a collision at a node that
    is receiving nothing harms no data (``docs/radio.md``, "Slots and contention").
    ``due``: each transmitter's demand split by deadline class, for shares earliest
    deadline first (:func:`frame_schedule`).
    """
    tx = np.asarray(transmitters, dtype=np.float64).reshape(-1, 2)
    rx = np.asarray(listeners, dtype=np.float64).reshape(-1, 2)
    conflict = conflict_matrix(tx, np.concatenate([tx, rx]), radius_m, hops=hops)
    schedule = frame_schedule(
        demand, conflict, whole_slots(slots_per_frame), control_slots, due=due
    )
    return schedule.data_slots
