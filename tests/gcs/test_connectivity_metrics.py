"""Node degree, BS-connectivity and components on scripted 4-UAV layouts, and the window.

The BS-CAP authors' definitions: BS-connected = in the BS's component of the unit-disk graph
of the UAVs plus the BS; degree and components from the UAV-only graph (the BS is neither a
neighbour nor a component).

R = 1000 m, BS at (3000, 200). Layouts of UAVs A, B, C, D:

* CHAIN: BS - A - B - C - D, 900 m apart on a line. UAV degrees A 1, B 2, C 2, D 1 (mean
  6/4); one component; every UAV reaches the BS.
* ISLANDS: BS - A - B as in the chain; C and D exactly R apart (600, 800) far away.
  Degrees A 1, B 1, C 1, D 1 (mean 1); components {A, B} and {C, D}; 2 of 4 reach the BS.
* SCATTER: everyone more than R from everyone: degrees 0, 4 components, nobody reaches the
  BS. Used outside the window, where it must change nothing.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from numpy.typing import NDArray

from gcs.metrics import SwarmMetricsRecorder, connectivity_snapshot
from uav_agent.config import Scenario
from uav_agent.mobility.grid import Grid

BS = (3000.0, 200.0)
R = 1000.0
ALL = np.ones(4, dtype=bool)

CHAIN = np.array([[3000.0, 1100.0], [3000.0, 2000.0], [3000.0, 2900.0], [3000.0, 3800.0]])
ISLANDS = np.array([[3000.0, 1100.0], [3000.0, 2000.0], [1000.0, 5000.0], [1600.0, 5800.0]])
SCATTER = np.array([[500.0, 500.0], [5500.0, 500.0], [500.0, 5500.0], [5500.0, 5500.0]])


def recorder(window: tuple[float, float]) -> SwarmMetricsRecorder:
    return SwarmMetricsRecorder(Grid(), BS, R, window, n_uavs=4, seed=7)


def feed(rec: SwarmMetricsRecorder, samples: list[tuple[float, NDArray[np.float64]]]) -> None:
    for t, pos in samples:
        rec.on_sample(t, pos, ALL)


# --- one sample -------------------------------------------------------------------------


def test_snapshot_chain() -> None:
    s = connectivity_snapshot(CHAIN, ALL, BS, R)
    assert s.degree.tolist() == [1, 2, 2, 1]  # A's link to the BS is not a UAV degree
    assert s.connected.tolist() == [True] * 4
    assert s.n_components == 1


def test_snapshot_two_islands_with_a_link_of_exactly_r() -> None:
    s = connectivity_snapshot(ISLANDS, ALL, BS, R)
    assert s.degree.tolist() == [1, 1, 1, 1]
    assert s.connected.tolist() == [True, True, False, False]
    assert s.n_components == 2


def test_snapshot_dead_uav_is_not_a_node() -> None:
    alive = np.array([True, False, True, True])  # B fails: the chain breaks after A
    s = connectivity_snapshot(CHAIN, alive, BS, R)
    assert s.degree.tolist() == [0, 0, 1, 1]
    assert s.connected.tolist() == [True, False, False, False]
    assert s.n_components == 2  # {A}, {C, D}: the BS is no component of its own


def test_snapshot_no_uav_alive_has_no_component() -> None:
    s = connectivity_snapshot(CHAIN, np.zeros(4, dtype=bool), BS, R)
    assert s.n_components == 0
    assert not s.connected.any()


def test_the_bs_links_two_uav_components_without_merging_them() -> None:
    # A and B are 1600 m apart, each 800 m from the BS: both reach the BS through it, but the
    # UAV-only graph has two components and no UAV has a neighbour.
    pos = np.array([[2200.0, 200.0], [3800.0, 200.0], [500.0, 5500.0], [5500.0, 5500.0]])
    s = connectivity_snapshot(pos, ALL, BS, R)
    assert s.connected.tolist() == [True, True, False, False]
    assert s.degree.tolist() == [0, 0, 0, 0]
    assert s.n_components == 4


@pytest.mark.parametrize("seed", range(8))
def test_snapshot_matches_networkx_on_random_layouts(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 40
    pos = rng.uniform(0.0, 6000.0, (n, 2))
    pos[:5] = rng.uniform(2000.0, 4000.0, (5, 2)) * [1.0, 0.5]  # a few near the BS
    alive = rng.random(n) > 0.15
    s = connectivity_snapshot(pos, alive, BS, R)
    live = np.flatnonzero(alive).tolist()
    uavs = nx.Graph()
    uavs.add_nodes_from(live)
    uavs.add_edges_from(
        (a, b) for a in live for b in live if a < b and np.hypot(*(pos[a] - pos[b])) <= R
    )
    with_bs = uavs.copy()
    with_bs.add_node("BS")
    with_bs.add_edges_from(("BS", a) for a in live if np.hypot(*(pos[a] - BS)) <= R)
    reach = nx.node_connected_component(with_bs, "BS") - {"BS"}
    assert s.n_components == nx.number_connected_components(uavs)
    assert s.degree.tolist() == [uavs.degree(k) if alive[k] else 0 for k in range(n)]
    assert s.connected.tolist() == [k in reach for k in range(n)]


# --- the recorder over a window ---------------------------------------------------------


def test_window_averages_ignore_samples_outside() -> None:
    # Window [1, 3): samples at 1 (chain) and 2 (islands) count 1 s each; 0 and 3 count 0.
    rec = recorder((1.0, 3.0))
    feed(rec, [(0.0, SCATTER), (1.0, CHAIN), (2.0, ISLANDS), (3.0, SCATTER)])
    m = rec.result()
    assert m.scalars["node_degree"] == pytest.approx((6 + 4) / 8)
    assert m.scalars["components"] == pytest.approx(1.5)
    assert m.scalars["bs_connected"] == pytest.approx(100.0 * 6 / 8)
    assert m.per_uav["bs_connected"] == pytest.approx([100.0, 100.0, 50.0, 50.0])
    assert m.window_observed_s == pytest.approx(2.0)
    assert m.window == (1.0, 3.0)
    assert m.seed == 7


def test_irregular_samples_weigh_by_their_interval_in_the_window() -> None:
    # Window [1, 3). The chain at t=0 holds to 1.5 (0.5 s in the window), the islands hold
    # [1.5, 2.5) (1 s), the chain at 2.5 holds [2.5, 3) of its [2.5, 4) (0.5 s).
    rec = recorder((1.0, 3.0))
    feed(rec, [(0.0, CHAIN), (1.5, ISLANDS), (2.5, CHAIN), (4.0, SCATTER)])
    m = rec.result()
    assert m.scalars["components"] == pytest.approx((1 * 1.0 + 2 * 1.0) / 2.0)
    assert m.scalars["node_degree"] == pytest.approx((6 * 1.0 + 4 * 1.0) / (4 * 2.0))
    assert m.window_observed_s == pytest.approx(2.0)


def test_last_sample_holds_for_the_previous_interval() -> None:
    rec = recorder((1.0, 10.0))
    feed(rec, [(0.0, SCATTER), (1.0, CHAIN), (2.0, ISLANDS)])
    m = rec.result()
    assert m.window_observed_s == pytest.approx(2.0)
    assert m.scalars["components"] == pytest.approx(1.5)


def test_bs_connected_pools_alive_uav_time_and_skips_dead_time() -> None:
    # Window [0, 2): t=0 chain, all alive (4 of 4 connected); t=1 B dead (1 of 3).
    rec = recorder((0.0, 2.0))
    rec.on_sample(0.0, CHAIN, ALL)
    rec.on_sample(1.0, CHAIN, np.array([True, False, True, True]))
    m = rec.result()
    assert m.scalars["bs_connected"] == pytest.approx(100.0 * 5 / 7)
    assert m.scalars["node_degree"] == pytest.approx((6 + 2) / 7)
    assert m.scalars["components"] == pytest.approx(1.5)
    assert m.per_uav["bs_connected"] == pytest.approx([100.0, 100.0, 50.0, 50.0])


def test_uav_never_alive_in_window_has_nan_percentage() -> None:
    rec = recorder((0.0, 2.0))
    dead_d = np.array([True, True, True, False])
    feed_alive = [(0.0, CHAIN), (1.0, CHAIN)]
    for t, pos in feed_alive:
        rec.on_sample(t, pos, dead_d)
    per_uav = rec.result().per_uav["bs_connected"]
    assert per_uav[:3] == pytest.approx([100.0, 100.0, 100.0])
    assert math.isnan(per_uav[3])


# --- the recorder's contract ------------------------------------------------------------


def test_result_does_not_change_the_recorder() -> None:
    rec = recorder((0.0, 10.0))
    feed(rec, [(0.0, CHAIN), (1.0, ISLANDS)])
    first = rec.result()
    again = rec.result()
    assert first.scalars == again.scalars
    rec.on_sample(2.0, SCATTER, ALL)
    later = rec.result()
    # With the sample at 2 in, islands weigh 1 s (not the assumed 1 s hold), scatter 1 s.
    assert later.scalars["components"] == pytest.approx((1 + 2 + 4) / 3)
    assert later.samples == 3


def test_positions_buffer_reuse_by_the_engine_is_safe() -> None:
    rec = recorder((0.0, 10.0))
    buf = CHAIN.copy()
    rec.on_sample(0.0, buf, ALL)
    buf[:] = SCATTER  # the engine overwrites its buffer after the call
    rec.on_sample(1.0, buf, ALL)
    assert rec.result().scalars["components"] == pytest.approx((1 + 4) / 2)


def test_bad_samples_are_refused() -> None:
    rec = recorder((0.0, 10.0))
    rec.on_sample(1.0, CHAIN, ALL)
    with pytest.raises(ValueError, match="increase"):
        rec.on_sample(1.0, CHAIN, ALL)
    with pytest.raises(ValueError, match="shape"):
        rec.on_sample(2.0, CHAIN[:3], ALL)
    with pytest.raises(ValueError, match="alive"):
        rec.on_sample(2.0, CHAIN, np.ones(4, dtype=int))
    bad = CHAIN.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        rec.on_sample(2.0, bad, ALL)
    bad_dead = np.array([False, True, True, True])
    rec.on_sample(2.0, bad, bad_dead)  # a dead UAV's position may be anything


def test_from_scenario_takes_map_bs_range_window_and_uavs() -> None:
    rec = SwarmMetricsRecorder.from_scenario(Scenario(), seed=3)
    assert (rec.window.start_s, rec.window.end_s) == (1000.0, 3000.0)
    rec.on_sample(0.0, np.full((30, 2), 3000.0), np.ones(30, dtype=bool))
    m = rec.result()
    assert m.seed == 3
    assert m.visits_run.shape == (60, 60)
    assert m.per_uav["bs_connected"].shape == (30,)


def test_with_scalars_adds_routing_metrics_and_refuses_clashes() -> None:
    rec = recorder((0.0, 10.0))
    feed(rec, [(0.0, CHAIN), (1.0, CHAIN)])
    m = rec.result()
    more = m.with_scalars({"pdr": 0.9}, per_uav={"route_up": np.zeros(4)})
    assert more.scalars["pdr"] == 0.9 and "pdr" not in m.scalars
    assert set(more.per_uav) == {"bs_connected", "route_up"}
    with pytest.raises(ValueError, match="coverage"):
        m.with_scalars({"coverage": 1.0})
