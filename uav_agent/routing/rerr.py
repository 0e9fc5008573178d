"""How a RERR names the flows it reports (the Rerr packet's fields, as used here).

The destination of every flow is the BS, so the BS id says nothing; each
:class:`~uav_agent.mesh.routing_packets.Unreachable` entry instead names a flow:

* ``destination_id`` = the flow id (its source's id);
* ``seq`` low 31 bits = the route id the reporter held (AODV: the answered RREQ id; Pipe:
  the RouteSetup's setup id), so a report about an old route cannot tear down a newer one;
* ``seq`` bit 31 = the reporter leaves the route for low energy (Pipe's energy rule), not
  a link break; the source records the break as ``energy`` instead of ``rerr``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from uav_agent.mesh.routing_packets import MAX_IDS, Rerr, Unreachable

ENERGY_FLAG = 1 << 31
ROUTE_ID_MASK = ENERGY_FLAG - 1


@dataclass(frozen=True, slots=True)
class FlowError:
    """One reported flow."""

    flow_id: int
    route_id: int
    energy: bool


def route_id_of(route_id: int) -> int:
    """A route id as a RERR carries it (31 bits)."""
    return route_id & ROUTE_ID_MASK


def make_rerrs(reporter: int, errors: Iterable[FlowError]) -> list[Rerr]:
    """RERRs reporting ``errors`` (at most 255 entries each; by flow id)."""
    entries = [
        Unreachable(e.flow_id, route_id_of(e.route_id) | (ENERGY_FLAG if e.energy else 0))
        for e in sorted(errors, key=lambda e: e.flow_id)
    ]
    return [
        Rerr(reporter, tuple(entries[i : i + MAX_IDS])) for i in range(0, len(entries), MAX_IDS)
    ]


def flow_errors(rerr: Rerr) -> list[FlowError]:
    """The flows a RERR reports."""
    return [
        FlowError(u.destination_id, u.seq & ROUTE_ID_MASK, bool(u.seq & ENERGY_FLAG))
        for u in rerr.unreachable
    ]
