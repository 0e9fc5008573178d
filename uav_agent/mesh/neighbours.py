"""The neighbour table: who was heard recently, and the hop count to the BS over Hellos.

Fed by :meth:`NeighbourTable.on_hello` with the reception time. An entry lives for
``missed_periods`` Hello periods after its last Hello (default 2 x 2 s = 4 s): it is live
while ``now < heard_at + expiry_s`` and removed by :meth:`NeighbourTable.handle_timer` once
``now >= heard_at + expiry_s``. Queries take ``now`` and only ever see live entries, so a
late ``handle_timer`` call cannot make a dead neighbour visible.

Hop count to the BS is a distance vector over Hellos with DSDV-style destination sequence
numbers (the BS is the only destination). The BS announces hop count 0 and numbers its
Hellos 1, 2, 3, ... (``Hello.bs_seq``); every other node announces the highest number it
has heard from any neighbour (``best_seq``, see :meth:`NeighbourTable.bs_seq`). A node has
a route only while the numbers keep coming:

* ``best_seq`` must have increased less than ``route_timeout_s`` ago (live while
  ``now < raised_at + route_timeout_s``, the same convention as neighbour expiry);
* the hop count is then ``1 + min`` of the announced hop counts of the live neighbours
  that announce a finite count and a number ``>= best_seq - 1`` (one behind still counts,
  so a route does not flap while the newest number spreads); with none, no route.

Without the numbers, a cluster cut off from the BS would keep feeding on its members' old
hop counts and count to infinity (to ``max_hop_count``, about 15 Hello periods). With them,
a node that stops hearing new numbers drops its route ``route_timeout_s`` after the last
one arrived, and a neighbour whose number is two or more behind is not a route at all.
Counts above ``max_hop_count`` (15, the paper's 4-bit field) still count as no route.

The numbers are a high-water mark and never go back. So a BS that restarts its counter
during a run is not believed again until its count passes the old one. The BS in this
project keeps one counter for the whole run.
"""

from __future__ import annotations

import logging
import math
import random
from dataclasses import dataclass

import numpy as np

from uav_agent.mesh.hello import Hello
from uav_agent.mobility.grid import Grid
from uav_agent.mobility.records import NeighbourView

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class NeighbourParams:
    """Neighbour-table and Hello-timing parameters.

    Attributes:
        hello_period_s: nominal Hello period, seconds (BS-CAP: 2 s).
        hello_jitter_s: each interval is drawn uniformly from period +- jitter, seconds.
        missed_periods: a neighbour is dropped after this many periods without a Hello.
        max_hop_count: hop counts above this count as no route.
        expiry_grace_s: extra lifetime beyond ``missed_periods`` periods, seconds. 0 gives
            the spec's 4 s; setting it to ``hello_jitter_s`` stops a neighbour whose two
            next Hellos are both late by the full jitter from flapping.
        route_timeout_periods: a node keeps its route to the BS for this many Hello periods
            (plus one jitter) after its freshest BS sequence number last increased; see
            :attr:`route_timeout_s`.
    """

    hello_period_s: float = 2.0
    hello_jitter_s: float = 0.2
    missed_periods: int = 2
    max_hop_count: int = 15
    expiry_grace_s: float = 0.0
    route_timeout_periods: int = 3

    def __post_init__(self) -> None:
        if self.hello_period_s <= 0 or not 0 <= self.hello_jitter_s < self.hello_period_s:
            raise ValueError("NeighbourParams: need period > 0 and 0 <= jitter < period")
        if self.missed_periods < 1:
            raise ValueError("NeighbourParams: missed_periods must be >= 1")
        if self.expiry_grace_s < 0:
            raise ValueError("NeighbourParams: expiry_grace_s must be >= 0")
        if not 1 <= self.max_hop_count <= 254:
            raise ValueError("NeighbourParams: max_hop_count must lie in 1..254")
        if self.route_timeout_periods < 1:
            raise ValueError("NeighbourParams: route_timeout_periods must be >= 1")

    @property
    def expiry_s(self) -> float:
        """How long an entry lives after its last Hello, seconds."""
        return self.missed_periods * self.hello_period_s + self.expiry_grace_s

    @property
    def route_timeout_s(self) -> float:
        """How long a route to the BS lasts after the freshest BS sequence number last
        increased, seconds: ``route_timeout_periods * hello_period_s + hello_jitter_s``
        (default 3 x 2 s + 0.2 s = 6.2 s).

        The BS's Hellos are at most one period + jitter apart, and each relay passes the
        number on with its own next Hello, which can stretch the gap between increases by
        up to one more interval per hop where Hello phases line up badly. Three periods
        cover one lost or phase-delayed number near the BS. On a single chain with
        independent jittered Hellos, 3 periods never dropped a route at hops 1-3, but did
        drop brief ones from hop 4 on, and at every depth once 5 % of Hellos are lost; 4
        periods made that rare. Raise ``route_timeout_periods`` if routes flap. The cost is
        that a cut-off node keeps believing in its route for longer.
        """
        return self.route_timeout_periods * self.hello_period_s + self.hello_jitter_s


def hello_interval(rng: random.Random | np.random.Generator, params: NeighbourParams) -> float:
    """Delay to the next Hello: uniform in ``[period - jitter, period + jitter]``, seconds.

    Jitter keeps neighbours that started together from colliding every period.
    """
    lo = params.hello_period_s - params.hello_jitter_s
    hi = params.hello_period_s + params.hello_jitter_s
    return float(rng.uniform(lo, hi))


@dataclass(frozen=True, slots=True)
class NeighbourRecord:
    """A neighbour's latest Hello and when it was heard (receiver's clock)."""

    hello: Hello
    heard_at_s: float
    expires_at_s: float

    @property
    def node_id(self) -> int:
        return self.hello.node_id

    def to_view(self, grid: Grid) -> NeighbourView:
        """The mobility models' view. The position fix is taken at reception time, so the
        models need no clock shared with the sender (propagation delay is negligible)."""
        h = self.hello
        wp = None if h.next_waypoint_cell is None else grid.cell_centre(*h.next_waypoint_cell)
        return NeighbourView(
            node_id=h.node_id,
            position=h.position,
            velocity=h.velocity,
            fix_time_s=self.heard_at_s,
            next_waypoint=wp,
            hop_count=h.hop_count,
        )


class NeighbourTable:
    """One node's neighbours.

    Args:
        own_id: this node's id (its own Hellos, if echoed back, are ignored).
        is_bs: whether this node is the BS (hop count 0).
        params: timing and hop-count parameters.
    """

    __slots__ = (
        "_best_seq",
        "_records",
        "_seq_raised_at_s",
        "_view_of",
        "_views",
        "_views_until",
        "is_bs",
        "own_id",
        "params",
    )

    def __init__(
        self, own_id: int, *, is_bs: bool = False, params: NeighbourParams | None = None
    ) -> None:
        self.own_id = own_id
        self.is_bs = is_bs
        self.params = params if params is not None else NeighbourParams()
        self._records: dict[int, NeighbourRecord] = {}
        self._best_seq = 0
        self._seq_raised_at_s: float | None = None
        # The mobility views are asked for every control step but change only when a Hello
        # arrives or an entry expires: they are kept until then.
        self._views: tuple[NeighbourView, ...] | None = None
        self._views_until = -math.inf
        self._view_of: dict[int, NeighbourView] = {}

    def on_hello(self, hello: Hello, now: float) -> bool:
        """Record a received Hello; True if it made a new neighbour.

        A Hello older (by its send time) than the one already held is ignored, so a
        reordered radio cannot roll a neighbour's state back. A Hello announcing a BS
        sequence number above :attr:`best_seq` raises it and restarts the route timeout.
        """
        if hello.node_id == self.own_id:
            return False
        old = self._records.get(hello.node_id)
        if old is not None and hello.send_time_s < old.hello.send_time_s:
            _log.debug("node %d: stale Hello from %d ignored", self.own_id, hello.node_id)
            return False
        self._records[hello.node_id] = NeighbourRecord(
            hello=hello, heard_at_s=now, expires_at_s=now + self.params.expiry_s
        )
        self._views = None
        self._view_of.pop(hello.node_id, None)
        if hello.bs_seq > self._best_seq:
            self._best_seq = hello.bs_seq
            self._seq_raised_at_s = now
        is_new = old is None or old.expires_at_s <= now
        if is_new:
            _log.debug("node %d: neighbour %d up at %.3f", self.own_id, hello.node_id, now)
        return is_new

    def get_timer(self) -> float | None:
        """The next expiry deadline, or None with no neighbours."""
        if not self._records:
            return None
        return min(r.expires_at_s for r in self._records.values())

    def handle_timer(self, now: float) -> tuple[int, ...]:
        """Drop the entries that have expired by ``now``; return their ids, sorted."""
        gone = sorted(n for n, r in self._records.items() if r.expires_at_s <= now)
        for n in gone:
            del self._records[n]
            self._views = None
            self._view_of.pop(n, None)
            _log.debug("node %d: neighbour %d expired at %.3f", self.own_id, n, now)
        return tuple(gone)

    def live(self, now: float) -> tuple[NeighbourRecord, ...]:
        """Live entries at ``now``, by node id."""
        return tuple(r for _, r in sorted(self._records.items()) if r.expires_at_s > now)

    def get(self, node_id: int, now: float) -> NeighbourRecord | None:
        """The live entry for ``node_id``, or None."""
        r = self._records.get(node_id)
        return r if r is not None and r.expires_at_s > now else None

    def __len__(self) -> int:
        """Entries held (live or not yet removed by ``handle_timer``)."""
        return len(self._records)

    @property
    def best_seq(self) -> int:
        """The highest BS sequence number heard from any neighbour (0: none yet)."""
        return self._best_seq

    @property
    def seq_raised_at_s(self) -> float | None:
        """When :attr:`best_seq` last increased (receiver's clock), or None if never."""
        return self._seq_raised_at_s

    @property
    def route_expires_at_s(self) -> float | None:
        """When the route to the BS lapses unless a newer BS sequence number arrives:
        ``seq_raised_at_s + route_timeout_s``, or None if no number was ever heard."""
        if self._seq_raised_at_s is None:
            return None
        return self._seq_raised_at_s + self.params.route_timeout_s

    def bs_seq(self, now: float) -> int:
        """The BS sequence number this node announces in its Hello: :attr:`best_seq`
        (0 while it has heard none). It is announced with or without a route; receivers
        only route through a neighbour that also announces a finite hop count.

        ``now`` is taken as in every other query, though the value never lapses (a number
        once heard is never taken back). The BS's own Hellos carry the BS's counter, kept
        by :class:`~uav_agent.core.base_station.BaseStation`, not this value.
        """
        return self._best_seq

    def route_is_fresh(self, now: float) -> bool:
        """Whether :attr:`best_seq` increased less than ``route_timeout_s`` before ``now``."""
        expires = self.route_expires_at_s
        return expires is not None and now < expires

    def best_bs_neighbour(self, now: float) -> NeighbourRecord | None:
        """The neighbour this node's route to the BS goes through, or None.

        None unless :meth:`route_is_fresh`; otherwise the live neighbour with the lowest
        hop count (ties: lowest id) among those announcing a finite hop count within
        ``max_hop_count`` and a BS sequence number ``>= best_seq - 1``.
        """
        if not self.route_is_fresh(now):
            return None
        oldest_ok = self._best_seq - 1
        routed = [
            r
            for r in self.live(now)
            if r.hello.hop_count is not None
            and r.hello.hop_count <= self.params.max_hop_count
            and r.hello.bs_seq >= oldest_ok
        ]
        if not routed:
            return None
        return min(routed, key=lambda r: (r.hello.hop_count, r.node_id))

    def hop_count(self, now: float) -> int | None:
        """This node's hop count to the BS: 0 for the BS, else 1 + the hop count of
        :meth:`best_bs_neighbour`, or None (no route; announced as 255)."""
        if self.is_bs:
            return 0
        best = self.best_bs_neighbour(now)
        if best is None or best.hello.hop_count is None:
            return None
        hops = best.hello.hop_count + 1
        return hops if hops <= self.params.max_hop_count else None

    def mobility_views(self, now: float, grid: Grid) -> tuple[NeighbourView, ...]:
        """Live neighbours as the mobility models take them (one grid per table)."""
        if self._views is None or now >= self._views_until:
            live = self.live(now)
            views = []
            for r in live:
                v = self._view_of.get(r.node_id)
                if v is None:
                    v = self._view_of[r.node_id] = r.to_view(grid)
                views.append(v)
            self._views = tuple(views)
            self._views_until = min((r.expires_at_s for r in live), default=math.inf)
        return self._views
