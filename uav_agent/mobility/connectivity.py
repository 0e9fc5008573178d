"""Connectivity terms of BS-CAP: weighted degree, the alpha weight and BS-connectivity.

All distances are metres; ``radio_range_m`` is R. "Within R" means ``d <= R`` throughout,
the unit-disk model's closed disk.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uav_agent.mobility.grid import Vec2
from uav_agent.mobility.records import NeighbourView, OracleView, PlannedView


def _points(points: Sequence[Vec2]) -> NDArray[np.float64]:
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)


def _distances(a: Sequence[Vec2], b: Sequence[Vec2]) -> NDArray[np.float64]:
    """Pairwise distances, shape ``(len(a), len(b))``."""
    pa, pb = _points(a), _points(b)
    diff = pa[:, None, :] - pb[None, :, :]
    return np.asarray(np.hypot(diff[..., 0], diff[..., 1]), dtype=np.float64)


def link_weight(
    d: NDArray[np.float64] | float, radio_range_m: float, full_fraction: float = 0.6
) -> NDArray[np.float64]:
    """w(d): 1 for d <= f R, falling linearly to 0 at R, 0 beyond (f = ``full_fraction``).

    With f = 0.6 the ramp is BS-CAP's 2.5 (1 - d / R).
    """
    d_arr = np.asarray(d, dtype=np.float64)
    ramp = (1.0 - d_arr / radio_range_m) / (1.0 - full_fraction)
    full = d_arr <= full_fraction * radio_range_m
    return np.where(full, 1.0, np.where(d_arr <= radio_range_m, ramp, 0.0))


def weighted_degree(
    candidates: Sequence[Vec2],
    planned: Sequence[Vec2],
    radio_range_m: float,
    full_fraction: float = 0.6,
) -> NDArray[np.float64]:
    """deg at each candidate: sum over neighbours of w(distance to their planned point)."""
    if len(planned) == 0:
        return np.zeros(len(candidates), dtype=np.float64)
    w = link_weight(_distances(candidates, planned), radio_range_m, full_fraction)
    return np.asarray(w.sum(axis=1), dtype=np.float64)


def alpha_weight(deg: float, beta: float) -> float:
    """alpha(deg): deg/beta up to beta, 1 up to 3, falling to 1/3 at 5, 1/3 beyond.

    The branches are tested in order, so with beta >= 3 the ramp runs up to beta.
    """
    if beta <= 0:
        raise ValueError("alpha_weight: beta must be positive")
    if deg <= beta:
        return deg / beta
    if deg <= 3.0:
        return 1.0
    if deg <= 5.0:
        return 1.0 - (deg - 3.0) / 3.0
    return 1.0 / 3.0


def local_bs_connected(
    candidates: Sequence[Vec2],
    neighbours: Sequence[NeighbourView],
    bs_position: Vec2,
    radio_range_m: float,
) -> NDArray[np.bool_]:
    """Local rule: within R of the BS, or of the planned point of a neighbour with a route.

    "Planned point" is the neighbour's announced next waypoint (its position if it
    announces none); "with a route" means a finite announced hop count.
    """
    near_bs = _distances(candidates, [bs_position])[:, 0] <= radio_range_m
    routed = [nb.planned_position for nb in neighbours if nb.hop_count is not None]
    if not routed:
        return near_bs
    near_routed = np.any(_distances(candidates, routed) <= radio_range_m, axis=1)
    return np.asarray(near_bs | near_routed, dtype=np.bool_)


def distributed_bs_connected(
    candidates: Sequence[Vec2],
    neighbours: Sequence[NeighbourView],
    bs_position: Vec2,
    radio_range_m: float,
    range_fraction: float = 1.0,
) -> NDArray[np.bool_]:
    """Distributed rule: within R of the BS, or within ``range_fraction`` R of the planned
    point of a neighbour whose planned route counts (``planned_hop_count`` set: announced,
    fresh, not resting on the deciding UAV; the neighbour table decides that when it builds
    the views) or of a planned point a neighbour lists two hops out (``planned_beyond``).
    The BS does not move; the planned points are up to a Hello old, hence the margin."""
    near_bs = _distances(candidates, [bs_position])[:, 0] <= radio_range_m
    radio_range_m *= range_fraction
    planned = [nb.planned_position for nb in neighbours if nb.planned_hop_count is not None]
    for nb in neighbours:  # two hops of the planned graph, from the neighbours' lists
        planned.extend(nb.planned_beyond)
    if not planned:
        return near_bs
    near = np.any(_distances(candidates, planned) <= radio_range_m, axis=1)
    return np.asarray(near_bs | near, dtype=np.bool_)


def degree_and_local_bs_connected(
    candidates: Sequence[Vec2],
    neighbours: Sequence[NeighbourView],
    bs_position: Vec2,
    radio_range_m: float,
    full_fraction: float = 0.6,
) -> tuple[list[float], list[bool]]:
    """``weighted_degree`` (over the neighbours' planned points) and ``local_bs_connected``
    at each candidate, as lists, from one distance matrix (bitwise their values).

    Both measure the same candidate-to-planned-point distances (plus the BS's), so one
    ``hypot`` over ``[*planned, bs]`` gives every distance either needs, element for element
    the same floats; the weights are then summed exactly as ``weighted_degree`` sums them.
    BS-CAP calls this with five candidates and a few neighbours: numpy's per-call overhead
    is the cost, hence one matrix instead of three.
    """
    planned = [nb.planned_position for nb in neighbours]
    n, k = len(candidates), len(planned)
    # One flat conversion (np.array of a list of pairs walks nested sequences: slower).
    flat = itertools.chain.from_iterable([*candidates, *planned, bs_position])
    pts = np.fromiter(flat, np.float64, 2 * (n + k + 1)).reshape(-1, 2)
    diff = pts[:n, None, :] - pts[None, n:, :]  # as _distances(candidates, [*planned, bs])
    d = np.hypot(diff[..., 0], diff[..., 1])
    deg: list[float]
    if k:
        # d[:, :k] is a strided view; link_weight's np.where makes a fresh C-ordered array,
        # so the row sums run over the same layout as weighted_degree's.
        deg = link_weight(d[:, :k], radio_range_m, full_fraction).sum(axis=1).tolist()
    else:
        deg = [0.0] * n
    near: list[list[bool]] = (d <= radio_range_m).tolist()
    routed = [j for j, nb in enumerate(neighbours) if nb.hop_count is not None]
    connected = [row[k] or any(row[j] for j in routed) for row in near]
    return deg, connected


def _oracle_others(oracle: OracleView | PlannedView, own_id: int) -> list[Vec2]:
    """Every other UAV's next waypoint, in node order (the deciding UAV's own is left out)."""
    return [p for node, p in sorted(oracle.next_waypoints.items()) if node != own_id]


def _in_bs_component(
    candidates: Sequence[Vec2], others: Sequence[Vec2], bs_position: Vec2, radio_range_m: float
) -> NDArray[np.bool_]:
    hops = bs_hops(others, bs_position, radio_range_m)
    component = [bs_position, *(p for p, h in zip(others, hops, strict=True) if h is not None)]
    return np.asarray(
        np.any(_distances(candidates, component) <= radio_range_m, axis=1), dtype=np.bool_
    )


def oracle_bs_connected(
    candidates: Sequence[Vec2],
    own_id: int,
    oracle: OracleView | PlannedView,
    bs_position: Vec2,
    radio_range_m: float,
) -> NDArray[np.bool_]:
    """ORACLE rule (global knowledge, as in the BS-CAP authors' code; for comparison only).

    Builds the unit-disk graph over the BS and every other UAV's next waypoint, finds the
    BS's connected component, and calls a candidate connected if it lies within R of any
    member of that component (the BS included).
    """
    return _in_bs_component(candidates, _oracle_others(oracle, own_id), bs_position, radio_range_m)


def oracle_degree_and_bs_connected(
    candidates: Sequence[Vec2],
    own_id: int,
    oracle: OracleView | PlannedView,
    bs_position: Vec2,
    radio_range_m: float,
    full_fraction: float = 0.6,
) -> tuple[list[float], list[bool]]:
    """The ORACLE rule's degree and :func:`oracle_bs_connected` at each candidate, as lists,
    from one pass over the oracle's view. The degree is ``weighted_degree`` over every other
    UAV's next waypoint and the BS, as the BS-CAP authors' code computes it (their Hello
    channel reaches everybody)."""
    others = _oracle_others(oracle, own_id)
    planned = [*others, bs_position]
    degree: list[float] = weighted_degree(
        candidates, planned, radio_range_m, full_fraction
    ).tolist()
    connected: list[bool] = _in_bs_component(
        candidates, others, bs_position, radio_range_m
    ).tolist()
    return degree, connected


def bs_hops(points: Sequence[Vec2], bs_position: Vec2, radio_range_m: float) -> list[int | None]:
    """Hop count to the BS of each point over the unit-disk graph of the BS and ``points``
    (None: not in the BS's component). Breadth first, one vectorised level at a time."""
    nodes = [bs_position, *points]
    adj = _distances(nodes, nodes) <= radio_range_m
    level = np.full(len(nodes), -1, dtype=np.int64)
    level[0] = 0
    frontier = np.zeros(len(nodes), dtype=np.bool_)
    frontier[0] = True
    depth = 0
    while frontier.any():
        depth += 1
        new = adj[frontier].any(axis=0) & (level < 0)
        level[new] = depth
        frontier = new
    return [None if h < 0 else int(h) for h in level[1:].tolist()]
