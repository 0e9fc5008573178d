"""Route metrics of Pipe routing: LLT, route metrics, admission (eqs. 2-3), cost (eq. 4),
selection and pipe route enumeration. Expected values are worked by hand in the comments."""

from __future__ import annotations

import math

import networkx as nx
import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.routing.metrics import (
    CandidateRoute,
    NodeState,
    PipeCostParams,
    RouteMetrics,
    candidates_from_states,
    is_admissible,
    link_lifetime,
    meets_energy,
    meets_lifetime,
    pipe_routes,
    route_cost,
    route_metrics,
    select_route,
)

R = 1000.0


# ---------------------------------------------------------------- link lifetime


def test_llt_head_on() -> None:
    # i at (0,0) going +x at 10 m/s, j at (500,0) going -x at 10 m/s.
    # a = 20, b = -500, c = 0, d = 0; a^2 + c^2 = 400; ab + cd = -10000; ad - bc = 0.
    # LLT = (10000 + sqrt(400 * 1e6)) / 400 = (10000 + 20000) / 400 = 75 s.
    # Check: they close 500 m at 20 m/s (25 s), then open 1000 m at 20 m/s (50 s).
    assert link_lifetime((0.0, 0.0), (10.0, 0.0), (500.0, 0.0), (-10.0, 0.0), R) == 75.0


def test_llt_parallel_is_capped() -> None:
    # Same velocity: a = c = 0, the link never breaks -> the cap.
    v = (15.0, 5.0)
    assert link_lifetime((0.0, 0.0), v, (300.0, 0.0), v, R) == 300.0
    assert link_lifetime((0.0, 0.0), v, (300.0, 0.0), v, R, cap=120.0) == 120.0
    # Near-parallel: relative speed 1e-6 m/s, a^2 = 1e-12 <= eps -> cap, no division blow-up.
    assert link_lifetime((0.0, 0.0), (10.0, 0.0), (0.0, 10.0), (10.0 - 1e-6, 0.0), R) == 300.0


def test_llt_slow_separation_is_capped() -> None:
    # Diverging at 1 m/s from 0 m apart: LLT = 1000 s by the formula, capped to 300 s.
    assert link_lifetime((0.0, 0.0), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0), R) == 300.0


def test_llt_diverging() -> None:
    # i at (0,0) going -x at 10, j at (200,0) going +x at 10.
    # a = -20, b = -200, c = d = 0; ab = 4000; sqrt(400 * 1e6) = 20000.
    # LLT = (-4000 + 20000) / 400 = 40 s. Check: (1000 - 200) m / 20 m/s = 40 s.
    assert link_lifetime((0.0, 0.0), (-10.0, 0.0), (200.0, 0.0), (10.0, 0.0), R) == 40.0


def test_llt_perpendicular() -> None:
    # i at (750,0) going +x at 30, j at (0,0) going +y at 40 (perpendicular velocities).
    # a = 30, b = 750, c = -40, d = 0; a^2 + c^2 = 2500; ab + cd = 22500;
    # ad - bc = 0 - 750 * (-40) = 30000; (a^2+c^2) R^2 = 2.5e9; 2.5e9 - 9e8 = 1.6e9;
    # sqrt = 40000. LLT = (-22500 + 40000) / 2500 = 7 s.
    # Check at t = 7: i - j = (750 + 210, -280) = (960, -280); 960^2 + 280^2 = 1e6 = R^2.
    assert link_lifetime((750.0, 0.0), (30.0, 0.0), (0.0, 0.0), (0.0, 40.0), R) == 7.0


def test_llt_out_of_range_is_zero() -> None:
    # 1200 m apart and approaching: no link now -> 0 (decision).
    assert link_lifetime((0.0, 0.0), (10.0, 0.0), (1200.0, 0.0), (-10.0, 0.0), R) == 0.0
    # Exactly at range and separating: the formula gives (-(-1000*-20)... ) = 0.
    # a = -20, b = -1000: ab = 20000, sqrt(400e6) = 20000 -> 0 / 400 = 0.
    assert link_lifetime((0.0, 0.0), (-10.0, 0.0), (1000.0, 0.0), (10.0, 0.0), R) == 0.0


def test_llt_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        link_lifetime((math.nan, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), R)
    with pytest.raises(ValueError):
        link_lifetime((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0)


coord = st.floats(min_value=-5000.0, max_value=5000.0)
speed = st.floats(min_value=-60.0, max_value=60.0)


@given(coord, coord, speed, speed, coord, coord, speed, speed)
def test_llt_is_finite_and_bounded(
    x1: float, y1: float, u1: float, w1: float, x2: float, y2: float, u2: float, w2: float
) -> None:
    llt = link_lifetime((x1, y1), (u1, w1), (x2, y2), (u2, w2), R, cap=300.0)
    assert math.isfinite(llt)
    assert 0.0 <= llt <= 300.0
    # Symmetric in i and j (a, b, c, d all change sign; the formula is even in them).
    assert llt == pytest.approx(link_lifetime((x2, y2), (u2, w2), (x1, y1), (u1, w1), R), abs=1e-6)


# ---------------------------------------------------------------- route metrics


def test_route_metrics_three_hops() -> None:
    states = [
        # A-B: same velocity -> capped 300 s.
        NodeState(1, (0.0, 0.0), (10.0, 0.0), 80.0, 2),
        # B-C: B at 500 going +x at 10, C at 1000 going -x at 10: head-on, 75 s (as above).
        NodeState(2, (500.0, 0.0), (10.0, 0.0), 55.5, 3),
        # C-D: C at 1000 going -x, D at 1200 going +x: diverging from 200 m, 40 s.
        NodeState(3, (1000.0, 0.0), (-10.0, 0.0), 90.0, 4),
        NodeState(4, (1200.0, 0.0), (10.0, 0.0), 100.0, 2),
    ]
    m = route_metrics(states, R)
    # HC = 4 nodes - 1 = 3; IL = 2 + 3 + 4 + 2 = 11; RLT = min(300, 75, 40) = 40;
    # En_R = min(80, 55.5, 90, 100) = 55.5 (eq. 1).
    assert m == RouteMetrics(hop_count=3, il=11, rlt_s=40.0, en_pct=55.5)
    with pytest.raises(ValueError):
        route_metrics(states[:1], R)


def test_candidates_from_states() -> None:
    states = {
        1: NodeState(1, (0.0, 0.0), (0.0, 0.0), 70.0, 2),
        2: NodeState(2, (500.0, 0.0), (0.0, 0.0), 60.0, 2),
    }
    [c] = candidates_from_states([(1, 2)], states, R)
    # Both still: capped 300 s; IL 4; En 60.
    assert c == CandidateRoute((1, 2), RouteMetrics(1, 4, 300.0, 60.0))


# ---------------------------------------------------------------- admission, cost, selection


def route(nodes: tuple[int, ...], il: int, rlt: float, en: float) -> CandidateRoute:
    return CandidateRoute(nodes, RouteMetrics(len(nodes) - 1, il, rlt, en))


def test_admission_conditions_are_strict() -> None:
    p = PipeCostParams(delta_e_pct=0.5)  # En_th + delta_e = 20.5, exact in binary
    assert not meets_lifetime(RouteMetrics(2, 4, 3.0, 50.0), p)  # RLT = TTL: rejected
    assert meets_lifetime(RouteMetrics(2, 4, 3.5, 50.0), p)
    assert not meets_energy(RouteMetrics(2, 4, 10.0, 20.5), p)  # En_R = 20.5: rejected
    assert meets_energy(RouteMetrics(2, 4, 10.0, 20.75), p)
    assert is_admissible(RouteMetrics(2, 4, 3.5, 20.75), p)


def test_select_route_default_params() -> None:
    p = PipeCostParams()  # w1 = w2 = 0.5, alpha = 0.3, slack 3, TTL 3 s, En_th + de = 20.03
    r1 = route((0, 1, 9), il=10, rlt=50.0, en=60.0)
    r2 = route((0, 2, 3, 9), il=4, rlt=40.0, en=70.0)
    r_lifetime = route((0, 4, 9), il=2, rlt=2.5, en=90.0)  # RLT 2.5 <= 3: eq. 2 fails
    r_energy = route((0, 5, 9), il=2, rlt=100.0, en=20.02)  # 20.02 <= 20.03: eq. 3 fails
    r_long = route((0, 6, 7, 8, 10, 11, 9), il=5, rlt=100.0, en=90.0)  # HC 6 > 2 + 3
    chosen, costs = select_route([r1, r_lifetime, r_energy, r_long, r2], p)
    # X = {r1, r2, r_long}: HC_min = 2, IL_min = min(10, 4, 5) = 4.
    # C(r1) = 0.5 * 2/2 + 0.5 * 10 / (4 + 3)   = 0.5 + 0.7142857 = 1.2142857
    # C(r2) = 0.5 * 3/2 + 0.5 * 4 / (4 + 1.2)  = 0.75 + 0.3846154 = 1.1346154
    # r_long is dropped by the HC slack, so it has no cost entry.
    assert set(costs) == {r1.nodes, r2.nodes}
    assert costs[r1.nodes] == pytest.approx(0.5 + 5.0 / 7.0)
    assert costs[r2.nodes] == pytest.approx(0.75 + 2.0 / 5.2)
    assert chosen == r2  # longer, but much less interference


def test_il_min_is_over_all_admissible_routes() -> None:
    # The HC-slack-dropped route still sets IL_min (paper: minima over X).
    p = PipeCostParams()
    r1 = route((0, 1, 9), il=10, rlt=50.0, en=60.0)
    r_long = route((0, 6, 7, 8, 10, 11, 9), il=1, rlt=100.0, en=90.0)
    chosen, costs = select_route([r1, r_long], p)
    # HC_min = 2, IL_min = 1: C(r1) = 0.5 + 0.5 * 10 / (1 + 3) = 0.5 + 1.25 = 1.75.
    assert chosen == r1
    assert costs == {r1.nodes: pytest.approx(1.75)}


def test_select_route_none_admissible() -> None:
    assert select_route([route((0, 4, 9), 2, 1.0, 90.0)], PipeCostParams()) == (None, {})
    assert select_route([], PipeCostParams()) == (None, {})


def test_tie_break_lowest_hc_then_lexicographic() -> None:
    # alpha = 0.5 makes every number below exact in binary floating point.
    p = PipeCostParams(alpha=0.5)
    ra = route((0, 5, 9), il=12, rlt=10.0, en=50.0)
    rb = route((0, 1, 2, 9), il=4, rlt=10.0, en=50.0)
    rc = route((0, 1, 2, 3, 4, 9), il=2, rlt=10.0, en=50.0)
    # HC_min = 2, IL_min = 2.
    # C(ra) = 0.5 * 1   + 0.5 * 12 / (2 + 6) = 0.5  + 0.75 = 1.25
    # C(rb) = 0.5 * 1.5 + 0.5 *  4 / (2 + 2) = 0.75 + 0.5  = 1.25
    # C(rc) = 0.5 * 2.5 + 0.5 *  2 / (2 + 1) = 1.25 + 1/3  = 1.5833
    chosen, costs = select_route([rc, rb, ra], p)
    assert costs == {ra.nodes: 1.25, rb.nodes: 1.25, rc.nodes: pytest.approx(1.25 + 1 / 3)}
    assert chosen == ra  # tie at 1.25 -> lowest HC
    # Same HC, same IL: identical cost -> lexicographically smallest node tuple.
    rx = route((0, 7, 9), il=12, rlt=10.0, en=50.0)
    chosen, _ = select_route([rx, rb, ra, rc], p)
    assert chosen == ra  # (0, 5, 9) < (0, 7, 9)


def test_route_cost_zero_interference() -> None:
    p = PipeCostParams()
    # IL_R = 0 (only possible with IL_min = 0): IL term 0 (decision), C = 0.5 * 2/2 = 0.5.
    assert route_cost(RouteMetrics(2, 0, 10.0, 50.0), 2, 0, p) == 0.5
    # IL_min = 0, IL_R = 3: IL term = 3 / (0 + 0.9) = 1/0.3; C = 0.5 + 0.5 / 0.3 = 2.1667.
    assert route_cost(RouteMetrics(2, 3, 10.0, 50.0), 2, 0, p) == pytest.approx(0.5 + 0.5 / 0.3)


def test_params_validation() -> None:
    with pytest.raises(ValueError):
        PipeCostParams(w1=0.7, w2=0.5)
    with pytest.raises(ValueError):
        PipeCostParams(alpha=0.0)
    assert PipeCostParams().en_min_pct == pytest.approx(20.03)


# ---------------------------------------------------------------- pipe routes


def test_pipe_routes_diamond() -> None:
    #   1
    #  / \        0 -> 3: two 2-hop paths; with the chord 1-2, two 3-hop paths too.
    # 0 - - 3
    #  \ /
    #   2
    g = nx.Graph([(0, 1), (0, 2), (1, 3), (2, 3)])
    assert pipe_routes(g, 0, 3, hc_slack=3) == [(0, 1, 3), (0, 2, 3)]
    g.add_edge(1, 2)
    assert pipe_routes(g, 0, 3, hc_slack=3) == [(0, 1, 3), (0, 2, 3), (0, 1, 2, 3), (0, 2, 1, 3)]
    assert pipe_routes(g, 0, 3, hc_slack=0) == [(0, 1, 3), (0, 2, 3)]


def test_pipe_routes_grid() -> None:
    # 3 x 3 grid, node id = 3 * row + col:
    #   0 - 1 - 2
    #   |   |   |
    #   3 - 4 - 5
    #   |   |   |
    #   6 - 7 - 8
    g = nx.Graph()
    for r in range(3):
        for c in range(3):
            if c < 2:
                g.add_edge(3 * r + c, 3 * r + c + 1)
            if r < 2:
                g.add_edge(3 * r + c, 3 * r + c + 3)
    # HC_min = 4; shortest paths = C(4, 2) = 6 (two R and two D moves), in lexicographic order.
    shortest = [
        (0, 1, 2, 5, 8),
        (0, 1, 4, 5, 8),
        (0, 1, 4, 7, 8),
        (0, 3, 4, 5, 8),
        (0, 3, 4, 7, 8),
        (0, 3, 6, 7, 8),
    ]
    assert pipe_routes(g, 0, 8, hc_slack=0) == shortest
    # The grid is bipartite: no 5-hop path between corners, slack 1 adds nothing.
    assert pipe_routes(g, 0, 8, hc_slack=1) == shortest
    # 6-hop paths (one detour of two moves):
    six = [
        (0, 1, 2, 5, 4, 7, 8),
        (0, 1, 4, 3, 6, 7, 8),
        (0, 3, 4, 1, 2, 5, 8),
        (0, 3, 6, 7, 4, 5, 8),
    ]
    assert pipe_routes(g, 0, 8, hc_slack=2) == shortest + six
    # Slack 3 allows HC <= 7: again nothing new (no odd lengths, no 7-hop paths).
    assert pipe_routes(g, 0, 8, hc_slack=3) == shortest + six
    # 8-hop Hamiltonian snakes: row-wise and column-wise; 12 simple paths in all.
    eight = [(0, 1, 2, 5, 4, 3, 6, 7, 8), (0, 3, 6, 7, 4, 1, 2, 5, 8)]
    assert pipe_routes(g, 0, 8, hc_slack=4) == shortest + six + eight


def test_pipe_routes_edge_cases() -> None:
    g = nx.Graph([(0, 1)])
    g.add_node(2)
    assert pipe_routes(g, 0, 2, hc_slack=3) == []
    with pytest.raises(ValueError):
        pipe_routes(g, 0, 0, hc_slack=3)
    with pytest.raises(nx.NodeNotFound):
        pipe_routes(g, 0, 5, hc_slack=3)
