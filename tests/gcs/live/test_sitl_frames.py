"""The SITL map frames (``gcs.sitl.live_feed.SitlFrameBuilder``) from the records the agents
stream: routes, masks and pipes, without a browser or a run."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from gcs.sitl.live_feed import SitlFrameBuilder
from uav_agent.config import load_scenario
from uav_agent.core.agent import Role
from uav_agent.core.io import Record

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"
N = 4


class FakeRunner:
    """What ``observe`` reads of a ``gcs.sitl.run._Runner``."""

    def __init__(self) -> None:
        self.n = N
        self.uavs = {k: SimpleNamespace(live=True) for k in range(1, N + 1)}
        self.roles = [Role.SEARCH] * N
        self.records: list[Record] = []
        self.generated: dict[int, int] = {}
        ledger = SimpleNamespace(totals=lambda window: {"delivered": 0})
        self.bs = SimpleNamespace(radio=SimpleNamespace(ledger=ledger))

    def _positions(self) -> np.ndarray[Any, np.dtype[np.float64]]:
        return np.array([[3000.0, 200.0]] + [[3000.0, 200.0 + 500.0 * k] for k in range(1, N + 1)])


def _builder() -> SitlFrameBuilder:
    return SitlFrameBuilder(load_scenario(SCENARIOS / "sitl-small.yaml"), seed=1)


def test_a_pipe_shows_while_its_route_does_and_follows_the_pipe_records() -> None:
    runner, frames = FakeRunner(), _builder()
    runner.records += [
        Record(1.0, 3, "route_up", {"flow": 3, "route": [3, 2, 1, 0], "hops": 3}),
        Record(1.5, 3, "pipe", {"flow": 3, "pipe": [0, 1, 2, 3, 4]}),
    ]
    frames.observe(runner, 2.0)
    assert frames.frames[-1]["routes"] == {"3": [3, 2, 1, 0]}
    assert frames.frames[-1]["pipes"] == {"3": [0, 1, 2, 3, 4]}
    # A pipe record is no event of the page's list.
    assert [e["kind"] for e in frames.frames[-1]["ev"]] == ["route_up"]
    # A changed pipe replaces it; a new route drops it ([]) until its first Notify_Source.
    runner.records.append(Record(2.5, 3, "pipe", {"flow": 3, "pipe": [4, 0, 1, 2, 3]}))
    frames.observe(runner, 3.0)
    assert frames.frames[-1]["pipes"] == {"3": [0, 1, 2, 3, 4]}
    runner.records += [
        Record(3.2, 3, "pipe", {"flow": 3, "pipe": []}),
        Record(3.2, 3, "route_switch", {"flow": 3, "old": [3, 2, 1, 0], "new": [3, 4, 0]}),
    ]
    frames.observe(runner, 4.0)
    assert frames.frames[-1]["routes"] == {"3": [3, 4, 0]}
    assert frames.frames[-1]["pipes"] == {}
    runner.records.append(Record(4.5, 3, "pipe", {"flow": 3, "pipe": [0, 3, 4]}))
    frames.observe(runner, 5.0)
    assert frames.frames[-1]["pipes"] == {"3": [0, 3, 4]}
    # A broken route takes its pipe off the map, though no pipe record said so.
    runner.records.append(Record(5.5, 3, "route_break", {"flow": 3, "route": [3, 4, 0]}))
    frames.observe(runner, 6.0)
    assert frames.frames[-1]["routes"] == {} and frames.frames[-1]["pipes"] == {}


def test_a_malformed_pipe_route_or_mask_record_is_ignored() -> None:
    runner, frames = FakeRunner(), _builder()
    runner.records += [
        Record(1.0, 2, "route_up", {"flow": 2, "route": [2, 1, 0], "hops": 2}),
        Record(1.1, 2, "pipe", {"flow": 2, "pipe": [0, 1, 2]}),
        Record(1.2, 2, "pipe", {"flow": 2, "pipe": ["x", 1]}),
        Record(1.3, 1, "pipe", {"flow": 1, "pipe": "0,1"}),
        # The same check guards routes and masks: a malformed one is ignored, no crash.
        Record(1.4, 4, "route_up", {"flow": 4, "route": [4, "x", 0], "hops": 2}),
        Record(1.5, 3, "mask_on", {"flow": 2, "cell": ["a", 1], "orientation": "east_west"}),
    ]
    frames.observe(runner, 2.0)
    assert frames.frames[-1]["pipes"] == {}
    assert frames.frames[-1]["routes"] == {"2": [2, 1, 0]}
    assert frames.frames[-1]["masks"] == []
