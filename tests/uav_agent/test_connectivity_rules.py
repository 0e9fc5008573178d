"""BS-CAP's BS-connectivity rules: the published (oracle) rule against a brute-force graph
check, the distributed rule's planned hop counts on a hand-worked layout, and the triggered
Hellos that carry them."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from uav_agent.core.agent import UavAgent
from uav_agent.core.io import Telemetry
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello, PlannedEntry
from uav_agent.mesh.neighbours import NO_PLANNED_ROUTE, NeighbourTable, PlannedRoute
from uav_agent.mesh.packet_types import PacketType, peek_type
from uav_agent.mobility.connectivity import (
    bs_hops,
    distributed_bs_connected,
    oracle_bs_connected,
)
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.mobility.records import NeighbourView, OracleView

R = 1000.0
BS: Vec2 = (3000.0, 0.0)
GRID = Grid()


# --- the oracle rule against networkx ---------------------------------------------------


def _layout(rng: np.random.Generator) -> tuple[dict[int, Vec2], list[Vec2], int]:
    """A random swarm in the southern half of the map (some chains reach the BS, some do
    not), five candidates and the deciding UAV's id (sometimes absent from the view)."""
    n = int(rng.integers(1, 40))
    pts = rng.uniform((0.0, 0.0), (6000.0, 4000.0), size=(n, 2))
    waypoints = {k + 1: (float(x), float(y)) for k, (x, y) in enumerate(pts)}
    cands = [(float(x), float(y)) for x, y in rng.uniform((0, 0), (6000, 4000), size=(5, 2))]
    own = int(rng.integers(1, n + 2))  # n + 1: not in the view
    return waypoints, cands, own


def _graph(points: dict[object, Vec2]) -> nx.Graph:
    g = nx.Graph()
    g.add_nodes_from(points)
    keys = list(points)
    for i, a in enumerate(keys):
        for b in keys[i + 1 :]:
            if math.dist(points[a], points[b]) <= R:
                g.add_edge(a, b)
    return g


@pytest.mark.parametrize("seed", range(40))
def test_oracle_candidate_test_matches_a_networkx_component_check(seed: int) -> None:
    rng = np.random.default_rng(seed)
    waypoints, cands, own = _layout(rng)
    got = oracle_bs_connected(cands, own, OracleView(waypoints), BS, R)
    for k, c in enumerate(cands):
        # The published rule: own node moved to the candidate, everyone else at its next
        # waypoint, the BS at its place; connected = same component as the BS.
        pts: dict[object, Vec2] = {"bs": BS, "own": c}
        pts.update({node: p for node, p in waypoints.items() if node != own})
        assert bool(got[k]) == nx.has_path(_graph(pts), "own", "bs"), (seed, k)


@pytest.mark.parametrize("seed", range(20))
def test_bs_hops_match_networkx(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    points, _, _ = _layout(rng)
    ids = sorted(points)
    hops = bs_hops([points[i] for i in ids], BS, R)
    nodes: dict[object, Vec2] = {"bs": BS}
    nodes.update({k: p for k, p in points.items()})
    lengths = nx.single_source_shortest_path_length(_graph(nodes), "bs")
    assert hops == [lengths.get(i) for i in ids]


# --- the distributed rule: planned hop counts -------------------------------------------


def _hello(
    node: int,
    *,
    cell: tuple[int, int] | None,
    planned: int | None,
    parent: int | None,
    seq: int = 10,
    hop: int | None = None,
    beyond: tuple[PlannedEntry, ...] = (),
) -> Hello:
    return Hello(
        node_id=node,
        send_time_s=0.0,
        position=(3050.0, 3050.0) if cell is None else GRID.cell_centre(*cell),
        velocity=(0.0, 20.0),
        patch_centre_cell=(30, 30),
        patch=(0,) * 25,
        hop_count=hop if hop is not None else planned,
        energy_pct=90.0,
        il=0,
        next_waypoint_cell=cell,
        bs_seq=seq,
        planned_hop_count=planned,
        planned_parent=parent,
        planned_seq=seq if planned is not None else 0,
        planned_neighbours=beyond,
    )


def _table() -> NeighbourTable:
    """Node 5's table. Its neighbours' next waypoints (cell centres, 100 m cells):

    * the BS (0) at (3000, 0): planned hop 0;
    * UAV 1 planning (3050, 950): hop 1 through the BS;
    * UAV 2 planning (3050, 1850): hop 2 through 1;
    * UAV 3 planning (4550, 2850): hop 1, but through node 5 itself (split horizon);
    * UAV 4 planning (1550, 2850): hop 1 on BS number 2, far behind the newest (10).
    """
    t = NeighbourTable(5)
    bs = Hello(
        node_id=0,
        send_time_s=0.0,
        position=BS,
        velocity=(0.0, 0.0),
        patch_centre_cell=(30, 0),
        patch=(0,) * 25,
        hop_count=0,
        energy_pct=100.0,
        il=0,
        bs_seq=10,
        planned_hop_count=0,
        planned_seq=10,
    )
    t.on_hello(bs, 1.0)
    t.on_hello(_hello(1, cell=(30, 9), planned=1, parent=0), 1.0)
    t.on_hello(_hello(2, cell=(30, 18), planned=2, parent=1), 1.0)
    t.on_hello(_hello(3, cell=(45, 28), planned=1, parent=5), 1.0)
    t.on_hello(_hello(4, cell=(15, 28), planned=1, parent=0, seq=2), 1.0)
    return t


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((3050.0, 2750.0), PlannedRoute(3, 2, 10)),  # 900 m from 2's plan only
        ((3050.0, 1750.0), PlannedRoute(2, 1, 10)),  # 800 m from 1, 100 m from 2: 1 wins
        ((3000.0, 900.0), PlannedRoute(1, None, 10)),  # 900 m from the BS (hop 0)
        ((4550.0, 3050.0), NO_PLANNED_ROUTE),  # only 3, whose plan rests on node 5
        ((1550.0, 3050.0), NO_PLANNED_ROUTE),  # only 4, whose plan is stale
    ],
)
def test_planned_hop_count_on_a_hand_worked_layout(point: Vec2, expected: PlannedRoute) -> None:
    route = _table().planned_route(1.5, point, GRID, R)
    if expected.hop_count == 1:
        # The BS is the parent of a 1-hop plan: it is named by its id, 0.
        expected = PlannedRoute(1, 0, 10)
    assert route == expected


def test_the_views_show_only_the_planned_routes_that_count() -> None:
    views = {v.node_id: v for v in _table().mobility_views(1.5, GRID)}
    assert views[1].planned_hop_count == 1 and views[2].planned_hop_count == 2
    assert views[3].planned_hop_count is None  # split horizon
    assert views[4].planned_hop_count is None  # stale
    assert views[4].hop_count == 1  # its current route is a different matter
    # A candidate 900 m from 2's plan counts; one near 3's or 4's plan does not.
    got = distributed_bs_connected(
        [(3050.0, 2750.0), (4550.0, 3050.0), (1550.0, 3050.0)], list(views.values()), BS, R
    )
    assert got.tolist() == [True, False, False]


def test_two_hop_planned_entries_count_candidates_past_a_neighbour() -> None:
    # Neighbour 7 has no planned route of its own in reach, but lists 8, which plans
    # (3050, 3850) with a route: a candidate 900 m from that point counts.
    nb = NeighbourView(
        node_id=7,
        position=(3050.0, 4800.0),
        velocity=(0.0, 0.0),
        fix_time_s=0.0,
        next_waypoint=(3050.0, 4850.0),
        hop_count=None,
        planned_beyond=((3050.0, 3850.0),),
    )
    got = distributed_bs_connected([(3050.0, 4750.0), (3050.0, 4950.0)], [nb], BS, R)
    assert got.tolist() == [True, False]
    # And a UAV's Hello lists exactly the neighbours whose plans count for it.
    entries = _table().planned_neighbours(1.5)
    assert [(e.node_id, e.cell, e.parent) for e in entries] == [
        (1, (30, 9), 0),
        (2, (30, 18), 1),
    ]


# --- triggered Hellos ----------------------------------------------------------------------


def _hellos(a: UavAgent, until: float) -> tuple[list[tuple[float, Hello]], list[float]]:
    """The Hellos ``a`` sends flying north, and the times it chose a new waypoint cell."""
    out: list[tuple[float, Hello]] = []
    decisions: list[float] = []
    last_cell: tuple[int, int] | None = None
    t = a.get_timer()
    while t <= until:
        a.on_telemetry(t, Telemetry((3050.0, 1450.0 + 20.0 * t), (0.0, 20.0), 300.0, 80.0))
        a.handle_timer(t)
        out += [
            (t, Hello.decode(f.data))
            for f in a.frames_to_send()
            if peek_type(f.data) is PacketType.HELLO
        ]
        for r in a.records():
            if r.kind == "waypoint":
                cell = GRID.cell_of(*r.details["waypoint"])
                if cell != last_cell:
                    decisions.append(r.time_s)
                last_cell = cell
        t = a.get_timer()
    return out, decisions


def test_a_changed_plan_is_announced_at_once_within_the_rate_limit() -> None:
    a = UavAgent(1, AgentParams(), np.random.default_rng(1))
    hellos, decisions = _hellos(a, 60.0)
    gap = a.params.neighbours.triggered_gap_s
    assert len(decisions) >= 3 and a.counters["hellos_triggered"] > 0
    # Each new waypoint is announced no later than the gap after the decision (a periodic
    # Hello would take up to a whole Hello period, 2 s).
    for td in decisions:
        first = min(t for t, h in hellos if t >= td - 1e-9)
        assert first - td <= gap + 1e-9, (td, first)
    # The rate limit: at most one triggered Hello per decision (or per planned-route
    # change, of which a lone UAV has none).
    assert a.counters["hellos_triggered"] <= len(decisions)
    assert len(hellos) == a.counters["hellos_out"]


def test_triggered_hellos_can_be_turned_off() -> None:
    from dataclasses import replace

    base = AgentParams()
    params = replace(base, neighbours=replace(base.neighbours, triggered_gap_s=0.0))
    a = UavAgent(1, params, np.random.default_rng(1))
    hellos, decisions = _hellos(a, 30.0)
    assert decisions and a.counters["hellos_triggered"] == 0
    assert len(hellos) <= 30.0 / 1.8 + 1  # periodic only: one per 2 s +- 0.2 s


def test_the_range_fraction_keeps_a_margin_from_planned_points_not_from_the_bs() -> None:
    nb = NeighbourView(
        node_id=7,
        position=(3050.0, 2000.0),
        velocity=(0.0, 0.0),
        fix_time_s=0.0,
        next_waypoint=(3050.0, 2000.0),
        hop_count=1,
        planned_hop_count=1,
    )
    cands = [(3050.0, 2950.0), (3050.0, 2850.0), (3000.0, 950.0)]  # 950 m, 850 m; BS 950 m
    assert distributed_bs_connected(cands, [nb], BS, R).tolist() == [True, True, True]
    got = distributed_bs_connected(cands, [nb], BS, R, range_fraction=0.9)
    assert got.tolist() == [False, True, True]
