"""Our Yen's algorithm gives networkx's sequence, path for path, on random graphs (cut at
``max_hops`` where one is given)."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.routing.k_paths import shortest_simple_paths


def _adjacency(graph: nx.Graph) -> dict[int, list[int]]:
    return {n: list(nbrs) for n, nbrs in graph.adjacency()}


@st.composite
def graphs(draw: st.DrawFn) -> nx.Graph:
    """Random undirected graphs, nodes and edges inserted in a drawn order (the order is
    what decides ties)."""
    n = draw(st.integers(2, 14))
    labels = draw(st.permutations(range(100, 100 + n)))
    pairs = list(itertools.combinations(labels, 2))
    edges = draw(st.lists(st.sampled_from(pairs), max_size=3 * n, unique=True))
    graph = nx.Graph()
    graph.add_nodes_from(labels)
    graph.add_edges_from(edges)
    return graph


@settings(max_examples=300, deadline=None)
@given(graphs(), st.data())
def test_the_same_paths_in_the_same_order_as_networkx(graph: nx.Graph, data: st.DataObject) -> None:
    nodes = list(graph.nodes)
    source = data.draw(st.sampled_from(nodes))
    target = data.draw(st.sampled_from([n for n in nodes if n != source]))
    max_hops = data.draw(st.none() | st.integers(0, 8))
    try:
        expected = list(itertools.islice(nx.shortest_simple_paths(graph, source, target), 200))
    except nx.NetworkXNoPath:
        expected = []
    if max_hops is not None:
        expected = list(itertools.takewhile(lambda p: len(p) - 1 <= max_hops, expected))
    adjacency = _adjacency(graph)
    got = list(itertools.islice(shortest_simple_paths(adjacency, source, target, max_hops), 200))
    assert got == expected


def test_a_grid_pipe_prefix_matches_and_paths_are_simple_and_non_decreasing() -> None:
    graph = nx.convert_node_labels_to_integers(nx.grid_2d_graph(5, 7))
    got = list(itertools.islice(shortest_simple_paths(_adjacency(graph), 0, 34), 300))
    expected = list(itertools.islice(nx.shortest_simple_paths(graph, 0, 34), 300))
    assert got == expected
    assert all(len(set(p)) == len(p) for p in got)
    assert [len(p) for p in got] == sorted(len(p) for p in got)


def test_no_path_yields_nothing_and_unknown_nodes_are_refused() -> None:
    graph = nx.Graph([(1, 2), (3, 4)])
    assert list(shortest_simple_paths(_adjacency(graph), 1, 4)) == []
    with pytest.raises(KeyError, match="not in the graph"):
        next(shortest_simple_paths(_adjacency(graph), 1, 9))
