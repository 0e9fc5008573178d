"""Routing in the in-process engine: flows, accounting, schemes, the TDMA channel's effects.

The protocol details are tested per scheme in tests/uav_agent/test_routing_*.py; here the
whole stack runs (agent cores, radio layers, the data channel, the range gate) and the tests
check what only the whole can show: data reaches the BS, every packet is accounted for,
runs are reproducible, and a shared relay is a bottleneck.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from gcs.engine import SwarmEngine
from gcs.engine.swarm import EngineOptions
from uav_agent.config import Scenario, load_scenario
from uav_agent.radio.ledger import FATES

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
Array = npt.NDArray[np.float64]


def scenario(*overrides: str) -> Scenario:
    base = [
        "swarm.uavs=8",
        "run.duration_s=300",
        "run.metrics_start_s=0",
        "run.metrics_end_s=300",
        "targets.set=null",
        "targets.positions_m=[[3000, 1500]]",
    ]
    return load_scenario(SCENARIOS / "defaults.yaml", [*base, *overrides])


def static(points: list[tuple[float, float]]) -> Callable[[float], tuple[Array, Array]]:
    """A script holding every UAV still at ``points``."""
    pos = np.asarray(points, dtype=np.float64)
    vel = np.zeros_like(pos)
    return lambda t: (pos, vel)


def totals(result: object) -> dict[str, int]:
    ledger = result.ledger  # type: ignore[attr-defined]
    out = {"generated": 0, **{f: 0 for f in FATES}}
    for flow in ledger.flows():
        for key, value in ledger.counts(flow, window=True).items():
            out[key] += value
    return out


@pytest.mark.parametrize("scheme", ["aodv", "pipe", "tc-pipe", "relay"])
def test_a_static_chain_delivers_the_flow_and_accounts_for_every_packet(scheme: str) -> None:
    # BS at (3000, 200); UAV 1 sits on the target 1.3 km north: two hops via UAV 2.
    points = [(3000.0, 1550.0), (3000.0, 850.0)] + [(500.0 + 100 * k, 5500.0) for k in range(6)]
    s = scenario(
        f"routing.scheme={scheme}",
        "radio.data_rate_mbps=1.0",
        "run.duration_s=120",
        "run.metrics_end_s=120",
    )
    result = SwarmEngine(s, 1, options=EngineOptions(script=static(points))).run()
    t = totals(result)
    assert t["generated"] > 0
    assert t["generated"] == sum(t[f] for f in FATES)
    m = result.metrics.scalars
    assert m["flows"] == 1
    assert m["pdr"] > 90.0
    assert m["route_length"] == pytest.approx(2.0)
    assert m["route_breaks"] == 0
    # UAV 2 forwards the RREP: under Relay it holds the role from then to the end.
    assert m["relays_used"] == (1.0 if scheme == "relay" else 0.0)
    if scheme == "relay":
        assert 0.5 < m["relays_mean"] <= 1.0


def test_two_flows_through_one_relay_at_3_5_mbps_lose_more_than_one_flow() -> None:
    # Two sources 700 m either side of a relay that is 700 m from the BS: every packet of
    # both flows crosses the relay, and all three contend within two hops.
    relay = (3000.0, 900.0)
    one = [(3000.0, 1550.0), relay] + [(500.0 + 100 * k, 5500.0) for k in range(6)]
    two = [(3000.0, 1550.0), relay, (2400.0, 1250.0)] + [
        (500.0 + 100 * k, 5500.0) for k in range(5)
    ]
    common = [
        "radio.data_rate_mbps=3.5",
        "routing.scheme=aodv",
        "run.duration_s=120",
        "run.metrics_end_s=120",
    ]
    single = SwarmEngine(scenario(*common), 1, options=EngineOptions(script=static(one))).run()
    double = SwarmEngine(
        scenario(*common, "targets.positions_m=[[3000, 1500], [2400, 1250]]"),
        1,
        options=EngineOptions(script=static(two)),
    ).run()
    assert single.metrics.scalars["flows"] == 1
    assert double.metrics.scalars["flows"] == 2
    assert double.metrics.scalars["pdr"] < single.metrics.scalars["pdr"]


def test_routing_runs_are_reproducible() -> None:
    s = scenario("routing.scheme=tc-pipe", "radio.data_rate_mbps=2.0")
    a = SwarmEngine(s, 5).run()
    b = SwarmEngine(s, 5).run()
    assert a.metrics.scalars == b.metrics.scalars
    assert [(r.time_s, r.node_id, r.kind) for r in a.records] == [
        (r.time_s, r.node_id, r.kind) for r in b.records
    ]


def test_a_relay_that_leaves_breaks_the_route_and_another_relay_takes_over() -> None:
    # Two relays between the source and the BS; relay 2 flies off at 60 s (jumps 3 km away
    # in the script): the link break is detected by the missing acknowledgement, packets in
    # flight are lost as "link", and the flow comes back over relay 3.
    base = [(3000.0, 1550.0), (3000.0, 900.0), (3100.0, 880.0)]
    far = [(500.0 + 100 * k, 5500.0) for k in range(5)]

    def script(t: float) -> tuple[Array, Array]:
        pts = list(base)
        if t >= 60.0:
            pts[1] = (6000.0, 3000.0)
        pos = np.asarray(pts + far, dtype=np.float64)
        return pos, np.zeros_like(pos)

    s = scenario(
        "routing.scheme=aodv",
        "radio.data_rate_mbps=1.0",
        "run.duration_s=120",
        "run.metrics_end_s=120",
    )
    result = SwarmEngine(s, 2, options=EngineOptions(script=script)).run()
    kinds = [(r.kind, r.details.get("route")) for r in result.records if r.kind.startswith("route")]
    ups = [route for kind, route in kinds if kind == "route_up"]
    # The flood reaches the BS first through the lower id: relay 2, until it leaves.
    assert ups[0] == [1, 2, 0]
    assert ups[-1] == [1, 3, 0]
    breaks = [r for r in result.records if r.kind == "route_break"]
    assert [b.details["reason"] for b in breaks] == ["link"]
    assert 59.8 < breaks[0].time_s <= 60.0
    t = totals(result)
    assert t["link"] > 0
    assert t["generated"] == sum(t[f] for f in FATES)
    assert result.metrics.scalars["pdr"] > 80.0
