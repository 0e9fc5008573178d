"""The pipe: topology around an active route, from Notify_Source, as a networkx graph; and
the route metrics and route search over it.

Two halves:

* :func:`extend_notify`: what each route node does to a Notify_Source on its way to the
  source: add its region (:func:`~uav_agent.routing.neighbourhood.pipe_region`),
  deduplicate and truncate deterministically to the wire's 255 nodes and 255 links.
* :class:`PipeSnapshot`: what the source keeps of the latest Notify_Source (plus its own
  fresh neighbourhood), from which it builds graphs at any later time.

Decisions:

* Deduplication: a node's own report of itself replaces any earlier entry for it (nobody
  knows its energy and IL better); otherwise the first entry for a node stays. A link
  reported more than once keeps the smallest LLT: every report predicts the same break,
  and the pessimistic one does not hide a link that is about to go.
* Truncation at 255: route nodes first (route order), then the others by id; links with
  both ends on the route first, then one end, then none, each by (a, b).
* Aging: a link's LLT is turned into a predicted break time, ``send_time + LLT`` (clocks
  are GPS-synchronised; a send time in the future counts as now), so a graph built at
  ``now`` has ``LLT = break time - now``; links with no time left are not in the graph.
* A snapshot is rebuilt from each Notify_Source (nothing carries over from the previous
  one), so a pessimistic stale estimate lasts one notify period at most.
* Route search: the graph is first pruned to what eqs. 2 and 3 allow (links with
  ``LLT > TTL``, nodes with ``En > En_th + delta_e``); every simple path of the pruned
  graph is then admissible, and :func:`~uav_agent.routing.metrics.pipe_routes` with
  ``HC_min`` taken there cannot be crowded out by paths through nodes that fail eq. 3.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Collection, Iterable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import networkx as nx

from uav_agent.mesh.routing_packets import NotifySource, PipeLink, PipeNode
from uav_agent.routing.metrics import (
    CandidateRoute,
    PipeCostParams,
    RouteMetrics,
    pipe_routes,
    select_route,
)
from uav_agent.routing.neighbourhood import MAX_ENTRIES, clamp_llt

LinkKey = tuple[int, int]
Path = tuple[int, ...]


def link_key(a: int, b: int) -> LinkKey:
    """An undirected link's key: smaller id first."""
    return (a, b) if a <= b else (b, a)


def _merge_links(links: Iterable[PipeLink]) -> dict[LinkKey, PipeLink]:
    merged: dict[LinkKey, PipeLink] = {}
    for link in links:
        if link.a == link.b:
            continue
        key = link_key(link.a, link.b)
        old = merged.get(key)
        if old is None or link.llt_s < old.llt_s:
            merged[key] = PipeLink(key[0], key[1], link.llt_s)
    return merged


def _truncate_nodes(nodes: dict[int, PipeNode], route: Path) -> tuple[PipeNode, ...]:
    order = {n: i for i, n in enumerate(route)}
    ids = sorted(nodes, key=lambda n: (0, order[n]) if n in order else (1, n))
    return tuple(nodes[n] for n in ids[:MAX_ENTRIES])


def _truncate_links(links: dict[LinkKey, PipeLink], route: Path) -> tuple[PipeLink, ...]:
    on = set(route)
    keys = sorted(links, key=lambda k: (-((k[0] in on) + (k[1] in on)), k))
    return tuple(links[k] for k in keys[:MAX_ENTRIES])


def extend_notify(
    notify: NotifySource, self_id: int, nodes: Iterable[PipeNode], links: Iterable[PipeLink]
) -> NotifySource:
    """``notify`` with ``self_id``'s region added, deduplicated and truncated."""
    merged: dict[int, PipeNode] = {}
    for n in notify.nodes:
        merged.setdefault(n.node_id, n)
    for n in nodes:
        if n.node_id == self_id:
            merged[self_id] = n
        else:
            merged.setdefault(n.node_id, n)
    link_map = _merge_links((*notify.links, *links))
    return replace(
        notify,
        nodes=_truncate_nodes(merged, notify.route),
        links=_truncate_links(link_map, notify.route),
    )


@dataclass(frozen=True, slots=True)
class PipeSnapshot:
    """The pipe as the source last heard it: node (En, IL) and link break times."""

    nodes: dict[int, tuple[float, int]]
    """id -> (En percent, IL)."""
    breaks: dict[LinkKey, float]
    """link -> predicted break time (absolute seconds)."""

    @classmethod
    def from_notify(
        cls,
        notify: NotifySource,
        now: float,
        own_id: int,
        own_nodes: Iterable[PipeNode],
        own_links: Iterable[PipeLink],
    ) -> PipeSnapshot:
        """The Notify_Source's pipe with the source's own region (reported at ``now``)."""
        sent = min(notify.send_time_s, now)
        nodes: dict[int, tuple[float, int]] = {}
        for n in notify.nodes:
            nodes.setdefault(n.node_id, (n.energy_pct, n.il))
        for n in own_nodes:
            if n.node_id == own_id:
                nodes[own_id] = (n.energy_pct, n.il)
            else:
                nodes.setdefault(n.node_id, (n.energy_pct, n.il))
        breaks: dict[LinkKey, float] = {}
        for at, links in ((sent, notify.links), (now, own_links)):
            for link in links:
                if link.a == link.b:
                    continue
                key = link_key(link.a, link.b)
                t = at + link.llt_s
                breaks[key] = min(t, breaks.get(key, math.inf))
        return cls(nodes, breaks)

    def graph(
        self,
        now: float,
        cost: PipeCostParams | None = None,
        *,
        without_nodes: Collection[int] = (),
        without_links: Collection[LinkKey] = (),
    ) -> nx.Graph:
        """The pipe at ``now``: nodes with ``en``/``il``, links with ``llt`` (> 0 s left).

        With ``cost``, pruned to what eqs. 2 and 3 admit (``llt > TTL``, ``en > En_th +
        delta_e``). Links to nodes without a state (truncated away) are left out.
        """
        import networkx as nx  # lazily: most agents never build a pipe

        g = nx.Graph()
        for n, (en, il) in sorted(self.nodes.items()):
            if n in without_nodes or (cost is not None and en <= cost.en_min_pct):
                continue
            g.add_node(n, en=en, il=il)
        floor = 0.0 if cost is None else cost.ttl_s
        for (a, b), t in sorted(self.breaks.items()):
            llt = t - now
            if llt <= floor or (a, b) in without_links:
                continue
            if a in g and b in g:
                g.add_edge(a, b, llt=llt)
        return g


def route_metrics_in(graph: nx.Graph, route: Path) -> RouteMetrics:
    """HC, IL, RLT, En of ``route`` in ``graph``; a missing link has LLT 0 and a missing
    node En 0 and IL 0 (the pipe no longer vouches for them)."""
    il = 0
    en = math.inf
    for n in route:
        if n in graph:
            il += int(graph.nodes[n]["il"])
            en = min(en, float(graph.nodes[n]["en"]))
        else:
            en = 0.0
    rlt = math.inf
    for a, b in itertools.pairwise(route):
        rlt = min(rlt, float(graph.edges[a, b]["llt"]) if graph.has_edge(a, b) else 0.0)
    return RouteMetrics(
        hop_count=len(route) - 1,
        il=il,
        rlt_s=clamp_llt(rlt),
        en_pct=0.0 if math.isinf(en) else en,
    )


def best_route(
    admissible: nx.Graph,
    source: int,
    dest: int,
    cost: PipeCostParams,
    limit: int | None = None,
) -> tuple[CandidateRoute | None, dict[Path, float]]:
    """The least-cost route of the (pruned) pipe, by eq. 4 over the routes with
    ``HC <= HC_min + hc_slack`` (at most ``limit`` of them, fewest hops first; see
    :func:`~uav_agent.routing.metrics.pipe_routes`); None when the pipe joins no route."""
    if source == dest or source not in admissible or dest not in admissible:
        return None, {}
    paths = pipe_routes(admissible, source, dest, cost.hc_slack, limit)
    candidates = [CandidateRoute(p, route_metrics_in(admissible, p)) for p in paths]
    return select_route(candidates, cost)


def shortest_hops(graph: nx.Graph, source: int, dest: int) -> int | None:
    """BFS hop distance in ``graph``, or None when not joined."""
    import networkx as nx  # lazily: most agents never build a pipe

    if source not in graph or dest not in graph:
        return None
    try:
        return int(nx.shortest_path_length(graph, source, dest))
    except nx.NetworkXNoPath:
        return None
