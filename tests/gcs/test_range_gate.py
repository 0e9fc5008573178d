"""The engine's range gate: Verlet neighbour lists give exactly the live nodes within R."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.engine.radio import RangeGate

R = 1000.0


def brute(positions: np.ndarray, alive: np.ndarray, sender: int) -> list[int]:
    d = positions - positions[sender]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    return [k for k in range(len(positions)) if k != sender and alive[k] and d2[k] <= R * R]


@pytest.mark.parametrize("skin", [None, 0.0, 50.0])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_receivers_match_all_pairs_while_nodes_move_and_die(skin: float | None, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 40
    positions = rng.uniform(0.0, 5000.0, (n, 2))
    alive = np.ones(n, dtype=np.bool_)
    gate = RangeGate(positions, alive, R, skin)
    velocity = rng.uniform(-40.0, 40.0, (n, 2))
    queries = 0
    for step in range(300):
        positions += velocity * 0.2  # in place, as the engine moves its array
        if step % 50 == 49:
            alive[rng.integers(1, n)] = False
        gate.new_instant()
        senders = [int(k) for k in rng.choice(np.flatnonzero(alive), 5, replace=False)]
        gate.prepare(senders[:3])
        for k in senders:
            assert gate.receivers(k) == brute(positions, alive, k)
            queries += 1
    if skin == 0.0:
        assert gate.rebuilds == 300  # no skin: every move draws the lists up again
    else:
        # Steps of up to 11 m: a 200 m skin lasts ~9 steps at least, a 50 m one ~2.
        assert 1 < gate.rebuilds < (300 // 8 if skin is None else 300 // 2)


def test_a_node_exactly_at_range_is_heard_and_one_just_beyond_is_not() -> None:
    positions = np.array([[0.0, 0.0], [R, 0.0], [0.0, np.nextafter(R, np.inf)], [300.0, 400.0]])
    alive = np.ones(4, dtype=np.bool_)
    gate = RangeGate(positions, alive, R)
    assert gate.receivers(0) == [1, 3]
    alive[3] = False
    gate.new_instant()
    assert gate.receivers(0) == [1]


def test_bad_radius_or_skin_is_refused() -> None:
    positions = np.zeros((2, 2))
    alive = np.ones(2, dtype=np.bool_)
    with pytest.raises(ValueError, match="radius"):
        RangeGate(positions, alive, 0.0)
    with pytest.raises(ValueError, match="skin"):
        RangeGate(positions, alive, R, -1.0)
