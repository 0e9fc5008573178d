"""Loopless paths fewest hops first (Yen's algorithm), over plain adjacency lists.

The same sequence, path for path, as ``networkx.shortest_simple_paths(G, s, t)`` without
weights (networkx 3.x: bidirectional BFS spurs, ties by neighbour order and push order);
``tests/uav_agent/test_k_paths.py`` holds it to that on random graphs. Two reasons to own it:

- speed: networkx filters every neighbour through nested generator closures for the
  ignored nodes and edges; a Pipe repair asks for up to ``max_pipe_routes`` paths of a
  30-node pipe many times a run, and this spent most of that time in those closures;
- results that do not move when networkx changes its implementation (CI installs the
  newest release pyproject.toml allows, and the order decides which routes are kept).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Hashable, Iterator, Mapping, Sequence
from typing import TypeVar

__all__ = ["shortest_simple_paths"]

N = TypeVar("N", bound=Hashable)


def shortest_simple_paths(
    adjacency: Mapping[N, Sequence[N]], source: N, target: N, max_hops: int | None = None
) -> Iterator[list[N]]:
    """Every simple path from ``source`` to ``target`` of an undirected graph, fewest hops
    first; with ``max_hops``, only those of at most that many hops. ``adjacency[v]`` lists
    ``v``'s neighbours in the graph's order (each edge listed at both ends). The caller stops
    iterating when it has enough.

    ``max_hops`` is networkx's sequence cut where it passes the bound, found for less: a
    spur that cannot stay within it is not searched to its end and never queued (the order
    of what is queued does not change: it depends only on the costs and the push order).

    Raises:
        KeyError: ``source`` or ``target`` is not in ``adjacency``.
    """
    if source not in adjacency or target not in adjacency:
        raise KeyError(f"shortest_simple_paths: {source!r} or {target!r} not in the graph")
    # The prefix tree of the paths found so far: a prefix -> the nodes that follow it. Yen
    # ignores the edge after the spur root of every found path sharing the root.
    following: dict[tuple[N, ...], set[N]] = {}
    buffer: list[tuple[int, int, list[N]]] = []
    queued: set[tuple[N, ...]] = set()
    counter = itertools.count()

    def push(cost: int, path: list[N]) -> None:
        key = tuple(path)
        if key not in queued:
            heapq.heappush(buffer, (cost, next(counter), path))
            queued.add(key)

    first = _spur(adjacency, source, target, set(), set(), max_hops)
    if first is not None:
        push(len(first), first)
    while buffer:
        _, _, path = heapq.heappop(buffer)
        key = tuple(path)
        queued.remove(key)
        yield path
        for i in range(1, len(path)):
            following.setdefault(key[:i], set()).add(path[i])
        ignore_nodes: set[N] = set()
        ignore_edges: set[tuple[N, N]] = set()
        for i in range(1, len(path)):
            u = path[i - 1]
            for v in following[key[:i]]:
                ignore_edges.add((u, v))
                ignore_edges.add((v, u))
            # The spur from path[i - 1] may take (max_hops - (i - 1)) hops.
            bound = None if max_hops is None else max_hops - i + 1
            spur = _spur(adjacency, u, target, ignore_nodes, ignore_edges, bound)
            if spur is not None:
                # networkx's cost: the root's node count plus the spur's (its order).
                push(i + len(spur), path[: i - 1] + spur)
            ignore_nodes.add(u)


def _spur(
    adjacency: Mapping[N, Sequence[N]],
    source: N,
    target: N,
    ignore_nodes: set[N],
    ignore_edges: set[tuple[N, N]],
    max_hops: int | None,
) -> list[N] | None:
    """A fewest-hop path avoiding ``ignore_nodes`` and ``ignore_edges`` (both orientations
    present), by networkx's bidirectional BFS; None when there is none within ``max_hops``.

    The BFS gives up before the level that would take its two searches past ``max_hops``
    together: a meeting found with ``f`` forward and ``r`` reverse levels done is a path of
    exactly ``f + r`` hops (none was found at ``f + r - 1``), so it finds the same path as an
    unbounded search whenever that path is within the bound."""
    if source in ignore_nodes or target in ignore_nodes:
        return None
    if source == target:
        return [source]
    pred: dict[N, N | None] = {source: None}
    succ: dict[N, N | None] = {target: None}
    forward = [source]
    reverse = [target]
    meet: N | None = None
    levels = 0
    while forward and reverse and meet is None:
        if max_hops is not None and levels >= max_hops:
            return None
        levels += 1
        if len(forward) <= len(reverse):
            forward, meet = _expand(adjacency, forward, pred, succ, ignore_nodes, ignore_edges)
        else:
            reverse, meet = _expand(adjacency, reverse, succ, pred, ignore_nodes, ignore_edges)
    if meet is None:
        return None
    path: list[N] = []
    node: N | None = meet
    while node is not None:
        path.append(node)
        node = succ[node]
    node = pred[path[0]]
    while node is not None:
        path.insert(0, node)
        node = pred[node]
    return path


def _expand(
    adjacency: Mapping[N, Sequence[N]],
    level: list[N],
    seen: dict[N, N | None],
    other: dict[N, N | None],
    ignore_nodes: set[N],
    ignore_edges: set[tuple[N, N]],
) -> tuple[list[N], N | None]:
    """One BFS level of one side (``seen``: its parents), in neighbour order: the next
    level, and the first node the other side has seen (None: they have not met)."""
    nxt: list[N] = []
    for v in level:
        for w in adjacency[v]:
            if w in ignore_nodes or (v, w) in ignore_edges:
                continue
            if w not in seen:
                seen[w] = v
                nxt.append(w)
            if w in other:
                return nxt, w
    return nxt, None
