"""Pipe routing over the test network: directed RREQ, several RREPs, least-cost choice,
RouteSetup, Notify_Source, proactive switching, repair, energy.

Geometry: the diamond of ``test_routing_aodv`` (R = 1000 m, BS at (3000, 200))::

    C(4) 3000,2300
    S(1) 3000,1600        D(5) 2300,1500
    A(2) 2450,900   B(3) 3550,900

Distances to the BS: S 1400, A = B 890.2, C 2100, D 1476.3. So only A and B are closer to
the BS than S; D hears A's copy too, but is farther from the BS than A. The diamond tests
run the strictly-closer rule (:data:`STRICT`, slack 0: D is 76 m farther than S and would
pass the default 250 m slack); the default slack has tests of its own
(``test_route_maintenance``, ``test_grid_routes_and_directed_forwarding``).
"""

from __future__ import annotations

import math

import pytest

from tests.uav_agent.routing_net import RoutingNet
from tests.uav_agent.test_routing_aodv import DIAMOND, T0
from uav_agent.mesh.routing_packets import NotifySource, Rerr, RouteSetup, Rrep, Rreq
from uav_agent.routing.base import FlowState, RoutingParams
from uav_agent.routing.pipe import PipeRouting

SB = math.hypot(550.0, 700.0)  # 890.2247: S-A, S-B, A-BS, B-BS
ENERGIES = {1: 90.0, 2: 80.0, 3: 50.0, 4: 90.0, 5: 90.0}
STRICT = RoutingParams(scheme="pipe", rreq_distance_slack_m=0.0)
"""The strictly-closer direction rule, which the diamond's geometry was drawn for."""


def pipe_diamond(**kw: object) -> RoutingNet:
    """The diamond under Pipe, with a busy link A-D (other traffic) that raises the IL
    around A, so that the cost prefers B."""
    kw.setdefault("params", STRICT)
    net = RoutingNet("pipe", DIAMOND, energies=ENERGIES, **kw)  # type: ignore[arg-type]
    net.set_busy(2, 5)
    net.run_until(T0)
    return net


def away_from_s(node_pos: tuple[float, float], speed: float) -> tuple[float, float]:
    """Velocity moving straight away from S at (3000, 1600)."""
    dx, dy = node_pos[0] - 3000.0, node_pos[1] - 1600.0
    d = math.hypot(dx, dy)
    return (speed * dx / d, speed * dy / d)


def test_pipe_rreq_goes_only_toward_the_bs_and_the_bs_answers_every_copy() -> None:
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    # Only A and B (closer to the BS than S) rebroadcast; C and D drop S's copy, D also A's.
    assert sorted(d.sender for d in net.sent_of(Rreq)) == [1, 2, 3]
    assert net.r(4).counters["rreq_not_closer"] == 1
    assert net.r(5).counters["rreq_not_closer"] == 2
    # The BS answers both copies (within 100 ms of the first), each back along its route.
    rreps = [d for d in net.sent_of(Rrep, sender=0)]
    assert [(d.dest, d.packet.route) for d in rreps] == [  # type: ignore[union-attr]
        (2, (1, 2, 0)),
        (3, (1, 3, 0)),
    ]
    # IL (the busy link A-D is the only active link before data flows): S hears A's list
    # (D active) -> IL_S = 1; A has it itself -> 1; the BS hears A -> 1; B hears no active
    # entry -> 0. RLT: all static, 300 s (the cap). En_R = min over the nodes.
    got = {
        d.packet.route: (d.packet.hop_count, d.packet.il_r, d.packet.rlt_s, d.packet.energy_pct)
        for d in rreps
        if isinstance(d.packet, Rrep)
    }
    assert got == {(1, 2, 0): (2, 3, 300.0, 80.0), (1, 3, 0): (2, 2, 300.0, 50.0)}


def test_pipe_source_picks_the_least_cost_route_and_sets_it_up() -> None:
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(T0 + 1.0)
    # Both routes are in X (RLT 300 > 3, En 80 and 50 > 20.03); HC_min = 2, IL_min = 2.
    # C(1,2,0) = 0.5 * 2/2 + 0.5 * 3 / (2 + 0.3 * 3) = 0.5 + 1.5 / 2.9 = 1.017241...
    # C(1,3,0) = 0.5 * 2/2 + 0.5 * 2 / (2 + 0.3 * 2) = 0.5 + 1.0 / 2.6 = 0.884615...
    c_a = 0.5 + 1.5 / 2.9
    c_b = 0.5 + 1.0 / 2.6
    (choice,) = net.records_of("rrep_choice", node=1)
    assert choice.details["chosen"] == [1, 3, 0]
    assert choice.details["cost"] == pytest.approx(c_b)
    assert [(c["route"], c["cost"]) for c in choice.details["candidates"]] == [
        ([1, 2, 0], pytest.approx(c_a)),
        ([1, 3, 0], pytest.approx(c_b)),
    ]
    # The choice waits for the collection window: first RREP at T0 + 4 ms, + 0.5 s.
    assert choice.time_s == pytest.approx(T0 + 0.504)
    assert net.route(1) == (1, 3, 0)
    setups = net.sent_of(RouteSetup)
    assert [(d.sender, d.dest) for d in setups] == [(1, 3), (3, 0)]
    assert net.next_hops(1, [1, 2, 3]) == {1: 3, 2: None, 3: 0}
    bs_entry = net.r(0).table.get(1, net.now)
    assert bs_entry is not None and bs_entry.route == (1, 3, 0) and bs_entry.prev_hop == 3
    assert net.routing[1].flow_state(1) == FlowState.ACTIVE


def test_pipe_skips_low_energy_nodes() -> None:
    # En_th = 20 %: at 20.0 B does not forward (En must be > En_th); at 20.01 it does.
    net = RoutingNet("pipe", DIAMOND, params=STRICT, energies={**ENERGIES, 3: 20.0})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    assert sorted(d.sender for d in net.sent_of(Rreq)) == [1, 2]
    assert net.r(3).counters["rreq_low_energy"] == 1
    net = RoutingNet("pipe", DIAMOND, params=STRICT, energies={**ENERGIES, 3: 20.01})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    assert sorted(d.sender for d in net.sent_of(Rreq)) == [1, 2, 3]


@pytest.mark.parametrize(("speed", "forwards"), [(40.0, False), (20.0, True)])
def test_pipe_skips_links_shorter_lived_than_the_ttl(speed: float, forwards: bool) -> None:
    # B flies straight away from S, 890.2 m away: LLT = (1000 - 890.2) / v, i.e. 2.74 s at
    # 40 m/s (<= TTL = 3 s: B must not forward) and 5.49 s at 20 m/s (it forwards).
    net = RoutingNet("pipe", DIAMOND, params=STRICT, energies=ENERGIES)
    net.run_until(T0)
    net.nodes[3].set_motion(T0, None, away_from_s(DIAMOND[3], speed))
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    assert (3 in {d.sender for d in net.sent_of(Rreq)}) is forwards
    assert net.r(3).counters["rreq_short_link"] == (0 if forwards else 1)
    if forwards:
        # The RREP via B carries RLT_R = LLT(S, B) = 109.78 / 20 = 5.49 s, 5.5 on the wire
        # (0.1 s steps); B approaches the BS, so B-BS lasts longer.
        (rrep,) = [d.packet for d in net.sent_of(Rrep, sender=0) if d.dest == 3]
        assert isinstance(rrep, Rrep) and rrep.rlt_s == 5.5
        assert (1000.0 - SB) / speed == pytest.approx(5.4888, abs=1e-4)


def test_pipe_bs_answers_distinct_copies_within_the_window_only() -> None:
    net = RoutingNet("pipe", DIAMOND, params=STRICT, data_period_s=None)
    net.run_until(T0)
    bs = net.routing[0]

    def copy(via: int, hop: int) -> Rreq:
        return Rreq(9, 7, 0, 1, DIAMOND[via], 0, 300.0, 90.0, (9, hop, via))

    bs.on_packet(10.0, 2, copy(2, 11))  # the first: the window runs to 10.1
    bs.on_packet(10.05, 3, copy(3, 11))
    bs.on_packet(10.05, 3, copy(3, 11))  # the same copy again: not answered twice
    bs.on_packet(10.1, 2, copy(2, 12))  # at the window's end: still answered
    bs.on_packet(10.1001, 3, copy(3, 12))  # too late
    frames = bs.frames_to_send()
    routes = [Rrep.decode(f.data).route for f in frames]
    assert routes == [(9, 11, 2, 0), (9, 11, 3, 0), (9, 12, 2, 0)]
    assert [f.dest for f in frames] == [2, 3, 2]
    assert net.r(0).counters["rreq_duplicate"] == 1 and net.r(0).counters["rreq_late"] == 1


def test_pipe_relay_forwards_at_most_three_distinct_copies() -> None:
    net = RoutingNet("pipe", DIAMOND, params=STRICT, data_period_s=None)
    net.run_until(T0)
    a = net.routing[2]
    for hop in (11, 12, 12, 13, 14, 15):  # five distinct paths, one repeated, via S
        a.on_packet(T0, 1, Rreq(9, 7, 0, 1, DIAMOND[1], 0, 300.0, 90.0, (9, hop, 1)))
    paths = [Rreq.decode(f.data).path for f in a.frames_to_send()]
    assert paths == [(9, 11, 1, 2), (9, 12, 1, 2), (9, 13, 1, 2)]
    assert net.r(2).counters["rreq_duplicate"] == 1 and net.r(2).counters["rreq_copy_cap"] == 2


def test_notify_source_reaches_the_source_with_the_pipe() -> None:
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(12.0)
    notifies = net.delivered_of(NotifySource, receiver=1)
    # The RouteSetup reached the BS at T0 + 0.506; one Notify_Source every 2 s from then,
    # two hops (BS -> B -> S) of 1 ms each.
    assert [round(d.time_s, 6) for d in notifies] == [7.008, 9.008, 11.008]
    last = notifies[-1].packet
    assert isinstance(last, NotifySource)
    assert last.route == (1, 3, 0) and last.send_time_s == pytest.approx(11.006)
    # The pipe: every node within two hops of the route (C and D are S's neighbours).
    assert sorted(n.node_id for n in last.nodes) == [0, 1, 2, 3, 4, 5]
    assert sorted((x.a, x.b) for x in last.links) == [
        (0, 2),
        (0, 3),
        (1, 2),
        (1, 3),
        (1, 4),
        (1, 5),
        (2, 5),
    ]
    # Self-reported node states: B's energy 50 %, and every LLT long (static nodes).
    states = {n.node_id: n.energy_pct for n in last.nodes}
    assert states == {0: 100.0, 1: 90.0, 2: 80.0, 3: 50.0, 4: 90.0, 5: 90.0}
    assert all(x.llt_s > 290.0 for x in last.links)
    # Route nodes announce their per-neighbour lists (S on the route: A, B, C, D).
    assert [e.node_id for e in net.hellos[1].neighbours] == [2, 3, 4, 5]
    assert {e.node_id for e in net.hellos[1].neighbours if e.link_active} == {3}
    # The source shows the pipe of its last Notify_Source (the engine's map snapshot).
    source = net.routing[1]
    assert isinstance(source, PipeRouting)
    assert source.pipe_nodes(1) == (0, 1, 2, 3, 4, 5)
    assert source.pipe_nodes(99) == ()
    # Three Notify_Sources drew the same pipe: one ``pipe`` record, when the first came.
    pipes = net.records_of("pipe", node=1)
    assert [r.details for r in pipes] == [{"flow": 1, "pipe": [0, 1, 2, 3, 4, 5]}]
    assert pipes[0].time_s == pytest.approx(7.008)


def test_lifetime_below_ttl_switches_inside_the_pipe_without_a_break() -> None:
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(10.0)
    assert net.route(1) == (1, 3, 0)
    # B drifts away from S at 10 m/s from 10.1 s: LLT(S, B) = 109.78 / 10 - (t - 10.1),
    # 4.07 s when the Notify_Source of 17.006 is built (no switch), 2.07 s at 19.006
    # (<= TTL: switch to the other route of the pipe, via A).
    net.move(3, 10.1, velocity=away_from_s(DIAMOND[3], 10.0))
    net.run_until(30.0)
    (switch,) = net.records_of("route_switch", node=1)
    assert switch.details == {"flow": 1, "old": [1, 3, 0], "new": [1, 2, 0], "reason": "lifetime"}
    assert switch.time_s == pytest.approx(19.008)
    assert not net.records_of("route_break")
    assert len(net.records_of("discovery")) == 1  # no new discovery
    assert net.route(1) == (1, 2, 0)
    assert net.next_hops(1, [1, 2]) == {1: 2, 2: 0}
    assert not net.link_breaks  # the S-B link went at ~21 s, with no traffic on it
    assert net.data_delivered[1] >= 48  # 2 packets a second from 5.5 s on, none lost
    # The BS follows the new route, and B's stale entry lapsed without traffic.
    assert net.r(0).table.get(1, net.now).route == (1, 2, 0)  # type: ignore[union-attr]
    assert net.routing[3].next_hop(net.now, 1) is None


def test_no_admissible_route_in_the_pipe_rediscovers_and_keeps_the_route() -> None:
    # A chain S(1)-A(2)-BS: S at (3000, 1800) is 900 m from A. S flies north at 10 m/s from
    # 10.1 s: LLT(S, A) = 100 / 10 - (t - 10.1), <= 3 s from 17.1 s. The Notify_Source
    # arriving at 17.008 still sees 3.09 s; the one at 19.008 sees 1.09 s and the pipe holds
    # no other route: a new discovery starts, and the route keeps carrying the flow (make
    # before break) until S's data to A goes unacknowledged (S leaves A at 20.1; the data
    # of 20.5 fails): then, and only then, the route breaks (reason link).
    net = RoutingNet("pipe", {1: (3000.0, 1800.0), 2: (3000.0, 900.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.move(1, 10.1, velocity=(0.0, 10.0))
    net.run_until(19.01)
    kinds = [r.kind for r in net.records if r.node_id == 1]
    assert kinds[:5] == ["discovery", "rrep_choice", "route_up", "pipe", "rediscovery"]
    (redisc,) = net.records_of("rediscovery")
    assert redisc.details == {"flow": 1, "route": [1, 2, 0], "reason": "lifetime"}
    assert redisc.time_s == pytest.approx(19.008)
    second = net.records_of("discovery")[1]
    assert second.details == {"flow": 1, "rreq_id": 2, "attempt": 0}
    assert second.time_s == redisc.time_s
    assert net.routing[1].flow_state(1) == FlowState.REDISCOVERING
    assert net.route(1) == (1, 2, 0) and net.next_hops(1, [1, 2]) == {1: 2, 2: 0}
    delivered = net.data_delivered[1]
    net.run_until(20.4)
    assert net.data_delivered[1] == delivered + 2  # 19.5 and 20.0 still arrive
    assert not net.records_of("route_break")
    net.run_until(21.0)
    (brk,) = net.records_of("route_break")
    assert brk.details == {"flow": 1, "route": [1, 2, 0], "reason": "link"}
    assert brk.time_s == pytest.approx(20.5)
    # The discovery runs on without a route, on its own schedule (retry due at 20.208).
    assert net.routing[1].flow_state(1) == FlowState.DISCOVERING
    assert net.route(1) is None
    assert [r.details["attempt"] for r in net.records_of("discovery")] == [0, 0, 1]
    assert not net.records_of("route_switch")
    # A refuses to forward the new RREQ (the S-A link is about to go); the retry of 20.208
    # no longer reaches it.
    assert net.r(2).counters["rreq_short_link"] == 1


def test_link_break_repairs_inside_the_pipe_before_any_discovery() -> None:
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(10.0)
    net.kill(3, 10.2)  # B fails: S's next data packet to B goes unacknowledged (10.5)
    net.run_until(12.0)
    (brk,) = net.records_of("route_break")
    assert brk.details == {"flow": 1, "route": [1, 3, 0], "reason": "link"}
    ups = [r.details for r in net.records_of("route_up")]
    assert ups[-1] == {"flow": 1, "route": [1, 2, 0], "hops": 2, "how": "repair"}
    assert len(net.records_of("discovery")) == 1
    assert net.route(1) == (1, 2, 0)


def test_repairs_exclude_every_hop_that_failed_moments_before() -> None:
    # Both A and B fail at once: S's data to B goes unacknowledged, the repair picks the
    # route via A, whose RouteSetup fails too. The next repair must not pick B again (the
    # two routes replaced each other at every unacknowledged frame, 5,000 times within one
    # instant of a quick-sweep run): it tries the last route left, via D, whose RERR (A is
    # gone) ends the repairs, and S discovers anew.
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(10.0)
    net.kill(2, 10.2)
    net.kill(3, 10.2)
    net.run_until(11.0)
    breaks = [(r.details["route"], r.details["reason"]) for r in net.records_of("route_break")]
    assert breaks == [([1, 3, 0], "link"), ([1, 2, 0], "link"), ([1, 5, 2, 0], "rerr")]
    assert len(net.records_of("discovery")) == 2  # the first, and the one after the repairs
    assert net.route(1) is None


def test_energy_at_threshold_leaves_the_route_with_a_rerr() -> None:
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(10.0)
    net.set_energy(3, 10.2, 19.0)  # B at or below En_th leaves at the next data packet
    net.run_until(12.0)
    rerrs = net.sent_of(Rerr, sender=3)
    assert len(rerrs) == 1 and rerrs[0].dest == 1 and rerrs[0].time_s == 10.5
    (brk,) = net.records_of("route_break")
    assert brk.details == {"flow": 1, "route": [1, 3, 0], "reason": "energy"}
    assert net.route(1) == (1, 2, 0)  # repaired in the pipe, without B
    assert len(net.records_of("discovery")) == 1


def test_energy_tolerance_switches_preemptively() -> None:
    # En_R must exceed En_th + delta_e = 20.03 %; B at 20.02 % is still above En_th (stays
    # on the route) but the next Notify_Source fails eq. 3: switch, not a break.
    net = pipe_diamond()
    net.start_flow(1)
    net.run_until(10.0)
    net.set_energy(3, 10.2, 20.02)
    net.run_until(12.0)
    (switch,) = net.records_of("route_switch")
    assert switch.details["reason"] == "energy" and switch.details["new"] == [1, 2, 0]
    assert not net.records_of("route_break")


def test_fallback_route_when_nothing_is_admissible() -> None:
    # Every route has En_R <= 20.03 (S itself at 20.02): the source takes the shortest
    # anyway, cost None, and keeps it (no discovery every notify period).
    net = RoutingNet("pipe", DIAMOND, params=STRICT, energies={**ENERGIES, 1: 20.02})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(20.0)
    (choice,) = net.records_of("rrep_choice")
    assert choice.details["cost"] is None
    assert [c["cost"] for c in choice.details["candidates"]] == [None, None]
    # Equal HC, RLT (300) and En_R (20.02, S's): the lowest ids.
    assert choice.details["chosen"] == [1, 2, 0]
    assert net.route(1) == (1, 2, 0)
    assert not net.records_of("route_break") and len(net.records_of("discovery")) == 1


GRID = {10 * i + j: (2300.0 + 700.0 * j, 900.0 + 700.0 * i) for i in range(3) for j in range(3)}


@pytest.mark.parametrize("scheme", ["pipe", "aodv"])
def test_grid_routes_and_directed_forwarding(scheme: str) -> None:
    # A 3 x 3 grid, 700 m spacing (diagonals 990 m are links too), BS 700 m below the
    # middle of the lowest row; the source is the top middle (21), 3 hops from the BS.
    grid = {k + 1: v for k, v in GRID.items()}
    net = RoutingNet(scheme, grid)
    net.run_until(T0)
    net.start_flow(22)
    net.run_until(15.0)
    route = net.route(22)
    assert route is not None and len(route) == 4 and route[0] == 22 and route[-1] == 0
    assert net.data_delivered[22] > 0
    bs = RoutingParams().bs_position

    def dist(p: tuple[float, float]) -> float:
        return math.hypot(p[0] - bs[0], p[1] - bs[1])

    forwarders = {d.sender for d in net.sent_of(Rreq)}
    if scheme == "aodv":
        assert forwarders == set(grid)  # flooding: everyone
        return
    # Pipe: every forwarded copy came from a node less than the slack (250 m) nearer to the
    # BS than the forwarder.
    slack = RoutingParams().rreq_distance_slack_m
    for d in net.sent_of(Rreq):
        p = d.packet
        assert isinstance(p, Rreq)
        if len(p.path) > 1:
            prev = p.path[-2]
            assert dist(grid[d.sender]) < dist(grid[prev]) + slack
    # 21 and 23 are 114 m farther from the BS than 22: within the slack, they forward too
    # (strictly closer, they would not); so do the middle and the lowest rows.
    assert forwarders == {22, 21, 23, 11, 12, 13, 1, 2, 3}
    assert route[1] in {11, 12, 13} and route[2] in {1, 2, 3}
