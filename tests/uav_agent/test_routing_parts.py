"""The routing's pieces on their own: route table, RREQ cache, RERR naming, Notify_Source
merging, the pipe graph, IL and per-neighbour lists, the registry, exact Pipe timers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.uav_agent.routing_net import RoutingNet
from tests.uav_agent.test_routing_aodv import DIAMOND, T0
from uav_agent.mesh.routing_packets import NotifySource, PipeLink, PipeNode, Rerr, Unreachable
from uav_agent.routing import ROUTING_SCHEMES, create_routing
from uav_agent.routing.aodv import AodvRouting
from uav_agent.routing.base import RoutingParams
from uav_agent.routing.metrics import PipeCostParams
from uav_agent.routing.pipe import PipeRouting
from uav_agent.routing.pipe_graph import (
    PipeSnapshot,
    best_route,
    extend_notify,
    route_metrics_in,
)
from uav_agent.routing.relay import RelayRouting
from uav_agent.routing.rerr import ENERGY_FLAG, FlowError, flow_errors, make_rerrs
from uav_agent.routing.rreq_cache import RreqCache
from uav_agent.routing.table import ReverseRoutes, RouteTable
from uav_agent.routing.tc_pipe import TcPipeRouting


def test_route_table_expiry_refresh_and_next_deadline() -> None:
    t = RouteTable(10.0)
    t.install(1.0, 7, 3, 2, (2, 5, 3, 0), 4)
    t.install(2.0, 8, None, 9, (), 0)
    assert t.next_expiry() == 11.0
    assert t.refresh(7, 5.0) and t.next_expiry() == 12.0
    assert [e.flow_id for e in t.via(3, 5.0)] == [7]
    assert t.get(8, 11.999) is not None and t.get(8, 12.0) is None  # live strictly before
    assert not t.refresh(8, 12.0)  # a lapsed entry is not revived
    assert [e.flow_id for e in t.pop_expired(12.0)] == [8]
    assert t.next_expiry() == 15.0
    assert [e.flow_id for e in t.pop_expired(16.0)] == [7]
    assert len(t) == 0 and t.next_expiry() == math.inf
    r = ReverseRoutes(6.0)
    r.set(4, 9, 1.0)
    assert r.get(4, 6.999) == 9 and r.get(4, 7.0) is None


def test_rreq_cache_lapses_after_its_lifetime() -> None:
    c = RreqCache(6.0)
    seen, new = c.get_or_add(1, 5, 10.0)
    assert new and seen.first_seen_s == 10.0
    seen.paths.add((1,))
    again, new = c.get_or_add(1, 5, 15.9)
    assert not new and again.paths == {(1,)}
    _, new = c.get_or_add(1, 5, 16.0)
    assert new
    c.add(2, 1, 30.0)  # purges the lapsed (1, 5)
    assert len(c) == 1


def test_rerr_names_flows_route_ids_and_energy() -> None:
    (rerr,) = make_rerrs(3, [FlowError(9, 2, energy=True), FlowError(4, 7, energy=False)])
    assert rerr.unreachable == (Unreachable(4, 7), Unreachable(9, 2 | ENERGY_FLAG))
    assert flow_errors(Rerr.decode(rerr.encode())) == [
        FlowError(4, 7, energy=False),
        FlowError(9, 2, energy=True),
    ]
    assert len(make_rerrs(3, [FlowError(i, 1, False) for i in range(300)])) == 2


def test_extend_notify_dedups_and_truncates_deterministically() -> None:
    n = NotifySource(0, 1, 5.0, (1, 2, 0), (PipeNode(0, 100.0, 1), PipeNode(2, 70.0, 9)), ())
    n = extend_notify(
        n,
        2,
        [PipeNode(2, 60.0, 3), PipeNode(0, 99.0, 0), PipeNode(7, 50.0, 1)],
        [PipeLink(2, 0, 40.0), PipeLink(0, 2, 35.5), PipeLink(7, 2, 12.0), PipeLink(7, 7, 1.0)],
    )
    # Own report replaces (2: 60 %); others keep the first (0: 100 %); route nodes first.
    assert n.nodes == (PipeNode(2, 60.0, 3), PipeNode(0, 100.0, 1), PipeNode(7, 50.0, 1))
    # One entry per undirected link, the smallest LLT; on-route links first; no self-loop.
    assert n.links == (PipeLink(0, 2, 35.5), PipeLink(2, 7, 12.0))
    many = extend_notify(
        NotifySource(0, 1, 5.0, (1, 0), (), ()),
        0,
        [PipeNode(k, 50.0, 0) for k in range(300, 0, -1)],
        [PipeLink(k, k + 1, 9.0) for k in range(300)],
    )
    assert len(many.nodes) == 255 and len(many.links) == 255
    assert [p.node_id for p in many.nodes[:3]] == [1, 2, 3]  # route node 1 first, then ids
    assert (many.links[0].a, many.links[0].b) == (0, 1)  # both ends on the route
    NotifySource.decode(many.encode())  # fits the wire


def test_pipe_snapshot_ages_links_and_prunes_by_eqs_2_and_3() -> None:
    cost = PipeCostParams()
    notify = NotifySource(
        0,
        1,
        10.0,
        (1, 2, 0),
        (PipeNode(2, 80.0, 2), PipeNode(0, 100.0, 1), PipeNode(3, 20.03, 0)),
        (PipeLink(0, 2, 5.0), PipeLink(0, 3, 100.0), PipeLink(1, 3, 100.0)),
    )
    own = ([PipeNode(1, 90.0, 1), PipeNode(2, 10.0, 0)], [PipeLink(1, 2, 50.0)])
    snap = PipeSnapshot.from_notify(notify, 11.0, 1, *own)
    assert snap.nodes[2] == (80.0, 2)  # 2's own report in the Notify wins over S's view
    # Link 0-2 reported at 10 s with 5 s left: breaks at 15 s. At 13 s: 2 s left.
    g = snap.graph(13.0)
    assert g.edges[0, 2]["llt"] == pytest.approx(2.0)
    m = route_metrics_in(g, (1, 2, 0))
    assert (m.hop_count, m.il, m.en_pct) == (2, 4, 80.0) and m.rlt_s == pytest.approx(2.0)
    pruned = snap.graph(13.0, cost)
    assert not pruned.has_edge(0, 2)  # 2 s <= TTL
    assert 3 not in pruned  # En 20.03 is not > En_th + delta_e = 20.03
    assert best_route(pruned, 1, 0, cost) == (None, {})
    assert snap.graph(15.0).has_edge(0, 2) is False  # no time left: gone


def test_il_and_neighbour_lists_over_hellos() -> None:
    net = RoutingNet("pipe", DIAMOND, data_period_s=None)
    net.set_busy(2, 5)
    net.run_until(T0)
    # IL: A's own active link (A-D) only; S and the BS hear it in A's list; B hears nothing.
    assert {n: net.routing[n].interfering_links(net.now) for n in sorted(net.routing)} == {
        0: 1,
        1: 1,
        2: 1,
        3: 0,
        4: 0,
        5: 1,
    }
    # Lists: A and D (active), S and the BS (next to A); not B or C.
    assert {n for n in net.routing if net.routing[n].neighbour_list(net.now)} == {0, 1, 2, 5}
    entries = {e.node_id: e for e in net.routing[2].neighbour_list(net.now)}
    assert sorted(entries) == [0, 1, 5] and entries[5].link_active and not entries[1].link_active
    assert entries[1].llt_s == 300.0 and entries[1].energy_pct == 90.0
    # AODV sends no lists (no pipe), but reports IL from what it hears.
    aodv = RoutingNet("aodv", DIAMOND, data_period_s=None)
    aodv.set_busy(2, 5)
    aodv.run_until(T0)
    assert not any(r.neighbour_list(aodv.now) for r in aodv.routing.values())


def test_registry_names_every_scheme() -> None:
    assert sorted(ROUTING_SCHEMES) == ["aodv", "concov-pipe", "pipe", "relay", "tc-pipe"]
    net = RoutingNet("aodv", DIAMOND, data_period_s=None)
    node = net.nodes[1]
    kinds = {
        s: type(create_routing(s, node, RoutingParams(), np.random.default_rng(0)))
        for s in ROUTING_SCHEMES
    }
    assert kinds == {
        "aodv": AodvRouting,
        "pipe": PipeRouting,
        "tc-pipe": TcPipeRouting,
        "relay": RelayRouting,
        "concov-pipe": PipeRouting,
    }
    with pytest.raises(ValueError, match="unknown routing scheme"):
        create_routing("olsr", node, RoutingParams(), np.random.default_rng(0))


def test_pipe_timers_are_exact() -> None:
    net = RoutingNet("pipe", DIAMOND, data_period_s=None)
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 0.0045)  # the first RREP arrived at T0 + 4 ms
    src, bs = net.routing[1], net.routing[0]
    assert src.get_timer() == pytest.approx(T0 + 0.504)  # the collection window
    net.run_until(T0 + 0.5065)  # the RouteSetup reached the BS at T0 + 0.506
    entry = net.r(0).table.get(1, net.now)
    assert entry is not None
    assert bs.get_timer() == pytest.approx(T0 + 0.506 + 2.0)  # first Notify_Source
    assert entry.expires_at_s == pytest.approx(T0 + 0.506 + 10.0)
    # The source: no Notify_Source for route_timeout_s would end the route; its
    # maintenance tick (energy, masks) runs every Hello period.
    assert src.get_timer() == pytest.approx(T0 + 0.504 + 2.0)
    bs.handle_timer(T0 + 1.0)  # early: nothing
    assert bs.frames_to_send() == []
    bs.handle_timer(T0 + 0.506 + 2.5)  # late: one Notify_Source, the phase kept
    assert len(bs.frames_to_send()) == 1
    assert bs.get_timer() == pytest.approx(T0 + 0.506 + 4.0)
