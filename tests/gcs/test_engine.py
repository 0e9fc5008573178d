"""The in-process swarm engine: determinism, the range gate, targets, failures, behaviour."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gcs.engine import SwarmEngine
from gcs.simulate import simulate
from uav_agent.config import Scenario, load_scenario
from uav_agent.core.agent import Role, UavAgent
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.packet_types import PacketType

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def small(*overrides: str) -> Scenario:
    base = [
        "swarm.uavs=8",
        "run.duration_s=300",
        "run.metrics_start_s=100",
        "run.metrics_end_s=300",
        "targets.set=null",
        "targets.positions_m=[[3000, 900]]",
    ]
    return load_scenario(SCENARIOS / "defaults.yaml", [*base, *overrides])


def test_same_seed_gives_identical_results_and_different_seeds_differ() -> None:
    s = small()
    a = SwarmEngine(s, 3).run()
    b = SwarmEngine(s, 3).run()
    c = SwarmEngine(s, 4).run()
    assert a.metrics.scalars == b.metrics.scalars
    assert [(r.time_s, r.node_id, r.kind, r.details) for r in a.records] == [
        (r.time_s, r.node_id, r.kind, r.details) for r in b.records
    ]
    assert np.array_equal(a.metrics.visits_run, b.metrics.visits_run)
    assert a.metrics.scalars != c.metrics.scalars


def test_same_seed_twice_gives_byte_identical_metrics_json(tmp_path: Path) -> None:
    s = small("run.duration_s=200", "run.metrics_end_s=200")
    simulate(s, [1, 2], tmp_path / "a", jobs=1, show_progress=False)
    simulate(s, [1, 2], tmp_path / "b", jobs=2, show_progress=False)
    a = (tmp_path / "a" / "metrics.json").read_bytes()
    b = (tmp_path / "b" / "metrics.json").read_bytes()
    assert a == b
    for name in ("coverage.csv", "coverage.png", "visits_heatmap.png", "events.jsonl"):
        assert (tmp_path / "a" / name).stat().st_size > 0


def test_a_frame_reaches_exactly_the_nodes_within_range(monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs.engine.swarm as swarm
    from gcs.engine.radio import RangeGate

    checked = [0]

    class BruteChecked(RangeGate):
        def __init__(self, positions: np.ndarray, alive: np.ndarray, radius: float) -> None:
            super().__init__(positions, alive, radius)
            # The engine's own arrays, which it moves in place: read at each query.
            self.p, self.a, self.r = positions, alive, radius

        def receivers(self, sender: int) -> list[int]:
            heard = super().receivers(sender)
            d = np.hypot(*(self.p - self.p[sender]).T)
            expected = [
                b for b in range(len(self.p)) if b != sender and self.a[b] and d[b] <= self.r
            ]
            assert heard == expected
            checked[0] += 1
            return heard

    monkeypatch.setattr(swarm, "RangeGate", BruteChecked)
    engine = SwarmEngine(small("run.duration_s=120", "run.metrics_end_s=120"), 5)
    heard: list[tuple[int, int, float]] = []
    for agent in engine.agents:
        original = agent.on_frame

        def spy(
            now: float,
            data: bytes,
            sender: int | None = None,
            _agent: UavAgent = agent,
            _orig: Callable[[float, bytes, int | None], None] = original,
        ) -> None:
            assert sender is not None
            if data[2] == PacketType.HELLO:
                assert Hello.decode(data).node_id == sender
            here = engine.positions[_agent.node_id]
            there = engine.positions[sender]
            heard.append((sender, _agent.node_id, float(np.hypot(*(here - there)))))
            _orig(now, data, sender)

        agent.on_frame = spy  # type: ignore[method-assign]
    engine.run()
    assert heard and checked[0] > 100
    assert max(d for _, _, d in heard) <= 1000.0
    to_bs = engine.bs.counters["hellos_in"] + engine.bs.counters["control_in"]
    assert engine.frames_delivered == len(heard) + to_bs


def test_target_found_and_circled_at_the_loiter_radius() -> None:
    engine = SwarmEngine(small("run.duration_s=600", "run.metrics_end_s=600"), 2)
    engine.run()
    found = [r for r in engine.records if r.kind == "target_found"]
    assert len(found) == 1  # one target, one target UAV: the others leave it alone
    node = found[0].node_id
    agent = engine.agents[node - 1]
    assert agent.role is Role.TARGET
    centre = engine.params.grid.cell_centre(*agent.target_cell)  # type: ignore[misc]
    i = node - 1
    d = math.hypot(engine.fleet.east[i] - centre[0], engine.fleet.north[i] - centre[1])
    assert d == pytest.approx(100.0, abs=5.0)


def test_failed_uavs_fall_silent_at_their_failure_time() -> None:
    s = small(
        "failures.fraction=0.5",
        "failures.window_start_s=50",
        "failures.window_end_s=150",
        "run.duration_s=200",
        "run.metrics_end_s=200",
    )
    engine = SwarmEngine(s, 9)
    hellos_at_failure: dict[int, int] = {}
    result = engine.run(until=160.0)
    assert len(result.failures) == 4
    for node, t in result.failures.items():
        assert 50.0 <= t <= 150.0
        assert not engine.fleet.alive[node - 1]
        hellos_at_failure[node] = engine.agents[node - 1].counters["hellos_out"]
    failed = {r.node_id: r.time_s for r in result.records if r.kind == "uav_failed"}
    assert set(failed) == set(result.failures)
    for node, t in failed.items():
        assert result.failures[node] <= t <= result.failures[node] + 0.5
    engine.run(until=200.0)
    for node, count in hellos_at_failure.items():
        assert engine.agents[node - 1].counters["hellos_out"] == count
