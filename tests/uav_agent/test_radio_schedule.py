"""The TDMA frame schedule: conflict-free slots, shared by demand, on chains and random graphs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.radio.schedule import FrameSchedule, frame_schedule, frame_shares, whole_slots
from uav_agent.radio.tdma import conflict_matrix

R_M = 1000.0


def chain_conflicts(n: int, hops: int = 2) -> np.ndarray:
    """Conflicts of ``n`` transmitters 600 m apart on a line (each hears its neighbours)."""
    pts = np.array([(600.0 * k, 0.0) for k in range(n)])
    return conflict_matrix(pts, pts, R_M, hops=hops)


def test_whole_slots() -> None:
    assert whole_slots(91.66666666666667) == 91
    assert whole_slots(3.0 - 1e-12) == 3  # a sum an ulp short of a whole slot
    assert whole_slots(0.5) == 0


def test_a_saturated_chain_gets_three_colours() -> None:
    # 2-hop conflicts along a chain: every three consecutive nodes conflict pairwise, so a
    # colouring with 3 colours is optimal: (91 - 3 control) / 3 = 29.3 data slots each.
    c = chain_conflicts(8)
    s = frame_schedule([500] * 8, c, 91, 1)
    assert s.conflicts(c) == []
    assert s.data_slots.min() >= 29
    # Every triple of consecutive nodes fills the frame (no slot wasted where all conflict).
    counts = s.slot_counts
    assert all(counts[i : i + 3].sum() >= 90 for i in range(6))


def test_shares_follow_demand_and_never_exceed_it() -> None:
    c = chain_conflicts(3)  # one clique of 3
    s = frame_schedule([10, 80, 40], c, 91, 1)
    assert s.conflicts(c) == []
    data = s.data_slots
    # Over-booked clique: (91 - 3) slots in proportion to demand, 88 x (10, 80, 40) / 130,
    # each rounded down, the slot the rounding left handed to the most unmet.
    assert data.tolist() == pytest.approx([6.77, 54.15, 27.08], abs=1.0)
    assert data.sum() == 88
    # Under-booked: every node gets its whole demand.
    assert frame_schedule([10, 30, 20], c, 91, 1).data_slots.tolist() == [10, 30, 20]


def test_idle_nodes_take_no_slot_and_each_active_node_keeps_control() -> None:
    c = chain_conflicts(4)
    s = frame_schedule([0, 5, 0, 0.5], c, 91, 2)
    assert s.slot_counts.tolist() == [0, 7, 0, 2]  # 0.5 packets: control slots only
    assert s.data_slots.tolist() == [0.0, 5.0, 0.0, 0.0]


def test_frame_schedule_input_checks() -> None:
    with pytest.raises(ValueError):
        frame_schedule([1, 2], np.ones((1, 1), bool), 91, 1)
    with pytest.raises(ValueError):
        frame_schedule([-1], np.ones((1, 1), bool), 91, 1)
    with pytest.raises(ValueError):
        frame_schedule([1], np.ones((1, 1), bool), -1, 1)
    empty = frame_schedule([], np.zeros((0, 0), bool), 91, 1)
    assert empty.masks == ()


def test_frame_shares_counts_only_data_nodes_as_relaying_interference() -> None:
    # Transmitters 0 m and 1800 m apart: in conflict only through a node within R of both.
    tx = np.array([[0.0, 0.0], [1800.0, 0.0]])
    kw = {"slots_per_frame": 91.67, "control_slots": 1, "hops": 2}
    apart = frame_shares(tx, np.zeros((0, 2)), [500, 500], R_M, **kw)  # type: ignore[arg-type]
    assert apart.tolist() == [90.0, 90.0]
    # A listener (a receiver of data, the BS) at 900 m joins them: they share the frame.
    joined = frame_shares(tx, [[900.0, 0.0]], [500, 500], R_M, **kw)  # type: ignore[arg-type]
    assert joined.sum() <= 89.0 and joined.min() >= 44.0
    # One hop of interference: the listener does not join them.
    one = frame_shares(tx, [[900.0, 0.0]], [500, 500], R_M, **{**kw, "hops": 1})  # type: ignore[arg-type]
    assert one.tolist() == [90.0, 90.0]


def check(s: FrameSchedule, c: np.ndarray, demand: np.ndarray, control: int) -> None:
    assert s.conflicts(c) == []
    # Double-check against the slot matrix: conflicting pairs never share a slot.
    m = s.slot_matrix().astype(np.int64)
    together = m @ m.T
    off = c & ~np.eye(len(demand), dtype=bool)
    assert not np.any(together[off])
    counts = s.slot_counts
    assert np.all(counts <= control + np.floor(demand + 1e-9))
    assert np.all(counts[demand == 0] == 0)
    assert np.all(counts <= s.slots)


@settings(max_examples=200, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(0, 4000), st.floats(0, 4000)), min_size=1, max_size=16),
    demand=st.lists(st.integers(0, 120), min_size=16, max_size=16),
    hops=st.integers(1, 3),
    control=st.integers(0, 2),
    slots=st.integers(0, 91),
)
def test_no_two_conflicting_nodes_share_a_slot_on_random_graphs(
    pts: list[tuple[float, float]], demand: list[int], hops: int, control: int, slots: int
) -> None:
    p = np.array(pts)
    c = conflict_matrix(p, p, R_M, hops=hops)
    d = np.array(demand[: len(pts)], dtype=np.float64)
    check(frame_schedule(d, c, slots, control), c, d, control)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n=st.integers(1, 10))
def test_no_two_conflicting_nodes_share_a_slot_on_arbitrary_conflict_graphs(
    data: st.DataObject, n: int
) -> None:
    # Any symmetric conflict matrix, chordal or not (first fit must stay feasible).
    upper = data.draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))
    c = np.array(upper, dtype=bool).reshape(n, n)
    c = c | c.T
    np.fill_diagonal(c, True)
    d = np.array(data.draw(st.lists(st.floats(0, 150), min_size=n, max_size=n)))
    check(frame_schedule(d, c, 91, 1), c, d, 1)


# --- earliest deadline first across nodes ---------------------------------------------------


def test_with_a_deadline_split_the_packets_due_first_take_their_slots() -> None:
    c = chain_conflicts(3)  # one clique of 3: 88 data slots
    demand = [60, 60, 60]
    # Node 2's packets are all due first, node 0's next, node 1's last.
    due = [[(5, 60)], [(7, 60)], [(4, 60)]]
    s = frame_schedule(demand, c, 91, 1, due=due)
    assert s.conflicts(c) == []
    assert s.data_slots.tolist() == [28.0, 0.0, 60.0]
    # Without the split the same demand shares in proportion: a third each.
    assert frame_schedule(demand, c, 91, 1).data_slots.tolist() == pytest.approx(
        [29.3, 29.3, 29.3], abs=1.0
    )


def test_packets_of_one_deadline_class_share_in_proportion() -> None:
    c = chain_conflicts(3)
    # 20 of node 0's packets are due before anything else; then 40 of node 0's and all of
    # node 1's share class 6 (120 packets for the 68 slots left: 40 : 80).
    s = frame_schedule([60, 80, 30], c, 91, 1, due=[[(5, 20), (6, 40)], [(6, 80)], [(9, 30)]])
    data = s.data_slots.tolist()
    assert data[0] == pytest.approx(20 + 68 * 40 / 120, abs=1.0)
    assert data[1] == pytest.approx(68 * 80 / 120, abs=1.0)
    assert data[2] == 0.0
    assert sum(data) == 88


def test_a_split_that_misses_the_demand_is_refused() -> None:
    c = chain_conflicts(2)
    with pytest.raises(ValueError, match="deadline split"):
        frame_schedule([10, 10], c, 91, 1, due=[[(1, 10)], [(1, 4)]])
    with pytest.raises(ValueError, match="deadline splits"):
        frame_schedule([10, 10], c, 91, 1, due=[[(1, 10)]])


@settings(max_examples=200, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(0, 4000), st.floats(0, 4000)), min_size=1, max_size=16),
    splits=st.lists(
        st.lists(st.tuples(st.integers(0, 6), st.integers(1, 60)), max_size=3),
        min_size=16,
        max_size=16,
    ),
    hops=st.integers(1, 3),
    control=st.integers(0, 2),
)
def test_earliest_deadline_shares_stay_conflict_free_and_edf(
    pts: list[tuple[float, float]],
    splits: list[list[tuple[int, int]]],
    hops: int,
    control: int,
) -> None:
    p = np.array(pts)
    c = conflict_matrix(p, p, R_M, hops=hops)
    due = []
    for pairs in splits[: len(pts)]:
        merged: dict[int, int] = {}
        for cls, n in pairs:
            merged[cls] = merged.get(cls, 0) + n
        due.append(sorted(merged.items()))
    d = np.array([sum(n for _, n in pairs) for pairs in due], dtype=np.float64)
    s = frame_schedule(d, c, 91, control, due=due)
    check(s, c, d, control)
    # EDF across nodes: a node whose every packet is due before any other node's takes its
    # whole demand, or as much as its sets hold (each at most ``control`` a node short).
    data = s.data_slots
    active = [i for i, pairs in enumerate(due) if pairs]
    for i in active:
        others = [due[j][0][0] for j in active if j != i]
        if others and due[i][-1][0] < min(others):
            assert data[i] >= min(d[i], 91 - control * len(active))
