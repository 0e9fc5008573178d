"""TDMA geometry: slots per frame and h-hop conflicts. Worked by hand (schedules:
test_radio_schedule.py)."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.radio.tdma import conflict_matrix, slots_per_frame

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
