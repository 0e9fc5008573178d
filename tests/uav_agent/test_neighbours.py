"""Neighbour table: expiry timing, hop count as a distance vector with BS sequence numbers,
Hello jitter."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.config.enums import BsConnectivity
from uav_agent.core.agent import UavAgent
from uav_agent.core.base_station import BaseStation
from uav_agent.core.io import Telemetry
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello, PlannedEntry
from uav_agent.mesh.neighbours import NeighbourParams, NeighbourTable, hello_interval
from uav_agent.mobility.bscap import BscapParams
from uav_agent.mobility.concov import ConcovParams
from uav_agent.mobility.grid import Grid

BS_ID = 0


def hello(
    node_id: int,
    hop: int | None,
    t: float = 0.0,
    wp: tuple[int, int] | None = None,
    seq: int = 1,
) -> Hello:
    return Hello(
        node_id=node_id,
        send_time_s=t,
        position=(1000.0 * node_id, 500.0),
        velocity=(20.0, 0.0),
        patch_centre_cell=(10 * node_id, 5),
        patch=(0,) * 25,
        hop_count=hop,
        energy_pct=90.0,
        il=0,
        next_waypoint_cell=wp,
        bs_seq=seq,
    )


# --- expiry -----------------------------------------------------------------------------


def test_expiry_after_two_missed_periods() -> None:
    table = NeighbourTable(1)
    assert table.params.expiry_s == 4.0
    assert table.on_hello(hello(2, 1, t=10.0), now=10.0) is True
    assert table.get_timer() == 14.0
    assert table.get(2, now=13.999) is not None
    assert table.get(2, now=14.0) is None  # live strictly before heard + 4 s
    assert table.handle_timer(13.999) == ()
    assert len(table) == 1
    assert table.handle_timer(14.0) == (2,)
    assert len(table) == 0 and table.get_timer() is None


def test_refresh_extends_lifetime_and_is_not_new() -> None:
    table = NeighbourTable(1)
    table.on_hello(hello(2, 1, t=0.0), now=0.0)
    assert table.on_hello(hello(2, 1, t=2.1), now=2.1) is False
    assert table.get_timer() == pytest.approx(6.1)
    assert table.handle_timer(5.0) == ()
    assert [r.node_id for r in table.live(6.0)] == [2]
    assert table.live(6.1) == ()


def test_neighbour_back_after_expiry_counts_as_new() -> None:
    table = NeighbourTable(1)
    table.on_hello(hello(2, 1, t=0.0), now=0.0)
    assert table.on_hello(hello(2, 1, t=5.0), now=5.0) is True  # expired at 4.0, not yet removed


def test_grace_and_period_parameters() -> None:
    params = NeighbourParams(hello_period_s=1.0, missed_periods=3, expiry_grace_s=0.2)
    assert params.expiry_s == pytest.approx(3.2)
    table = NeighbourTable(1, params=params)
    table.on_hello(hello(2, 1), now=0.0)
    assert table.get(2, 3.19) is not None and table.get(2, 3.2) is None


def test_own_and_stale_hellos_ignored() -> None:
    table = NeighbourTable(1)
    assert table.on_hello(hello(1, 0), now=0.0) is False
    assert len(table) == 0
    table.on_hello(hello(2, 3, t=8.0), now=8.0)
    table.on_hello(hello(2, 1, t=6.0), now=8.5)  # reordered: older than the held one
    rec = table.get(2, 9.0)
    assert rec is not None and rec.hello.hop_count == 3 and rec.heard_at_s == 8.0


# --- hop count --------------------------------------------------------------------------


def before(t: float) -> float:
    """The last float before ``t``: a route that lapses at ``t`` still holds here."""
    return math.nextafter(t, -math.inf)


def test_bs_hop_count_is_zero_and_lonely_node_has_none() -> None:
    bs = NeighbourTable(BS_ID, is_bs=True)
    assert bs.hop_count(0.0) == 0 and bs.hop_count(1e6) == 0  # no numbers heard, still 0
    lonely = NeighbourTable(5)
    assert lonely.hop_count(0.0) is None
    assert lonely.bs_seq(0.0) == 0 and lonely.best_seq == 0
    assert lonely.seq_raised_at_s is None and lonely.route_expires_at_s is None


def test_hop_count_takes_one_plus_best_neighbour() -> None:
    table = NeighbourTable(9)
    table.on_hello(hello(3, 4), now=0.0)
    table.on_hello(hello(4, 2), now=0.0)
    table.on_hello(hello(5, None), now=0.0)
    assert table.hop_count(1.0) == 3
    best = table.best_bs_neighbour(1.0)
    assert best is not None and best.node_id == 4


def test_hop_counts_above_max_count_as_no_route() -> None:
    table = NeighbourTable(9, params=NeighbourParams(max_hop_count=15))
    table.on_hello(hello(3, 15), now=0.0)
    assert table.hop_count(0.0) is None
    table.on_hello(hello(4, 14), now=0.0)
    assert table.hop_count(0.0) == 15


# --- BS sequence numbers ----------------------------------------------------------------


def test_route_timeout_default_and_derivation() -> None:
    assert NeighbourParams().route_timeout_s == pytest.approx(3 * 2.0 + 0.2)
    params = NeighbourParams(hello_period_s=1.0, hello_jitter_s=0.1, route_timeout_periods=4)
    assert params.route_timeout_s == pytest.approx(4.1)


def test_bs_seq_is_the_highest_number_heard_and_never_goes_back() -> None:
    table = NeighbourTable(9)
    table.on_hello(hello(3, 1, t=0.0, seq=5), now=0.0)
    table.on_hello(hello(4, 2, t=0.0, seq=7), now=0.5)
    assert table.bs_seq(1.0) == table.best_seq == 7 and table.seq_raised_at_s == 0.5
    table.on_hello(hello(4, 2, t=1.0, seq=6), now=1.0)  # lower: no change, timer not reset
    assert table.bs_seq(1.0) == 7 and table.seq_raised_at_s == 0.5
    table.on_hello(hello(3, 1, t=-1.0, seq=99), now=1.5)  # reordered (older) Hello: ignored
    assert table.bs_seq(1.5) == 7
    table.on_hello(hello(5, None, t=2.0, seq=8), now=2.0)  # a routeless neighbour's number
    assert table.bs_seq(2.0) == 8 and table.seq_raised_at_s == 2.0
    assert table.route_expires_at_s == 2.0 + table.params.route_timeout_s


def test_route_lapses_when_the_number_stops_rising_though_the_neighbour_lives() -> None:
    # Neighbour 3 keeps announcing hop count 1, but always with BS number 7: it has lost the
    # BS and is repeating itself. The route lasts route_timeout_s from the first Hello.
    table = NeighbourTable(9)
    timeout = table.params.route_timeout_s
    for k in range(4):
        table.on_hello(hello(3, 1, t=2.0 * k, seq=7), now=2.0 * k)
    assert table.seq_raised_at_s == 0.0 and table.route_expires_at_s == timeout
    assert table.get(3, timeout) is not None  # heard at 6 s: live until 10 s
    assert table.hop_count(before(timeout)) == 2
    assert table.hop_count(timeout) is None and table.best_bs_neighbour(timeout) is None
    table.on_hello(hello(3, 1, t=8.0, seq=8), now=8.0)  # a new number: the route is back
    assert table.hop_count(8.0) == 2 and table.route_expires_at_s == 8.0 + timeout


def test_finite_hop_count_without_any_number_is_no_route() -> None:
    table = NeighbourTable(9)
    table.on_hello(hello(3, 1, seq=0), now=0.0)
    assert table.hop_count(0.0) is None and table.best_bs_neighbour(0.0) is None


def test_neighbour_one_number_behind_still_counts() -> None:
    table = NeighbourTable(9)
    table.on_hello(hello(3, 1, t=0.0, seq=10), now=0.0)
    table.on_hello(hello(4, 2, t=0.0, seq=9), now=0.0)
    assert table.hop_count(0.0) == 2  # via 3, the freshest
    table.on_hello(hello(3, None, t=1.0, seq=10), now=1.0)  # 3 loses its route
    best = table.best_bs_neighbour(1.0)
    assert best is not None and best.node_id == 4
    assert table.hop_count(1.0) == 3  # via 4, one number behind


def test_neighbour_two_numbers_behind_is_stale() -> None:
    table = NeighbourTable(9)
    table.on_hello(hello(3, None, t=0.0, seq=10), now=0.0)  # best_seq = 10
    table.on_hello(hello(4, 1, t=0.0, seq=8), now=0.0)  # lowest count, but two behind
    table.on_hello(hello(5, 3, t=0.0, seq=9), now=0.0)
    best = table.best_bs_neighbour(0.0)
    assert best is not None and best.node_id == 5
    assert table.hop_count(0.0) == 4  # not 2: 4's count is stale
    table.on_hello(hello(5, None, t=1.0, seq=9), now=1.0)
    assert table.hop_count(1.0) is None and table.best_bs_neighbour(1.0) is None
    table.on_hello(hello(4, 1, t=2.0, seq=9), now=2.0)  # 4 catches up to one behind
    assert table.hop_count(2.0) == 2


class Chain:
    """BS(0) - 1 - 2 - 3 under a manual clock, one synchronous Hello round every 2 s.

    In a round every sender's Hello is built from its state before the round (so news moves
    one hop per round) and then delivered over the links that are up. The BS numbers its
    Hellos 1, 2, 3, ...; while ``bs_silent`` it neither sends nor counts.
    """

    def __init__(self, params: NeighbourParams | None = None) -> None:
        self.tables = {
            BS_ID: NeighbourTable(BS_ID, is_bs=True, params=params),
            **{n: NeighbourTable(n, params=params) for n in (1, 2, 3)},
        }
        self.links = {(0, 1), (1, 2), (2, 3)}
        self.bs_silent = False
        self.bs_counter = 0
        self.next_round = 0.0

    def run_until(self, t: float) -> None:
        """Play every round due at or before ``t``."""
        while self.next_round <= t:
            self._round(self.next_round)
            self.next_round += 2.0

    def _round(self, now: float) -> None:
        announced: dict[int, tuple[int | None, int]] = {}
        for n, table in self.tables.items():
            table.handle_timer(now)
            if n != BS_ID:
                announced[n] = (table.hop_count(now), table.bs_seq(now))
            elif not self.bs_silent:
                self.bs_counter += 1
                announced[n] = (0, self.bs_counter)
        for a, b in sorted(self.links):
            for src, dst in ((a, b), (b, a)):
                if src in announced:
                    hop, seq = announced[src]
                    self.tables[dst].on_hello(hello(src, hop, t=now, seq=seq), now)

    def hops(self, now: float) -> list[int | None]:
        return [self.tables[n].hop_count(now) for n in (1, 2, 3)]

    def seqs(self) -> list[int]:
        return [self.tables[n].best_seq for n in (1, 2, 3)]

    def raised_at(self) -> list[float | None]:
        return [self.tables[n].seq_raised_at_s for n in (1, 2, 3)]


def test_hop_count_over_a_chain() -> None:
    # Hop counts settle to 1, 2, 3, one more node per round; the BS numbers trail by a hop.
    chain = Chain()
    history = []
    for k in range(4):
        chain.run_until(2.0 * k)
        history.append((chain.hops(2.0 * k), chain.seqs()))
    assert history[0] == ([1, None, None], [1, 0, 0])
    assert history[1] == ([1, 2, None], [2, 1, 0])
    assert history[2] == ([1, 2, 3], [3, 2, 1])
    assert history[3] == ([1, 2, 3], [4, 3, 2])


@pytest.mark.parametrize("max_hop", [15, 254])
def test_chain_drops_route_when_bs_goes_silent_then_regains_it(max_hop: int) -> None:
    # The loss times do not depend on max_hop_count: the routes die of old BS numbers, not
    # by counting to infinity (which with max_hop_count = 254 would take ~250 rounds).
    params = NeighbourParams(max_hop_count=max_hop)
    timeout = params.route_timeout_s
    chain = Chain(params)
    chain.run_until(6.0)  # the BS's last Hello, number 4, goes out at 6 s
    assert chain.hops(6.0) == [1, 2, 3] and chain.seqs() == [4, 3, 2]
    chain.bs_silent = True
    chain.run_until(10.0)
    # Number 4 reaches 2 at 8 s and 3 at 10 s; nothing newer ever comes.
    assert chain.seqs() == [4, 4, 4] and chain.raised_at() == [6.0, 8.0, 10.0]
    assert [chain.tables[n].route_expires_at_s for n in (1, 2, 3)] == [
        6.0 + timeout,
        8.0 + timeout,
        10.0 + timeout,
    ]
    # Node 1 drops the BS at 10 s (heard at 6 s); until its timer runs out, the cluster
    # feeds on its own counts, which are one number behind at worst and so still count.
    assert chain.hops(10.0) == [3, 4, 3]
    chain.run_until(12.0)
    assert chain.hops(before(6.0 + timeout)) == [5, 4, 5]
    assert chain.hops(6.0 + timeout) == [None, 4, 5]  # node 1: exactly route_timeout_s
    chain.run_until(14.0)
    assert chain.hops(before(8.0 + timeout)) == [None, 6, 5]
    assert chain.hops(8.0 + timeout) == [None, None, 5]  # node 2: exactly route_timeout_s
    # Node 3 goes at 16 s, 0.2 s before its own timer: its only neighbour now says "none".
    chain.run_until(15.0)
    assert chain.hops(before(16.0)) == [None, None, 5]
    chain.run_until(16.0)
    assert chain.hops(16.0) == [None, None, None]
    for t in (17.0, 18.0, 19.0, before(20.0)):
        chain.run_until(t)
        assert chain.hops(t) == [None, None, None]  # and nothing revives them
    chain.bs_silent = False  # the BS's Hellos reach the chain again, numbered from 5
    chain.run_until(20.0)
    assert chain.hops(20.0) == [1, None, None] and chain.seqs() == [5, 4, 4]
    chain.run_until(22.0)
    assert chain.hops(22.0) == [1, 2, None]
    chain.run_until(24.0)
    assert chain.hops(24.0) == [1, 2, 3] and chain.seqs() == [7, 6, 5]


def test_chain_cut_between_1_and_2_drops_the_far_side_only() -> None:
    chain = Chain()
    timeout = chain.tables[1].params.route_timeout_s
    chain.run_until(6.0)
    assert chain.hops(6.0) == [1, 2, 3] and chain.raised_at() == [6.0, 6.0, 6.0]
    chain.links.discard((1, 2))
    chain.run_until(8.0)
    # 2 heard number 3 from 1 at 6 s, its last; 3 gets it from 2 at 8 s.
    assert chain.raised_at() == [8.0, 6.0, 8.0] and chain.seqs() == [5, 3, 3]
    chain.run_until(12.0)
    assert chain.hops(before(6.0 + timeout)) == [1, 6, 5]
    assert chain.hops(6.0 + timeout) == [1, None, 5]  # node 2: exactly route_timeout_s
    chain.run_until(13.0)
    assert chain.hops(before(14.0)) == [1, None, 5]
    chain.run_until(14.0)
    assert chain.hops(14.0) == [1, None, None]  # node 3: at 2's first "none", before 14.2
    for t in (16.0, 18.0, before(20.0)):
        chain.run_until(t)
        assert chain.hops(t) == [1, None, None]
    chain.links.add((1, 2))  # repaired: 1's next Hello carries number 10
    chain.run_until(20.0)
    assert chain.hops(20.0) == [1, 2, None] and chain.seqs() == [11, 10, 3]
    chain.run_until(22.0)
    assert chain.hops(22.0) == [1, 2, 3]


# --- the BS role and the agent announce the numbers ---------------------------------------


def test_base_station_numbers_its_hellos_and_a_uav_passes_the_number_on() -> None:
    params = AgentParams()
    bs = BaseStation(params, np.random.default_rng(1))
    uav = UavAgent(1, params, np.random.default_rng(2))
    uav.on_telemetry(0.0, Telemetry((3000.0, 900.0), (20.0, 0.0), 300.0, 90.0))
    sent: dict[int, list[Hello]] = {BS_ID: [], 1: []}
    now = 0.0
    while now < 20.0:
        now = min(bs.get_timer(), uav.get_timer())
        bs.handle_timer(now)
        uav.handle_timer(now)
        for frame in bs.frames_to_send():
            sent[BS_ID].append(Hello.decode(frame.data))
            uav.on_frame(now, frame.data)
        for frame in uav.frames_to_send():
            sent[1].append(Hello.decode(frame.data))
    assert len(sent[BS_ID]) >= 9
    assert [h.bs_seq for h in sent[BS_ID]] == list(range(1, len(sent[BS_ID]) + 1))
    assert bs.bs_seq == len(sent[BS_ID])
    assert all(h.hop_count == 0 for h in sent[BS_ID])
    # Each UAV Hello carries the number of the last BS Hello sent before it.
    bs_times = [h.send_time_s for h in sent[BS_ID]]
    for h in sent[1]:
        expected = sum(1 for t in bs_times if t < h.send_time_s)
        assert h.bs_seq == expected
        assert h.hop_count == (1 if expected else None)
    assert any(h.bs_seq > 1 for h in sent[1])


# --- views for the mobility models ------------------------------------------------------


def test_mobility_views_use_cell_centres_and_reception_time() -> None:
    table = NeighbourTable(1)
    table.on_hello(hello(2, 1, t=3.0, wp=(12, 7)), now=3.25)
    table.on_hello(hello(3, None, t=3.0), now=3.5)
    views = table.mobility_views(4.0, Grid())
    assert [v.node_id for v in views] == [2, 3]
    assert views[0].next_waypoint == (1250.0, 750.0)
    assert views[0].fix_time_s == 3.25
    assert views[0].predicted_position(4.25) == pytest.approx((2020.0, 500.0))
    assert views[1].next_waypoint is None and views[1].planned_position == (3000.0, 500.0)
    assert views[1].hop_count is None


# --- kept values against a fresh scan ---------------------------------------------------

table_ops = st.lists(
    st.tuples(
        st.sampled_from(["hello", "hello", "timer", "query"]),
        st.integers(0, 6),  # node id (0: the table's own, ignored)
        st.floats(0.0, 30.0).map(lambda t: round(t, 1)),  # now: repeats, and not in order
        st.floats(0.0, 30.0).map(lambda t: round(t, 1)),  # the Hello's send time
        st.one_of(st.none(), st.integers(0, 16)),  # hop count
        st.integers(0, 4),  # BS sequence number
    ),
    max_size=60,
)


@pytest.mark.parametrize("plans", [True, False])
@settings(max_examples=300, deadline=None)
@given(ops=table_ops)
def test_kept_deadline_entries_and_views_match_a_fresh_scan(
    plans: bool,
    ops: list[tuple[str, int, float, float, int | None, int]],
) -> None:
    """The table keeps its earliest deadline, entries and views between changes; whatever
    the order of calls and times, they equal a scan of a plain model of the entries."""
    table = NeighbourTable(0, plans_in_views=plans)
    grid = Grid()
    held: dict[int, tuple[Hello, float]] = {}  # id -> (Hello, heard at)
    best_seq, raised_at = 0, -math.inf
    for kind, nid, now, sent, hop, seq in ops:
        if kind == "hello":
            h = hello(nid, hop, t=sent, wp=(nid, 3) if nid % 2 else None, seq=seq)
            old = held.get(nid)
            if nid != 0 and (old is None or sent >= old[0].send_time_s):
                held[nid] = (h, now)
                if seq > best_seq:
                    best_seq, raised_at = seq, now
            table.on_hello(h, now)
        elif kind == "timer":
            gone = sorted(n for n, (_, at) in held.items() if at + 4.0 <= now)
            for n in gone:
                del held[n]
            assert table.handle_timer(now) == tuple(gone)
        live = [(n, held[n]) for n in sorted(held) if held[n][1] + 4.0 > now]
        expiries = [at + 4.0 for _, at in held.values()]
        assert table.get_timer() == (min(expiries) if expiries else None)
        assert [(r.node_id, r.heard_at_s) for r in table.live(now)] == [
            (n, at) for n, (_, at) in live
        ]
        views = table.mobility_views(now, grid)
        assert [(v.node_id, v.fix_time_s, v.hop_count) for v in views] == [
            (n, at, h.hop_count) for n, (h, at) in live
        ]
        assert views == tuple(rec.to_view(grid, plans=plans) for rec in table.live(now))
        routed = [
            (h.hop_count, n)
            for n, (h, _) in live
            if h.hop_count is not None and h.hop_count <= 15 and h.bs_seq >= best_seq - 1
        ]
        fresh = now < raised_at + table.params.route_timeout_s
        best = table.best_bs_neighbour(now)
        assert (best.node_id if best else None) == (min(routed)[1] if fresh and routed else None)
        assert len(table) == len(held)


# --- Hello jitter -----------------------------------------------------------------------


@pytest.mark.parametrize("make", [random.Random, np.random.default_rng])
def test_hello_interval_is_jittered_within_bounds_and_seeded(make: type) -> None:
    params = NeighbourParams(hello_period_s=2.0, hello_jitter_s=0.2)
    draws = [hello_interval(make(11), params) for _ in range(3)]
    assert draws[0] == draws[1] == draws[2]  # same seed, same draw
    rng = make(5)
    many = [hello_interval(rng, params) for _ in range(2000)]
    assert min(many) >= 1.8 and max(many) <= 2.2
    assert len(set(many)) > 1000  # actually jittered
    assert sum(many) / len(many) == pytest.approx(2.0, abs=0.01)


def test_params_validation() -> None:
    with pytest.raises(ValueError):
        NeighbourParams(hello_period_s=2.0, hello_jitter_s=2.0)
    with pytest.raises(ValueError):
        NeighbourParams(missed_periods=0)
    with pytest.raises(ValueError):
        NeighbourParams(max_hop_count=255)
    with pytest.raises(ValueError):
        NeighbourParams(route_timeout_periods=0)


# --- views with and without the plans ---------------------------------------------------


def _planned_hello(node_id: int) -> Hello:
    return replace(
        hello(node_id, 1, t=1.0, wp=(12, 7), seq=3),
        planned_hop_count=2,
        planned_parent=9,
        planned_seq=3,
        planned_neighbours=(PlannedEntry(8, (20, 20), 0), PlannedEntry(7, (1, 1), 1)),
    )


@pytest.mark.parametrize("plans", [True, False])
def test_views_carry_the_plans_only_where_asked(plans: bool) -> None:
    table = NeighbourTable(1, params=NeighbourParams(), plans_in_views=plans)
    table.on_hello(hello(0, 0, t=1.0, seq=3), now=1.0)  # the BS: its number makes plans count
    table.on_hello(_planned_hello(2), now=1.0)
    (view,) = [v for v in table.mobility_views(1.5, Grid()) if v.node_id == 2]
    assert view.next_waypoint == (1250.0, 750.0)  # what every model reads is there either way
    assert view.hop_count == 1
    if plans:
        assert view.planned_hop_count == 2
        assert view.planned_beyond == ((2050.0, 2050.0),)  # entry 7 rests on node 1: left out
    else:
        assert view.planned_hop_count is None and view.planned_beyond == ()


@pytest.mark.parametrize(
    ("rule", "expected"),
    [
        (BsConnectivity.DISTRIBUTED, True),
        (BsConnectivity.ORACLE, False),
        (BsConnectivity.ONE_HOP, False),
    ],
)
def test_an_agent_asks_for_plans_only_under_the_distributed_rule(
    rule: BsConnectivity, expected: bool
) -> None:
    params = AgentParams(mobility_params=BscapParams(connectivity=rule))
    agent = UavAgent(3, params, np.random.default_rng(1))
    assert agent.neighbours.plans_in_views is expected
    concov = AgentParams(mobility_model="concov", mobility_params=ConcovParams())
    assert UavAgent(3, concov, np.random.default_rng(1)).neighbours.plans_in_views is False
