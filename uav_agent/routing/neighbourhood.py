"""What a node knows of its neighbourhood from Hellos: link lifetimes, IL, its per-neighbour
list, and the pipe region it adds to a Notify_Source.

Pure functions over a :class:`~uav_agent.routing.base.NodeView` and ``now``.

Decisions:

* A neighbour's position is its Hello position extrapolated to ``now`` from the time the
  Hello was heard: along its Hello velocity, or, for a neighbour announcing a loiter circle
  it flies, along that circle (:func:`~uav_agent.routing.metrics.predict_motion`). That is
  the motion the LLT assumes anyway, so an LLT computed from a 2 s old Hello is the
  Hello-time LLT aged by 2 s (own position and velocity come fresh from ``own_state``).
* LLTs are :func:`~uav_agent.routing.metrics.llt_with_loiter`: a loitering end (own
  ``OwnState.loiter_centre``, a neighbour's ``Hello.loiter_centre``) is predicted along its
  circle, any other on a straight line.
* The LLT of the link an RREQ arrived on uses the RREQ's ``sender_position`` (the
  sender's position when it sent the copy, the freshest there is) and the sender's velocity
  from its last Hello (turned along its circle to that position if it loiters); a sender
  missing from the neighbour table has no known LLT.
* IL (``algorithms.md``): the distinct active links with an endpoint at this node or at a
  live neighbour: the node's own active peers plus the ``link_active`` entries of its
  neighbours' per-neighbour lists, capped at 255 (the Hello's u8).
* A node sends its per-neighbour list when it is on an active route, has an active link
  itself, or hears a neighbour whose list has an active entry (it is next to an active
  node). Entries: every live neighbour (at most 255: active links first, then lowest ids),
  with the LLT of the link to it, its En and IL, and whether the link is active.
* Pipe region (what a route node appends to a Notify_Source): itself (own En, IL), each live
  neighbour (En, IL from its Hello) with the link to it, and, for ``pipe_hops >= 2``, what
  the neighbours' lists announce: their neighbours (En, IL) and the links to them, the
  announced LLT aged by the time since that Hello was heard. ``pipe_hops`` of 0 or 1 give
  the 1-hop part only (a route node always reports its own links); above 2 is the same as 2
  (a Hello carries one hop of lists).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from uav_agent.mesh.hello import NeighbourEntry
from uav_agent.mesh.neighbours import NeighbourRecord
from uav_agent.mesh.routing_packets import PipeLink, PipeNode
from uav_agent.mobility.grid import Vec2
from uav_agent.routing.base import NodeView, OwnState, RoutingParams
from uav_agent.routing.metrics import (
    link_lifetime,
    llt_with_loiter,
    predict_motion,
    velocity_at,
)

MAX_ENTRIES = 255
"""Longest per-neighbour list / pipe list (u8 counts) and highest IL (u8)."""
LLT_WIRE_MAX_S = 6553.5
"""Highest LLT the wire carries (u16 in 0.1 s)."""


def clamp_energy(pct: float) -> float:
    """Energy as the wire carries it: 0..100 %."""
    return min(100.0, max(0.0, pct)) if math.isfinite(pct) else 0.0


def clamp_llt(llt_s: float) -> float:
    """LLT as the wire carries it: 0..6553.5 s."""
    return min(LLT_WIRE_MAX_S, max(0.0, llt_s)) if math.isfinite(llt_s) else 0.0


def distance(a: Vec2, b: Vec2) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def neighbour_motion(rec: NeighbourRecord, now: float) -> tuple[Vec2, Vec2]:
    """The neighbour's Hello position and velocity carried forward to ``now``: along its
    loiter circle if it announces one it flies, else on its Hello velocity."""
    h = rec.hello
    dt = max(0.0, now - rec.heard_at_s)
    if h.loiter_centre is None:
        return (h.position[0] + h.velocity[0] * dt, h.position[1] + h.velocity[1] * dt), h.velocity
    return predict_motion(h.position, h.velocity, h.loiter_centre, h.loiter_radius_m, dt)


def neighbour_position(rec: NeighbourRecord, now: float) -> Vec2:
    """The neighbour's position carried forward to ``now`` (:func:`neighbour_motion`)."""
    return neighbour_motion(rec, now)[0]


def safe_llt(
    p_i: Vec2,
    v_i: Vec2,
    p_j: Vec2,
    v_j: Vec2,
    params: RoutingParams,
    loiter_i: tuple[Vec2 | None, float] = (None, 0.0),
    loiter_j: tuple[Vec2 | None, float] = (None, 0.0),
) -> float:
    """:func:`~uav_agent.routing.metrics.llt_with_loiter` with the routing parameters
    (``loiter_*``: each end's announced circle, centre and radius); 0 for inputs it rejects
    (a link that cannot be assessed is treated as not lasting)."""
    try:
        if loiter_i[0] is None and loiter_j[0] is None:  # the common case, without the detour
            return link_lifetime(p_i, v_i, p_j, v_j, params.radio_range_m, params.llt_cap_s)
        return llt_with_loiter(
            p_i,
            v_i,
            p_j,
            v_j,
            params.radio_range_m,
            params.llt_cap_s,
            centre_i=loiter_i[0],
            loiter_radius_i=loiter_i[1],
            centre_j=loiter_j[0],
            loiter_radius_j=loiter_j[1],
        )
    except ValueError:
        return 0.0


def llt_to(own: OwnState, rec: NeighbourRecord, now: float, params: RoutingParams) -> float:
    """LLT of the link from this node to a neighbour, now."""
    h = rec.hello
    position, velocity = neighbour_motion(rec, now)
    return safe_llt(
        own.position,
        own.velocity,
        position,
        velocity,
        params,
        (own.loiter_centre, own.loiter_radius_m),
        (h.loiter_centre, h.loiter_radius_m),
    )


def arrival_llt(
    own: OwnState, sender_position: Vec2, rec: NeighbourRecord, params: RoutingParams
) -> float:
    """LLT of the link an RREQ arrived on (the sender's fresh position, Hello velocity)."""
    h = rec.hello
    velocity = h.velocity
    if h.loiter_centre is not None:
        velocity = velocity_at(
            h.position, h.velocity, h.loiter_centre, h.loiter_radius_m, sender_position
        )
    return safe_llt(
        own.position,
        own.velocity,
        sender_position,
        velocity,
        params,
        (own.loiter_centre, own.loiter_radius_m),
        (h.loiter_centre, h.loiter_radius_m),
    )


def _key(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a <= b else (b, a)


def interfering_links(node: NodeView, now: float) -> int:
    """IL: distinct active links with an endpoint at this node or a live neighbour."""
    me = node.node_id
    links = {_key(me, p) for p in node.active_peers(now) if p != me}
    for rec in node.neighbours.live(now):
        for e in rec.hello.neighbours:
            if e.link_active and e.node_id != rec.node_id:
                links.add(_key(rec.node_id, e.node_id))
    return min(len(links), MAX_ENTRIES)


def next_to_active(node: NodeView, now: float) -> bool:
    """Whether this node has an active link or hears a neighbour announcing one."""
    if node.active_peers(now):
        return True
    return any(e.link_active for rec in node.neighbours.live(now) for e in rec.hello.neighbours)


def neighbour_entries(
    node: NodeView, now: float, params: RoutingParams
) -> tuple[NeighbourEntry, ...]:
    """The per-neighbour list: every live neighbour with the link's LLT, its En, IL, and
    whether the link is active (at most 255, active first then lowest ids; by id)."""
    own = node.own_state()
    if own is None:
        return ()
    peers = node.active_peers(now)
    entries = [
        NeighbourEntry(
            node_id=rec.node_id,
            llt_s=clamp_llt(llt_to(own, rec, now, params)),
            energy_pct=clamp_energy(rec.hello.energy_pct),
            il=min(rec.hello.il, MAX_ENTRIES),
            link_active=rec.node_id in peers,
        )
        for rec in node.neighbours.live(now)
    ]
    if len(entries) > MAX_ENTRIES:
        entries = sorted(entries, key=lambda e: (not e.link_active, e.node_id))[:MAX_ENTRIES]
    return tuple(sorted(entries, key=lambda e: e.node_id))


def pipe_region(
    node: NodeView, now: float, params: RoutingParams, own_il: int
) -> tuple[list[PipeNode], list[PipeLink]]:
    """This node's contribution to a Notify_Source (see the module docstring)."""
    own = node.own_state()
    if own is None:
        return [], []
    me = node.node_id
    nodes = [PipeNode(me, clamp_energy(own.energy_pct), min(own_il, MAX_ENTRIES))]
    links: list[PipeLink] = []
    for rec in node.neighbours.live(now):
        h = rec.hello
        nodes.append(PipeNode(rec.node_id, clamp_energy(h.energy_pct), min(h.il, MAX_ENTRIES)))
        links.append(PipeLink(me, rec.node_id, clamp_llt(llt_to(own, rec, now, params))))
        if params.pipe_hops < 2:
            continue
        age = max(0.0, now - rec.heard_at_s)
        for e in h.neighbours:
            if e.node_id == rec.node_id:
                continue
            if e.node_id != me:
                nodes.append(
                    PipeNode(e.node_id, clamp_energy(e.energy_pct), min(e.il, MAX_ENTRIES))
                )
            links.append(PipeLink(rec.node_id, e.node_id, clamp_llt(e.llt_s - age)))
    return nodes, links


def live_ids(node: NodeView, now: float) -> Sequence[int]:
    """Ids of the live neighbours, sorted."""
    return [rec.node_id for rec in node.neighbours.live(now)]
