"""The neighbour table: who was heard recently, and the hop count to the BS over Hellos.

Fed by :meth:`NeighbourTable.on_hello` with the reception time. An entry lives for
``missed_periods`` Hello periods after its last Hello (default 2 x 2 s = 4 s): it is live
while ``now < heard_at + expiry_s`` and removed by :meth:`NeighbourTable.handle_timer` once
``now >= heard_at + expiry_s``. Queries take ``now`` and only ever see live entries, so a
late ``handle_timer`` call cannot make a dead neighbour visible.

Hop count to the BS is a distance vector: the BS announces 0; any other node announces
``1 + min`` of its live neighbours' announced hop counts, or no route when none has one.
Counts above ``max_hop_count`` (15, the paper's 4-bit field) are treated as no route, which
bounds count-to-infinity after a partition to about ``max_hop_count`` Hello periods.
"""

from __future__ import annotations

import logging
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
    """

    hello_period_s: float = 2.0
    hello_jitter_s: float = 0.2
    missed_periods: int = 2
    max_hop_count: int = 15
    expiry_grace_s: float = 0.0

    def __post_init__(self) -> None:
        if self.hello_period_s <= 0 or not 0 <= self.hello_jitter_s < self.hello_period_s:
            raise ValueError("NeighbourParams: need period > 0 and 0 <= jitter < period")
        if self.missed_periods < 1:
            raise ValueError("NeighbourParams: missed_periods must be >= 1")
        if self.expiry_grace_s < 0:
            raise ValueError("NeighbourParams: expiry_grace_s must be >= 0")
        if not 1 <= self.max_hop_count <= 254:
            raise ValueError("NeighbourParams: max_hop_count must lie in 1..254")

    @property
    def expiry_s(self) -> float:
        """How long an entry lives after its last Hello, seconds."""
        return self.missed_periods * self.hello_period_s + self.expiry_grace_s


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

    __slots__ = ("_records", "is_bs", "own_id", "params")

    def __init__(
        self, own_id: int, *, is_bs: bool = False, params: NeighbourParams | None = None
    ) -> None:
        self.own_id = own_id
        self.is_bs = is_bs
        self.params = params if params is not None else NeighbourParams()
        self._records: dict[int, NeighbourRecord] = {}

    def on_hello(self, hello: Hello, now: float) -> bool:
        """Record a received Hello; True if it made a new neighbour.

        A Hello older (by its send time) than the one already held is ignored, so a
        reordered radio cannot roll a neighbour's state back.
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

    def best_bs_neighbour(self, now: float) -> NeighbourRecord | None:
        """The live neighbour with the lowest finite hop count (ties: lowest id), or None."""
        routed = [
            r
            for r in self.live(now)
            if r.hello.hop_count is not None and r.hello.hop_count <= self.params.max_hop_count
        ]
        if not routed:
            return None
        return min(routed, key=lambda r: (r.hello.hop_count, r.node_id))

    def hop_count(self, now: float) -> int | None:
        """This node's hop count to the BS: 0 for the BS, else 1 + the best neighbour's,
        or None (no route; announced as 255)."""
        if self.is_bs:
            return 0
        best = self.best_bs_neighbour(now)
        if best is None or best.hello.hop_count is None:
            return None
        hops = best.hello.hop_count + 1
        return hops if hops <= self.params.max_hop_count else None

    def mobility_views(self, now: float, grid: Grid) -> tuple[NeighbourView, ...]:
        """Live neighbours as the mobility models take them."""
        return tuple(r.to_view(grid) for r in self.live(now))
