"""Spatial hash against an all-pairs oracle (Hypothesis), and components against networkx."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from gcs.spatial import components, neighbours_within, pairs_within


def brute_pairs(
    pts: NDArray[np.float64], r: float, alive: NDArray[np.bool_] | None
) -> list[tuple[int, int]]:
    """All pairs, same predicate as the module (squared distances), lexicographic order."""
    out = []
    for a, b in itertools.combinations(range(len(pts)), 2):
        if alive is not None and not (alive[a] and alive[b]):
            continue
        dx, dy = pts[a] - pts[b]
        if dx * dx + dy * dy <= r * r:
            out.append((a, b))
    return out


def as_list(i: NDArray[np.intp], j: NDArray[np.intp]) -> list[tuple[int, int]]:
    return list(zip(i.tolist(), j.tolist(), strict=True))


# --- hand-worked ------------------------------------------------------------------------


def test_chain_and_isolated_point() -> None:
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0], [1000.0, 1000.0]])
    i, j = pairs_within(pts, 100.0)
    assert as_list(i, j) == [(0, 1), (1, 2)]  # distance exactly R links (closed disk)
    assert i.dtype == np.intp and j.dtype == np.intp


def test_just_beyond_radius_is_not_a_pair() -> None:
    pts = np.array([[0.0, 0.0], [0.0, 100.0000001]])
    assert len(pairs_within(pts, 100.0)[0]) == 0


def test_points_many_bins_apart_in_x_but_same_column_never_alias() -> None:
    # Same bin row, 1 and 2 columns away: only the adjacent one may be compared.
    pts = np.array([[0.0, 0.0], [150.0, 0.0], [250.0, 0.0]])
    assert as_list(*pairs_within(pts, 100.0)) == [(1, 2)]


def test_alive_mask_excludes_points_even_with_nan_positions() -> None:
    pts = np.array([[0.0, 0.0], [np.nan, np.nan], [50.0, 0.0], [60.0, 0.0]])
    alive = np.array([True, False, True, False])
    assert as_list(*pairs_within(pts, 100.0, alive)) == [(0, 2)]


def test_empty_and_single_point() -> None:
    assert len(pairs_within(np.empty((0, 2)), 1.0)[0]) == 0
    assert len(pairs_within(np.array([[1.0, 2.0]]), 1.0)[0]) == 0


@pytest.mark.parametrize("radius", [0.0, -1.0, float("inf"), float("nan")])
def test_bad_radius_is_refused(radius: float) -> None:
    with pytest.raises(ValueError):
        pairs_within(np.zeros((2, 2)), radius)


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError):
        pairs_within(np.zeros((3, 3)), 1.0)
    with pytest.raises(ValueError):
        pairs_within(np.zeros((3, 2)), 1.0, alive=np.ones(2, dtype=bool))
    with pytest.raises(ValueError):
        pairs_within(np.array([[0.0, 0.0], [np.inf, 0.0]]), 1.0)


def test_neighbours_within_hand_worked() -> None:
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.1], [-5.0, 0.0]])
    assert neighbours_within(pts, (0.0, 0.0), 5.0).tolist() == [0, 1, 3]
    alive = np.array([True, False, True, True])
    assert neighbours_within(pts, (0.0, 0.0), 5.0, alive).tolist() == [0, 3]


# --- property tests against all pairs -----------------------------------------------------

coords = st.floats(-5000.0, 5000.0, allow_nan=False, allow_infinity=False)
# Points on a 100 m lattice with radius a multiple of 100 m: many distances are exactly R.
lattice = st.integers(-30, 30).map(lambda k: 100.0 * k)


@st.composite
def point_sets(
    draw: st.DrawFn,
) -> tuple[NDArray[np.float64], float, NDArray[np.bool_] | None]:
    n = draw(st.integers(0, 60))
    on_lattice = draw(st.booleans())
    element = lattice if on_lattice else coords
    pts = np.array([[draw(element), draw(element)] for _ in range(n)], dtype=np.float64)
    pts = pts.reshape(n, 2)
    if on_lattice:
        radius = 100.0 * draw(st.integers(1, 10))
    else:
        radius = draw(st.floats(0.5, 4000.0, allow_nan=False))
    alive = None
    if draw(st.booleans()):
        alive = np.array([draw(st.booleans()) for _ in range(n)], dtype=np.bool_)
    return pts, radius, alive


@settings(max_examples=400, deadline=None)
@given(point_sets())
def test_pairs_within_matches_all_pairs(
    case: tuple[NDArray[np.float64], float, NDArray[np.bool_] | None],
) -> None:
    pts, radius, alive = case
    i, j = pairs_within(pts, radius, alive)
    assert as_list(i, j) == brute_pairs(pts, radius, alive)


@settings(max_examples=200, deadline=None)
@given(point_sets(), st.tuples(coords, coords))
def test_neighbours_within_matches_brute_force(
    case: tuple[NDArray[np.float64], float, NDArray[np.bool_] | None],
    q: tuple[float, float],
) -> None:
    pts, radius, alive = case
    expected = [
        k
        for k in range(len(pts))
        if (alive is None or alive[k])
        and (pts[k, 0] - q[0]) ** 2 + (pts[k, 1] - q[1]) ** 2 <= radius * radius
    ]
    assert neighbours_within(pts, q, radius, alive).tolist() == expected


# --- components -------------------------------------------------------------------------


def test_components_hand_worked() -> None:
    # 0-1-2 chain, 3 alone, 4-5 pair (edge given as (5, 4)), 6 alone.
    labels = components(7, [0, 1, 5], [1, 2, 4])
    assert labels.tolist() == [0, 0, 0, 1, 2, 2, 3]


def test_components_long_chain_given_backwards() -> None:
    n = 200
    i = np.arange(n - 1, 0, -1)
    labels = components(n, i, i - 1)
    assert labels.tolist() == [0] * n


def test_components_no_nodes_and_bad_edges() -> None:
    assert components(0, [], []).tolist() == []
    with pytest.raises(ValueError):
        components(3, [0], [3])
    with pytest.raises(ValueError):
        components(3, [0, 1], [2])


@settings(max_examples=400, deadline=None)
@given(
    st.integers(1, 40).flatmap(
        lambda n: st.tuples(
            st.just(n),
            st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=80),
        )
    )
)
def test_components_match_networkx(case: tuple[int, list[tuple[int, int]]]) -> None:
    n, edges = case
    i = np.array([a for a, _ in edges], dtype=np.intp)
    j = np.array([b for _, b in edges], dtype=np.intp)
    labels = components(n, i, j)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(edges)
    expected = sorted(sorted(c) for c in nx.connected_components(g))
    # Components numbered by their smallest node.
    expected.sort(key=lambda c: c[0])
    for label, members in enumerate(expected):
        assert sorted(np.flatnonzero(labels == label).tolist()) == members
    assert int(labels.max()) + 1 == len(expected)
