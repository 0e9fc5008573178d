"""Neighbour table: expiry timing, hop count as a distance vector, Hello jitter."""

from __future__ import annotations

import random

import numpy as np
import pytest

from uav_agent.mesh.hello import Hello
from uav_agent.mesh.neighbours import NeighbourParams, NeighbourTable, hello_interval
from uav_agent.mobility.grid import Grid

BS_ID = 0


def hello(
    node_id: int, hop: int | None, t: float = 0.0, wp: tuple[int, int] | None = None
) -> Hello:
    return Hello(
        node_id=node_id,
        send_time_s=t,
        position=(1000.0 * node_id, 500.0),
        velocity=(20.0, 0.0),
        patch_centre_cell=(10 * node_id, 5),
        patch=(0,) * 25,
        hop_count=hop,
        energy_pct=90.0,
        il=0,
        next_waypoint_cell=wp,
    )


# --- expiry -----------------------------------------------------------------------------


def test_expiry_after_two_missed_periods() -> None:
    table = NeighbourTable(1)
    assert table.params.expiry_s == 4.0
    assert table.on_hello(hello(2, 1, t=10.0), now=10.0) is True
    assert table.get_timer() == 14.0
    assert table.get(2, now=13.999) is not None
    assert table.get(2, now=14.0) is None  # live strictly before heard + 4 s
    assert table.handle_timer(13.999) == ()
    assert len(table) == 1
    assert table.handle_timer(14.0) == (2,)
    assert len(table) == 0 and table.get_timer() is None


def test_refresh_extends_lifetime_and_is_not_new() -> None:
    table = NeighbourTable(1)
    table.on_hello(hello(2, 1, t=0.0), now=0.0)
    assert table.on_hello(hello(2, 1, t=2.1), now=2.1) is False
    assert table.get_timer() == pytest.approx(6.1)
    assert table.handle_timer(5.0) == ()
    assert [r.node_id for r in table.live(6.0)] == [2]
    assert table.live(6.1) == ()


def test_neighbour_back_after_expiry_counts_as_new() -> None:
    table = NeighbourTable(1)
    table.on_hello(hello(2, 1, t=0.0), now=0.0)
    assert table.on_hello(hello(2, 1, t=5.0), now=5.0) is True  # expired at 4.0, not yet removed


def test_grace_and_period_parameters() -> None:
    params = NeighbourParams(hello_period_s=1.0, missed_periods=3, expiry_grace_s=0.2)
    assert params.expiry_s == pytest.approx(3.2)
    table = NeighbourTable(1, params=params)
    table.on_hello(hello(2, 1), now=0.0)
    assert table.get(2, 3.19) is not None and table.get(2, 3.2) is None


def test_own_and_stale_hellos_ignored() -> None:
    table = NeighbourTable(1)
    assert table.on_hello(hello(1, 0), now=0.0) is False
    assert len(table) == 0
    table.on_hello(hello(2, 3, t=8.0), now=8.0)
    table.on_hello(hello(2, 1, t=6.0), now=8.5)  # reordered: older than the held one
    rec = table.get(2, 9.0)
    assert rec is not None and rec.hello.hop_count == 3 and rec.heard_at_s == 8.0


# --- hop count --------------------------------------------------------------------------


def test_bs_hop_count_is_zero_and_lonely_node_has_none() -> None:
    assert NeighbourTable(BS_ID, is_bs=True).hop_count(0.0) == 0
    assert NeighbourTable(5).hop_count(0.0) is None


def test_hop_count_takes_one_plus_best_neighbour() -> None:
    table = NeighbourTable(9)
    table.on_hello(hello(3, 4), now=0.0)
    table.on_hello(hello(4, 2), now=0.0)
    table.on_hello(hello(5, None), now=0.0)
    assert table.hop_count(1.0) == 3
    best = table.best_bs_neighbour(1.0)
    assert best is not None and best.node_id == 4


def run_chain(tables: dict[int, NeighbourTable], links: list[tuple[int, int]], now: float) -> None:
    """One Hello round: every node announces its current hop count to its chain neighbours."""
    announced = {n: t.hop_count(now) for n, t in tables.items()}
    for a, b in links:
        tables[b].on_hello(hello(a, announced[a], t=now), now)
        tables[a].on_hello(hello(b, announced[b], t=now), now)


def test_hop_count_over_a_chain() -> None:
    # BS(0) - 1 - 2 - 3: hop counts settle to 1, 2, 3, one more node per Hello round.
    tables = {0: NeighbourTable(0, is_bs=True), **{n: NeighbourTable(n) for n in (1, 2, 3)}}
    links = [(0, 1), (1, 2), (2, 3)]
    history = []
    for k in range(4):
        run_chain(tables, links, now=2.0 * k)
        history.append([tables[n].hop_count(2.0 * k) for n in (1, 2, 3)])
    assert history[0] == [1, None, None]
    assert history[1] == [1, 2, None]
    assert history[2] == [1, 2, 3]
    assert history[3] == [1, 2, 3]


def test_chain_loses_route_when_bs_goes_silent() -> None:
    # After the BS stops, node 1 keeps its BS entry for 4 s, then counts up through the
    # others' stale announcements; max_hop_count bounds the count to infinity.
    params = NeighbourParams(max_hop_count=6)
    tables = {
        0: NeighbourTable(0, is_bs=True),
        **{n: NeighbourTable(n, params=params) for n in (1, 2, 3)},
    }
    t = 0.0
    for _ in range(4):
        run_chain(tables, [(0, 1), (1, 2), (2, 3)], t)
        t += 2.0
    del tables[0]
    rounds_to_none = None
    for k in range(30):
        for table in tables.values():
            table.handle_timer(t)
        run_chain(tables, [(1, 2), (2, 3)], t)
        if all(tables[n].hop_count(t) is None for n in (1, 2, 3)):
            rounds_to_none = k
            break
        t += 2.0
    # Node 1 drops the BS at 8 s; then 1, 2, 3 count up on each other's stale counts
    # ([3, 4, 3], [5, 4, 5], [5, 6, 5], [None, 6, None]) until all pass max_hop_count = 6.
    assert rounds_to_none == 5


def test_hop_counts_above_max_count_as_no_route() -> None:
    table = NeighbourTable(9, params=NeighbourParams(max_hop_count=15))
    table.on_hello(hello(3, 15), now=0.0)
    assert table.hop_count(0.0) is None
    table.on_hello(hello(4, 14), now=0.0)
    assert table.hop_count(0.0) == 15


# --- views for the mobility models ------------------------------------------------------


def test_mobility_views_use_cell_centres_and_reception_time() -> None:
    table = NeighbourTable(1)
    table.on_hello(hello(2, 1, t=3.0, wp=(12, 7)), now=3.25)
    table.on_hello(hello(3, None, t=3.0), now=3.5)
    views = table.mobility_views(4.0, Grid())
    assert [v.node_id for v in views] == [2, 3]
    assert views[0].next_waypoint == (1250.0, 750.0)
    assert views[0].fix_time_s == 3.25
    assert views[0].predicted_position(4.25) == pytest.approx((2020.0, 500.0))
    assert views[1].next_waypoint is None and views[1].planned_position == (3000.0, 500.0)
    assert views[1].hop_count is None


# --- Hello jitter -----------------------------------------------------------------------


@pytest.mark.parametrize("make", [random.Random, np.random.default_rng])
def test_hello_interval_is_jittered_within_bounds_and_seeded(make: type) -> None:
    params = NeighbourParams(hello_period_s=2.0, hello_jitter_s=0.2)
    draws = [hello_interval(make(11), params) for _ in range(3)]
    assert draws[0] == draws[1] == draws[2]  # same seed, same draw
    rng = make(5)
    many = [hello_interval(rng, params) for _ in range(2000)]
    assert min(many) >= 1.8 and max(many) <= 2.2
    assert len(set(many)) > 1000  # actually jittered
    assert sum(many) / len(many) == pytest.approx(2.0, abs=0.01)


def test_params_validation() -> None:
    with pytest.raises(ValueError):
        NeighbourParams(hello_period_s=2.0, hello_jitter_s=2.0)
    with pytest.raises(ValueError):
        NeighbourParams(missed_periods=0)
    with pytest.raises(ValueError):
        NeighbourParams(max_hop_count=255)
