"""TDMA: slots per frame, 2-hop conflicts, backlog-proportional shares. Worked by hand."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.radio.tdma import conflict_matrix, demand_shares, slots_per_frame

T, F = True, False

# A line of nodes 900 m apart, R = 1000 m: each hears only its neighbours.
LINE = np.array([[0.0, 0.0], [900.0, 0.0], [1800.0, 0.0], [2700.0, 0.0], [3600.0, 0.0]])


def test_slots_per_frame() -> None:
    # 0.05 s x 11e6 bit/s / 12000 bit = 45.833...
    assert slots_per_frame(0.05, 11e6, 1500) == pytest.approx(45.833333333333)
    assert slots_per_frame(0.012, 1e6, 1500) == 1.0


def test_two_hop_conflicts_on_a_line() -> None:
    k = LINE[[0, 2, 4]]  # the nodes at 0, 1800 and 3600 m have traffic
    c = conflict_matrix(k, LINE, 1000.0)
    # 0 - 1800: via 900; 1800 - 3600: via 2700; 0 - 3600 are 4 hops apart.
    assert c.tolist() == [[T, T, F], [T, T, T], [F, T, T]]
    # Without the relay at 900 m (failed), 0 and 1800 no longer share slots.
    c = conflict_matrix(k, LINE[[0, 2, 3, 4]], 1000.0)
    assert c.tolist() == [[T, F, F], [F, T, T], [F, T, T]]


def test_range_boundary_and_hop_limits() -> None:
    pts = np.array([[0.0, 0.0], [1000.0, 0.0]])  # exactly R apart: in range
    assert conflict_matrix(pts, pts, 1000.0).all()
    assert conflict_matrix(pts, pts, 999.9).tolist() == [[T, F], [F, T]]
    ends = LINE[[0, 3]]  # 0 and 2700 m: 3 hops
    assert not conflict_matrix(ends, LINE, 1000.0)[0, 1]
    assert conflict_matrix(ends, LINE, 1000.0, hops=3)[0, 1]
    far = LINE[[0, 4]]  # 4 hops
    assert not conflict_matrix(far, LINE, 1000.0, hops=3)[0, 1]
    assert conflict_matrix(far, LINE, 1000.0, hops=4)[0, 1]
    assert conflict_matrix(LINE[[0, 1]], LINE, 1000.0, hops=1).all()
    assert conflict_matrix(LINE[[0, 2]], LINE, 1000.0, hops=1).tolist() == [[T, F], [F, T]]
    assert conflict_matrix(np.zeros((0, 2)), LINE, 1000.0).shape == (0, 0)
    with pytest.raises(ValueError):
        conflict_matrix(np.zeros((3, 3)), LINE, 1000.0)


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(0, 3000), st.floats(0, 3000)), min_size=1, max_size=14),
    k=st.integers(1, 14),
    hops=st.integers(1, 4),
)
def test_conflicts_match_graph_distance(pts: list[tuple[float, float]], k: int, hops: int) -> None:
    others = np.array(pts)
    k = min(k, len(pts))
    c = conflict_matrix(others[:k], others, 1000.0, hops=hops)
    g = nx.Graph()
    g.add_nodes_from(range(len(pts)))
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            if np.hypot(*(others[i] - others[j])) <= 1000.0:
                g.add_edge(i, j)
    for i in range(k):
        dist = nx.single_source_shortest_path_length(g, i, cutoff=hops)
        assert [j in dist for j in range(k)] == c[i].tolist()


def test_lone_node_gets_its_backlog_up_to_the_data_slots() -> None:
    slots = 45.833333333333336
    assert demand_shares([100], [[T]], slots, 1)[0] == pytest.approx(44.833333333333336)
    assert demand_shares([10], [[T]], slots, 1)[0] == 10.0
    assert demand_shares([0], [[T]], slots, 1)[0] == 0.0
    assert demand_shares([100], [[T]], slots, 0)[0] == pytest.approx(slots)


def test_two_contenders_split_in_proportion_to_backlog() -> None:
    # One contention set of 2 with traffic: 46 - 2 = 44 data slots; 30:90 -> 11, 33.
    s = demand_shares([30, 90], [[T, T], [T, T]], 46.0, 1)
    assert s.tolist() == pytest.approx([11.0, 33.0])
    # An idle contender keeps no control slot and gets nothing: 46 - 1 = 45 for node 0.
    s = demand_shares([60, 0], [[T, T], [T, T]], 46.0, 1)
    assert s.tolist() == [45.0, 0.0]
    # Apart (no conflict): each has its own 45.
    assert demand_shares([60, 60], [[T, F], [F, T]], 46.0, 1).tolist() == [45.0, 45.0]


def test_leftover_goes_to_nodes_not_held_by_a_full_set() -> None:
    # Chain of contention 0-1-2-3 (C_0={0,1}, C_1={0,1,2}, C_2={1,2,3}, C_3={2,3}),
    # backlog 100, 100, 1, 1, 46 slots, 1 control slot each: S = 44, 43, 43, 44.
    # Round 1: every node's tightest set is C_1 (43 / 201) except node 3's (C_2: 43 / 102):
    #   0, 1: 100 x 43/201 = 21.393; 2: 43/201 = 0.2139; 3: 43/102 = 0.4216.
    # C_1 is full (43), which holds nodes 0, 1, 2. Round 2 gives node 3 the rest of its
    # backlog from C_2's and C_3's leftovers: 1.0.
    conflict = [[T, T, F, F], [T, T, T, F], [F, T, T, T], [F, F, T, T]]
    s = demand_shares([100, 100, 1, 1], conflict, 46.0, 1)
    assert s.tolist() == pytest.approx([4300 / 201, 4300 / 201, 43 / 201, 1.0])
    assert s[:3].sum() == pytest.approx(43.0)


def test_shares_input_checks() -> None:
    with pytest.raises(ValueError):
        demand_shares([1, 2], [[T]], 10.0, 1)
    with pytest.raises(ValueError):
        demand_shares([-1], [[T]], 10.0, 1)
    assert demand_shares([], np.zeros((0, 0), bool), 10.0, 1).shape == (0,)


@settings(max_examples=200, deadline=None)
@given(
    data=st.data(),
    n=st.integers(1, 8),
    slots=st.floats(0, 60),
    control=st.integers(0, 3),
)
def test_shares_are_feasible_and_bounded(
    data: st.DataObject, n: int, slots: float, control: int
) -> None:
    upper = data.draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))
    c = np.array(upper, dtype=bool).reshape(n, n)
    c = c | c.T
    np.fill_diagonal(c, True)
    b = np.array(data.draw(st.lists(st.integers(0, 200), min_size=n, max_size=n)))
    s = demand_shares(b, c, slots, control)
    assert np.all(s >= 0) and np.all(s <= b + 1e-9)
    assert np.all(s[b == 0] == 0)
    active = b > 0
    for j in range(n):
        members = c[j] & active
        if active[j]:
            cap = max(0.0, slots - control * members.sum())
            assert s[members].sum() <= cap + 1e-9
    if n == 1 or not c[~np.eye(n, dtype=bool)].any():  # nobody contends: each alone
        assert s == pytest.approx(np.minimum(b, max(0.0, slots - control)) * active)
