"""The RREQ-id cache: which (origin, rreq id) requests a node has handled, and how.

AODV suppresses every copy after the first; Pipe lets a node forward a few distinct copies
(distinct paths) and the BS answer every distinct copy within a window of the first, so
an entry remembers when the request was first heard and the paths already handled.

Entries lapse ``lifetime_s`` after the first copy (RFC 3561's PATH_DISCOVERY_TIME role).
Expiry is lazy: a lookup at or after the deadline finds nothing and the entry is purged on
the next insertion, so the cache needs no timer of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

RreqKey = tuple[int, int]
"""(origin id, rreq id)."""


@dataclass(slots=True)
class RreqSeen:
    """What a node did with one request."""

    first_seen_s: float
    expires_at_s: float
    paths: set[tuple[int, ...]] = field(default_factory=set)
    """The paths of the copies already forwarded (relays) or answered (the BS)."""


class RreqCache:
    """(origin, rreq id) -> :class:`RreqSeen`, each for ``lifetime_s`` after first heard."""

    def __init__(self, lifetime_s: float) -> None:
        self.lifetime_s = lifetime_s
        self._seen: dict[RreqKey, RreqSeen] = {}

    def get(self, origin: int, rreq_id: int, now: float) -> RreqSeen | None:
        seen = self._seen.get((origin, rreq_id))
        return seen if seen is not None and now < seen.expires_at_s else None

    def add(self, origin: int, rreq_id: int, now: float) -> RreqSeen:
        """Start a new entry (replacing a lapsed one) and purge the lapsed others."""
        for key in [k for k, s in self._seen.items() if s.expires_at_s <= now]:
            del self._seen[key]
        seen = RreqSeen(first_seen_s=now, expires_at_s=now + self.lifetime_s)
        self._seen[(origin, rreq_id)] = seen
        return seen

    def get_or_add(self, origin: int, rreq_id: int, now: float) -> tuple[RreqSeen, bool]:
        """The live entry, or a new one; and whether it is new."""
        seen = self.get(origin, rreq_id, now)
        if seen is not None:
            return seen, False
        return self.add(origin, rreq_id, now), True

    def __len__(self) -> int:
        return len(self._seen)
