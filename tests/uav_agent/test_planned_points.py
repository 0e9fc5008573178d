"""The planned-points share (type 12) and the planned map the gossip rule builds from it."""

from __future__ import annotations

from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.uav_agent.test_hello import MINIMAL
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.packet_types import WireFormatError
from uav_agent.mesh.planned_map import PlannedMap
from uav_agent.mesh.planned_points import (
    MAX_ENTRIES,
    PlannedPoint,
    PlannedPointsShare,
    age_code,
)

# Node 7 knows node 3's next-waypoint cell (10, 20) from a report 1.5 s old, and its own (11, 20).
SHARE = PlannedPointsShare(7, (PlannedPoint(3, (10, 20), 15), PlannedPoint(7, (11, 20), 0)))
SHARE_HEX = (
    "50030c000d"  # header: magic, version 3, type 12 (PLANNED_POINTS), body 13 bytes
    "000702"  # sender 7, 2 entries
    "00030a140f"  # node 3, cell (10, 20), age 15 x 0.1 s
    "00070b1400"  # node 7, cell (11, 20), age 0
)


def test_pinned_vector() -> None:
    assert SHARE.encode().hex() == SHARE_HEX
    assert PlannedPointsShare.decode(bytes.fromhex(SHARE_HEX)) == SHARE
    assert SHARE.entries[0].age_s == pytest.approx(1.5)


def test_an_empty_share() -> None:
    data = PlannedPointsShare(0, ()).encode()
    assert data.hex() == "50030c0003000000"
    assert PlannedPointsShare.decode(data) == PlannedPointsShare(0, ())


@pytest.mark.parametrize(
    ("entries", "field"),
    [
        ((PlannedPoint(3, (1, 1), 0), PlannedPoint(3, (2, 2), 0)), "entry.node_id"),
        ((PlannedPoint(4, (1, 1), 0), PlannedPoint(3, (2, 2), 0)), "entry.node_id"),
        ((PlannedPoint(3, (255, 1), 0),), "entry.cell"),
        ((PlannedPoint(3, (1, 1), 256),), "entry.age"),
        ((PlannedPoint(0x10000, (1, 1), 0),), "entry.node_id"),
    ],
)
def test_non_canonical_entries_are_refused(entries: tuple[PlannedPoint, ...], field: str) -> None:
    with pytest.raises(WireFormatError, match=rf"PlannedPointsShare\.{field}"):
        PlannedPointsShare(1, entries).encode()


def test_too_many_entries_are_refused() -> None:
    entries = tuple(PlannedPoint(n, (0, 0), 0) for n in range(MAX_ENTRIES + 1))
    with pytest.raises(WireFormatError, match=r"PlannedPointsShare\.count"):
        PlannedPointsShare(1, entries).encode()


@pytest.mark.parametrize("cut", [1, 5])
def test_a_body_that_disagrees_with_its_count_is_refused(cut: int) -> None:
    data = bytearray.fromhex(SHARE_HEX)[:-cut]
    data[3:5] = (len(data) - 5).to_bytes(2, "big")
    with pytest.raises(WireFormatError, match=r"PlannedPointsShare\.count"):
        PlannedPointsShare.decode(bytes(data))


@pytest.mark.parametrize(
    ("age_s", "code"), [(0.0, 0), (0.3, 3), (0.30001, 4), (1.05, 11), (25.5, 255), (99.0, 255)]
)
def test_ages_round_up_to_the_next_step(age_s: float, code: int) -> None:
    assert age_code(age_s) == code


def test_a_negative_age_is_refused() -> None:
    with pytest.raises(WireFormatError, match="age"):
        age_code(-0.1)


@settings(max_examples=100, deadline=None)
@given(
    st.dictionaries(
        st.integers(0, 0xFFFF),
        st.tuples(st.integers(0, 254), st.integers(0, 254), st.integers(0, 255)),
        max_size=40,
    ),
    st.integers(0, 0xFFFF),
)
def test_round_trip(entries: dict[int, tuple[int, int, int]], sender: int) -> None:
    share = PlannedPointsShare(
        sender, tuple(PlannedPoint(n, (ix, iy), a) for n, (ix, iy, a) in sorted(entries.items()))
    )
    data = share.encode()
    assert len(data) == 5 + 3 + 5 * len(entries)
    assert PlannedPointsShare.decode(data) == share


def _hello(node: int, cell: tuple[int, int] | None) -> Hello:
    return replace(MINIMAL, node_id=node, next_waypoint_cell=cell)


def test_the_youngest_report_of_each_node_wins() -> None:
    m = PlannedMap(own_id=1, max_age_s=10.0)
    assert m.on_hello(100.0, _hello(5, (4, 4)))
    # A relayed report of node 5 made before its Hello: older, ignored.
    assert not m.on_share(101.0, PlannedPointsShare(9, (PlannedPoint(5, (3, 3), 20),)))
    assert m.cells(101.0) == {5: (4, 4)}
    # One made after it (0.5 s old at 101.0, so made at 100.5): taken, and news.
    assert m.on_share(101.0, PlannedPointsShare(9, (PlannedPoint(5, (6, 6), 5),)))
    assert m.cells(101.0) == {5: (6, 6)}
    # A younger report of the same cell is taken, but is no news.
    assert not m.on_hello(102.0, _hello(5, (6, 6)))


def test_reports_of_itself_and_empty_hellos_are_not_kept() -> None:
    m = PlannedMap(own_id=1, max_age_s=10.0)
    m.on_share(5.0, PlannedPointsShare(9, (PlannedPoint(1, (3, 3), 0),)))
    m.on_hello(5.0, _hello(4, None))
    assert m.cells(5.0) == {}
    assert len(m) == 0


def test_reports_are_forgotten_after_the_age_limit() -> None:
    m = PlannedMap(own_id=1, max_age_s=10.0)
    share = PlannedPointsShare(9, (PlannedPoint(5, (3, 3), 40), PlannedPoint(6, (2, 2), 0)))
    assert m.on_share(0.0, share)  # two UAVs it did not know: news
    assert not m.on_share(0.0, share)  # the same again: none
    assert set(m.cells(6.0)) == {5, 6}  # node 5's report was made at -4 s
    assert set(m.cells(6.5)) == {6}
    assert m.cells(10.5) == {}


def test_the_share_relays_each_report_with_its_age_and_adds_its_own() -> None:
    m = PlannedMap(own_id=4, max_age_s=10.0)
    m.on_hello(10.0, _hello(8, (7, 7)))
    m.on_share(10.0, PlannedPointsShare(8, (PlannedPoint(2, (1, 1), 12),)))
    share = m.share(11.25, own_cell=(5, 5))
    # Node 2: 1.2 s old at 10.0, so 2.45 s at 11.25, sent as 2.5 s; node 8: 1.25 s, as 1.3 s.
    assert share == PlannedPointsShare(
        4, (PlannedPoint(2, (1, 1), 25), PlannedPoint(4, (5, 5), 0), PlannedPoint(8, (7, 7), 13))
    )
    # What a neighbour learns from it is never younger than the truth.
    other = PlannedMap(own_id=2, max_age_s=10.0)
    other.on_share(11.25, share)
    assert other.cells(11.25) == {4: (5, 5), 8: (7, 7)}


def test_a_full_share_keeps_the_youngest_reports() -> None:
    m = PlannedMap(own_id=0, max_age_s=25.0)
    entries = tuple(PlannedPoint(n, (n % 200, 0), n % 200) for n in range(1, 301))
    for chunk in (entries[:150], entries[150:]):
        m.on_share(0.0, PlannedPointsShare(999, chunk))
    share = m.share(0.0, own_cell=(9, 9))
    assert len(share.entries) == MAX_ENTRIES
    ages = sorted(e.age_code for e in share.entries)
    dropped = sorted(e.age_code for e in entries if e not in share.entries)
    assert ages[-1] <= dropped[0]
    assert [e.node_id for e in share.entries] == sorted(e.node_id for e in share.entries)
    PlannedPointsShare.decode(share.encode())


def test_the_age_limit_must_fit_the_wire() -> None:
    with pytest.raises(ValueError, match="max_age_s"):
        PlannedMap(own_id=0, max_age_s=30.0)
