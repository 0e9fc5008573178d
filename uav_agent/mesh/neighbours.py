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

The *planned* hop count (Hello version 2) is the same distance vector over the graph of
announced next waypoints instead of current links: 1 + the least planned hop count among
live neighbours whose announced next waypoint lies within R of this node's own (see
:meth:`NeighbourTable.planned_route`). It is dated by the same BS numbers, so that a
cluster cut off from the BS lets go of it, and a neighbour whose planned route rests on
this node (its planned parent) is not counted (split horizon), which keeps two nodes from
holding each other up.

The numbers are a high-water mark and never go back. So a BS that restarts its counter
during a run is not believed again until its count passes the old one. The BS in this
project keeps one counter for the whole run.
"""

from __future__ import annotations

import logging
import math
import random
from dataclasses import dataclass
from operator import attrgetter

import numpy as np

from uav_agent.mesh.hello import Hello, PlannedEntry
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.mobility.records import NeighbourView
from uav_agent.values import fast_frozen_init

_log = logging.getLogger(__name__)
_expires_at = attrgetter("expires_at_s")
_NO_SEQ = 2**32
"""A floor above every BS number: no planned route counts."""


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
        planned_seq_slack: a planned route dated more than this many BS numbers before the
            freshest the node knows is stale (0: only routes on the freshest count). Measured
            (docs/bscap.md): 0 keeps about twice the UAV-time BS-connected that 3 does,
            because a plan that outlives the route it rests on sends UAVs out of range.
        triggered_gap_s: a UAV whose next waypoint or planned hop count changed sends a
            triggered Hello no sooner than this after its previous Hello; 0: none.
    """

    hello_period_s: float = 2.0
    hello_jitter_s: float = 0.2
    missed_periods: int = 2
    max_hop_count: int = 15
    expiry_grace_s: float = 0.0
    route_timeout_periods: int = 3
    planned_seq_slack: int = 0
    triggered_gap_s: float = 0.5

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
        if self.triggered_gap_s < 0:
            raise ValueError("NeighbourParams: triggered_gap_s must be >= 0")
        if self.planned_seq_slack < 0:
            raise ValueError("NeighbourParams: planned_seq_slack must be >= 0")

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


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class NeighbourRecord:
    """A neighbour's latest Hello and when it was heard (receiver's clock)."""

    hello: Hello
    heard_at_s: float
    expires_at_s: float

    @property
    def node_id(self) -> int:
        return self.hello.node_id

    def planned_point(self, grid: Grid) -> Vec2:
        """Where its planned route is measured from: its next waypoint, else its position."""
        h = self.hello
        if h.next_waypoint_cell is None:
            return h.position
        return grid.cell_centre(*h.next_waypoint_cell)

    def counts_as_planned(self, own_id: int, seq_floor: int) -> bool:
        """Whether its planned route counts for node ``own_id``: announced, not resting on
        ``own_id`` itself (split horizon), and dated at or after ``seq_floor``."""
        h = self.hello
        return (
            h.planned_hop_count is not None
            and h.planned_parent != own_id
            and h.planned_seq >= seq_floor
        )

    def to_view(
        self, grid: Grid, own_id: int = -1, seq_floor: int = 1, *, plans: bool = True
    ) -> NeighbourView:
        """The mobility models' view. The position fix is taken at reception time, so the
        models need no clock shared with the sender (propagation delay is negligible). The
        planned hop count shows only where it counts (:meth:`counts_as_planned`).

        ``plans=False`` leaves the planned hop count and the two-hop planned points out
        (None and empty): for a model that reads neither (every rule but BS-CAP's
        distributed one), which then need not be worked out for every Hello received."""
        h = self.hello
        cell = h.next_waypoint_cell
        wp = None if cell is None else grid.cell_centre(*cell)
        planned: int | None = None
        beyond: tuple[Vec2, ...] = ()
        if plans:
            if self.counts_as_planned(own_id, seq_floor):
                planned = h.planned_hop_count
            if h.planned_neighbours:
                centre = grid.cell_centre
                beyond = tuple(
                    centre(*e.cell)
                    for e in h.planned_neighbours
                    if e.node_id != own_id and e.parent != own_id
                )
        # Positional: one view per received Hello, and keywords cost more to pass.
        return NeighbourView(
            h.node_id,
            h.position,
            h.velocity,
            self.heard_at_s,
            wp,
            h.hop_count,
            planned,
            h.loiter_centre,
            h.loiter_radius_m,
            beyond,
        )


@dataclass(frozen=True, slots=True)
class PlannedRoute:
    """A node's planned route to the BS, as its Hello announces it.

    Attributes:
        hop_count: hops to the BS over announced next waypoints (BS = 0), or None.
        parent: the neighbour it rests on (None for the BS and without a route).
        seq: the BS sequence number it rests on (0 without a route).
    """

    hop_count: int | None = None
    parent: int | None = None
    seq: int = 0


NO_PLANNED_ROUTE = PlannedRoute()


class NeighbourTable:
    """One node's neighbours.

    Args:
        own_id: this node's id (its own Hellos, if echoed back, are ignored).
        is_bs: whether this node is the BS (hop count 0).
        params: timing and hop-count parameters (fixed for the table's life).
        plans_in_views: whether the mobility views carry the neighbours' plans (see
            :meth:`mobility_views`; default True).

    Speed: the engine asks for the deadline, the live entries and the mobility views many
    times per received Hello, so the table keeps them (the earliest expiry, the entries in
    id order, the views of those) and each mutation (:meth:`on_hello`,
    :meth:`handle_timer`) resets what it changes. Queries return exactly what a scan of
    the entries would.
    """

    __slots__ = (
        "_best_seq",
        "_everyone",
        "_expiry_s",
        "_next_expiry",
        "_records",
        "_route_timeout_s",
        "_seq_raised_at_s",
        "_view_of",
        "_views",
        "_views_floor",
        "_views_for",
        "is_bs",
        "own_id",
        "params",
        "plans_in_views",
    )

    def __init__(
        self,
        own_id: int,
        *,
        is_bs: bool = False,
        params: NeighbourParams | None = None,
        plans_in_views: bool = True,
    ) -> None:
        self.own_id = own_id
        self.is_bs = is_bs
        self.plans_in_views = plans_in_views
        """Whether :meth:`mobility_views` carry the neighbours' planned hop counts and
        two-hop planned points (BS-CAP's distributed rule reads them; nothing else does)."""
        self.params = params if params is not None else NeighbourParams()
        self._expiry_s = self.params.expiry_s
        self._route_timeout_s = self.params.route_timeout_s
        self._records: dict[int, NeighbourRecord] = {}
        """By node id, in increasing id order (so that no query has to sort)."""
        self._next_expiry: float | None = math.inf
        """The earliest ``expires_at_s`` held (``math.inf``: none); None: to recompute."""
        self._everyone: tuple[NeighbourRecord, ...] | None = ()
        """Every entry, by id (None: to rebuild); :meth:`live` while none has lapsed."""
        self._best_seq = 0
        self._seq_raised_at_s: float | None = None
        # The mobility views are asked for every control step but change only when a Hello
        # arrives or an entry expires: they are kept for the tuple of entries they show, and
        # each entry's view until that neighbour's next Hello.
        self._views: tuple[NeighbourView, ...] = ()
        self._views_for: tuple[NeighbourRecord, ...] | None = None
        self._views_floor = 1
        self._view_of: dict[int, NeighbourView] = {}

    def on_hello(self, hello: Hello, now: float) -> bool:
        """Record a received Hello; True if it made a new neighbour.

        A Hello older (by its send time) than the one already held is ignored, so a
        reordered radio cannot roll a neighbour's state back. A Hello announcing a BS
        sequence number above :attr:`best_seq` raises it and restarts the route timeout.
        """
        node_id = hello.node_id
        if node_id == self.own_id:
            return False
        records = self._records
        old = records.get(node_id)
        if old is not None and hello.send_time_s < old.hello.send_time_s:
            _log.debug("node %d: stale Hello from %d ignored", self.own_id, node_id)
            return False
        expires = now + self._expiry_s
        # A new id below the highest held breaks the id order: re-sort (rare: a neighbour
        # coming up; a refresh keeps its place in the dict).
        resort = old is None and bool(records) and node_id < next(reversed(records))
        records[node_id] = NeighbourRecord(hello, now, expires)  # positional: keywords cost more
        if resort:
            self._records = dict(sorted(records.items()))
        earliest = self._next_expiry
        if earliest is not None:
            if old is None or old.expires_at_s > earliest:
                # The earliest entry is still held: the new one can only come before it.
                self._next_expiry = min(earliest, expires)
            else:
                self._next_expiry = None  # the earliest entry was the one replaced
        self._everyone = None
        self._view_of.pop(node_id, None)
        if hello.bs_seq > self._best_seq:
            self._best_seq = hello.bs_seq
            self._seq_raised_at_s = now
        is_new = old is None or old.expires_at_s <= now
        if is_new:
            _log.debug("node %d: neighbour %d up at %.3f", self.own_id, node_id, now)
        return is_new

    def _earliest(self) -> float:
        """The earliest expiry deadline held, ``math.inf`` with none (kept until a change)."""
        earliest = self._next_expiry
        if earliest is None:
            earliest = min(map(_expires_at, self._records.values()), default=math.inf)
            self._next_expiry = earliest
        return earliest

    def get_timer(self) -> float | None:
        """The next expiry deadline, or None with no neighbours."""
        if not self._records:
            return None
        return self._earliest()

    def handle_timer(self, now: float) -> tuple[int, ...]:
        """Drop the entries that have expired by ``now``; return their ids, sorted."""
        if now < self._earliest():
            return ()  # nothing lapses before the earliest deadline
        gone = tuple(n for n, r in self._records.items() if r.expires_at_s <= now)
        for n in gone:  # the dict is in id order, so these are sorted
            del self._records[n]
            self._view_of.pop(n, None)
            _log.debug("node %d: neighbour %d expired at %.3f", self.own_id, n, now)
        if gone:
            self._next_expiry = None
            self._everyone = None
        return gone

    def live(self, now: float) -> tuple[NeighbourRecord, ...]:
        """Live entries at ``now``, by node id."""
        everyone = self._everyone
        if everyone is None:
            everyone = self._everyone = tuple(self._records.values())
        if now < self._earliest():
            return everyone  # none has lapsed yet
        return tuple(r for r in everyone if r.expires_at_s > now)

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
        return self._seq_raised_at_s + self._route_timeout_s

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
        raised = self._seq_raised_at_s
        return raised is not None and now < raised + self._route_timeout_s

    def best_bs_neighbour(self, now: float) -> NeighbourRecord | None:
        """The neighbour this node's route to the BS goes through, or None.

        None unless :meth:`route_is_fresh`; otherwise the live neighbour with the lowest
        hop count (ties: lowest id) among those announcing a finite hop count within
        ``max_hop_count`` and a BS sequence number ``>= best_seq - 1``.
        """
        if not self.route_is_fresh(now):
            return None
        oldest_ok = self._best_seq - 1
        max_hops = self.params.max_hop_count
        best: NeighbourRecord | None = None
        best_hops = 0
        for r in self.live(now):  # by id, so the first of the lowest count wins ties
            h = r.hello
            hops = h.hop_count
            if (
                hops is not None
                and hops <= max_hops
                and h.bs_seq >= oldest_ok
                and (best is None or hops < best_hops)
            ):
                best, best_hops = r, hops
        return best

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

    def planned_seq_floor(self, now: float) -> int:
        """The oldest BS number a planned route may rest on: ``planned_seq_slack`` numbers
        behind :attr:`best_seq` while numbers keep coming (:meth:`route_is_fresh`);
        once they stop, none (a cluster cut off from the BS plans no route through itself).
        """
        if not self.route_is_fresh(now):
            return _NO_SEQ
        return max(1, self._best_seq - self.params.planned_seq_slack)

    def planned_route(
        self, now: float, own_point: Vec2, grid: Grid, radio_range_m: float
    ) -> PlannedRoute:
        """This UAV's planned route from its planned point ``own_point`` (its next waypoint,
        else its position): 1 + the least planned hop count among the live neighbours whose
        planned route counts (:meth:`NeighbourRecord.counts_as_planned`) and whose planned
        point lies within R of ``own_point``; ties go to the fresher number, then the lower
        id. None beyond ``max_hop_count``. The BS announces its own (hop 0)."""
        if self.is_bs:
            raise ValueError("NeighbourTable.planned_route: the BS announces hop count 0")
        floor = self.planned_seq_floor(now)
        own_id = self.own_id
        r2 = radio_range_m * radio_range_m
        oe, on = own_point
        best: NeighbourRecord | None = None
        best_key = (0, 0)
        for r in self.live(now):  # by id: the first of equal keys wins
            h = r.hello
            hops = h.planned_hop_count
            # counts_as_planned, inlined: this loop runs for every Hello sent and every
            # control step, over every neighbour.
            if hops is None or h.planned_parent == own_id or h.planned_seq < floor:
                continue
            cell = h.next_waypoint_cell
            pe, pn = h.position if cell is None else grid.cell_centre(*cell)
            if (pe - oe) * (pe - oe) + (pn - on) * (pn - on) > r2:
                continue
            key = (hops, -h.planned_seq)
            if best is None or key < best_key:
                best, best_key = r, key
        if best is None:
            return NO_PLANNED_ROUTE
        hops = best_key[0] + 1
        if hops > self.params.max_hop_count:
            return NO_PLANNED_ROUTE
        return PlannedRoute(hops, best.hello.node_id, best.hello.planned_seq)

    def planned_neighbours(self, now: float, limit: int = 32) -> tuple[PlannedEntry, ...]:
        """The UAVs whose planned route counts for this node, as its Hello lists them: at
        most ``limit``, fewest planned hops first (then by id); the BS is left out (every
        node knows where it is)."""
        floor = self.planned_seq_floor(now)
        own_id = self.own_id
        counted = [
            r.hello
            for r in self.live(now)
            if r.counts_as_planned(own_id, floor)
            and r.hello.planned_parent is not None
            and r.hello.next_waypoint_cell is not None
        ]
        counted.sort(key=lambda h: (h.planned_hop_count, h.node_id))
        return tuple(
            PlannedEntry(h.node_id, h.next_waypoint_cell, h.planned_parent)  # type: ignore[arg-type]
            for h in counted[:limit]
        )

    def mobility_views(self, now: float, grid: Grid) -> tuple[NeighbourView, ...]:
        """Live neighbours as the mobility models take them (one grid per table); without
        their plans unless the table was made with ``plans_in_views``."""
        live = self.live(now)
        plans = self.plans_in_views
        # Without plans the floor shows nowhere: it stays put, and no view goes stale by it.
        floor = self.planned_seq_floor(now) if plans else self._views_floor
        floor_moved = floor != self._views_floor
        if floor_moved:
            self._views_floor = floor
        if floor_moved or live is not self._views_for:  # same tuple: no entry changed
            view_of = self._view_of
            views = []
            own_id = self.own_id
            for r in live:
                node_id = r.hello.node_id
                v = view_of.get(node_id)
                if v is not None and floor_moved:
                    # The floor decides only which planned hop counts show: a view whose
                    # shown value stays is still exact (every BS number moves the floor,
                    # and rebuilding every view each time cost a tenth of a run).
                    h = r.hello
                    shown = h.planned_hop_count if r.counts_as_planned(own_id, floor) else None
                    if v.planned_hop_count != shown:
                        v = None
                if v is None:
                    v = view_of[node_id] = r.to_view(grid, own_id, floor, plans=plans)
                views.append(v)
            self._views = tuple(views)
            self._views_for = live
        return self._views
