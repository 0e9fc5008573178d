"""Per-flow route entries with expiry, and AODV's reverse routes (sans-IO, ``now`` passed in).

A node holds at most one entry per flow (the flow id is the source's id; the destination is
always the BS). An entry says where the flow's data goes next (``next_hop``; None at the BS,
where data is delivered) and where it came from (``prev_hop``, the way RERRs and
Notify_Source travel upstream). ``route_id`` names the route the entry belongs to: the
answered RREQ's id under AODV, the RouteSetup's ``setup_id`` under Pipe; a RERR carries it so
that a report about an old route cannot tear down a newer one.

Expiry follows the neighbour table's convention: an entry is live while
``now < expires_at_s``; queries see only live entries, and :meth:`RouteTable.pop_expired`
removes the others (the owner reports them), so a late timer cannot revive a dead entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from uav_agent.values import fast_frozen_init


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class RouteEntry:
    """One flow's route at one node."""

    flow_id: int
    next_hop: int | None
    """Toward the BS; None at the BS itself."""
    prev_hop: int | None
    """Toward the source; None at the source."""
    route: tuple[int, ...]
    """The whole route (source first, BS last) when known, else ``()``."""
    route_id: int
    expires_at_s: float

    @property
    def is_relay_hop(self) -> bool:
        """An intermediate node of the route (neither source nor BS)."""
        return self.next_hop is not None and self.prev_hop is not None


class RouteTable:
    """Route entries by flow id, each lapsing ``lifetime_s`` after its last refresh."""

    def __init__(self, lifetime_s: float) -> None:
        self.lifetime_s = lifetime_s
        self._entries: dict[int, RouteEntry] = {}

    def install(
        self,
        now: float,
        flow_id: int,
        next_hop: int | None,
        prev_hop: int | None,
        route: tuple[int, ...],
        route_id: int,
    ) -> tuple[RouteEntry, RouteEntry | None]:
        """Set the flow's entry (live until ``now + lifetime_s``); return it and the entry it
        replaced (live or not), if any."""
        old = self._entries.get(flow_id)
        entry = RouteEntry(flow_id, next_hop, prev_hop, route, route_id, now + self.lifetime_s)
        self._entries[flow_id] = entry
        return entry, old

    def get(self, flow_id: int, now: float) -> RouteEntry | None:
        """The flow's live entry, or None."""
        entry = self._entries.get(flow_id)
        return entry if entry is not None and now < entry.expires_at_s else None

    def refresh(self, flow_id: int, now: float) -> bool:
        """Restart a live entry's lifetime (traffic of the flow); False if there is none."""
        entry = self.get(flow_id, now)
        if entry is None:
            return False
        expires = now + self.lifetime_s
        if entry.expires_at_s != expires:  # every burst of a frame refreshes at the same now
            # The constructor, not dataclasses.replace: this runs for each data burst heard.
            self._entries[flow_id] = RouteEntry(
                entry.flow_id, entry.next_hop, entry.prev_hop, entry.route, entry.route_id, expires
            )
        return True

    def remove(self, flow_id: int) -> RouteEntry | None:
        """Drop the flow's entry (live or not); return it."""
        return self._entries.pop(flow_id, None)

    def live(self, now: float) -> list[RouteEntry]:
        """Live entries, by flow id."""
        return [e for _, e in sorted(self._entries.items()) if now < e.expires_at_s]

    def via(self, next_hop: int, now: float) -> list[RouteEntry]:
        """Live entries whose next hop is ``next_hop``, by flow id."""
        return [e for e in self.live(now) if e.next_hop == next_hop]

    def pop_expired(self, now: float) -> list[RouteEntry]:
        """Remove and return the entries that have lapsed by ``now``, by flow id."""
        gone = [e for _, e in sorted(self._entries.items()) if e.expires_at_s <= now]
        for e in gone:
            del self._entries[e.flow_id]
        return gone

    def next_expiry(self) -> float:
        """The earliest expiry deadline held (``math.inf`` with no entries)."""
        return min((e.expires_at_s for e in self._entries.values()), default=math.inf)

    def __len__(self) -> int:
        return len(self._entries)


class ReverseRoutes:
    """AODV reverse routes: origin -> the neighbour an RREQ from it first came through.

    They only serve to send the RREP back, within the RREQ cache lifetime, so they lapse
    lazily (no timer): a lookup after ``lifetime_s`` finds nothing.
    """

    def __init__(self, lifetime_s: float) -> None:
        self.lifetime_s = lifetime_s
        self._hops: dict[int, tuple[int, float]] = {}

    def set(self, origin: int, hop: int, now: float) -> None:
        self._hops[origin] = (hop, now + self.lifetime_s)
        # Purge lazily so that the dict stays as small as the set of recent origins.
        for o in [o for o, (_, t) in self._hops.items() if t <= now]:
            del self._hops[o]

    def get(self, origin: int, now: float) -> int | None:
        item = self._hops.get(origin)
        return item[0] if item is not None and now < item[1] else None
