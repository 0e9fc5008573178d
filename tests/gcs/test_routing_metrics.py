"""Routing metrics on hand-built records and a fake packet ledger (numbers worked by hand)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest

from gcs.metrics import (
    CONTROL_PACKET_TYPES,
    OTHER_CONTROL_TYPES,
    ROUTING_METRICS,
    SWARM_METRICS,
    FlowRow,
    PacketLedgerLike,
    SwarmMetricsRecorder,
    routing_metrics,
)
from gcs.metrics.routing import FLOW_ROW_FIELDS
from uav_agent.core.io import Record
from uav_agent.mesh.packet_types import PacketType
from uav_agent.mobility.grid import Grid

WINDOW = (100.0, 200.0)


class FakeLedger:
    """The PacketLedger methods the metrics use, with canned answers."""

    def __init__(
        self,
        counts: Mapping[int, Mapping[str, int]],
        delays: Mapping[int | None, tuple[float, float]] | None = None,
    ) -> None:
        self._counts = {k: dict(v) for k, v in counts.items()}
        self._delays = dict(delays or {})
        self.asked: list[tuple[str, int | None]] = []

    def flows(self) -> list[int]:
        return sorted(self._counts)

    def counts(self, flow_id: int, window: bool = True) -> dict[str, int]:
        assert window, "the metrics read in-window counts"
        base = dict.fromkeys(("generated", "delivered", "ttl", "no_route", "queue", "link"), 0)
        return {**base, "in_flight": 0, **self._counts[flow_id]}

    def delay_mean_s(self, flow_id: int | None = None) -> float:
        self.asked.append(("mean", flow_id))
        return self._delays.get(flow_id, (math.nan, math.nan))[0]

    def delay_quantile_s(self, q: float, flow_id: int | None = None) -> float:
        assert q == 0.95
        self.asked.append(("q", flow_id))
        return self._delays.get(flow_id, (math.nan, math.nan))[1]


def rec(t: float, kind: str, node: int = 0, **details: Any) -> Record:
    return Record(time_s=t, node_id=node, kind=kind, details=details)


def two_flows() -> list[Record]:
    """Flow 5 starts before the window, flow 9 inside it, flow 12 after it (not a flow)."""
    return [
        rec(0.5, "waypoint", 3, waypoint=[1.0, 2.0]),  # not a routing record: ignored
        rec(50.0, "flow_started", 5, flow=5),
        rec(50.0, "discovery", 5, flow=5, rreq_id=1, attempt=0),  # before the window
        rec(60.0, "route_up", 5, flow=5, route=[5, 4, 2, 0], hops=3, how="discovery"),
        rec(80.0, "route_break", 5, flow=5, route=[5, 4, 2, 0], reason="link"),  # before
        rec(90.0, "route_up", 5, flow=5, route=[5, 4, 2, 0], hops=3, how="repair"),
        rec(120.0, "route_switch", 5, flow=5, old=[5, 4, 2, 0], new=[5, 3, 0], reason="shorter"),
        rec(130.0, "flow_started", 9, flow=9),
        rec(130.0, "discovery", 9, flow=9, rreq_id=1, attempt=0),
        rec(140.0, "route_up", 9, flow=9, route=[9, 0], hops=1, how="discovery"),
        rec(150.0, "route_break", 5, flow=5, route=[5, 3, 0], reason="rerr"),
        rec(150.0, "discovery", 5, flow=5, rreq_id=2, attempt=0),
        rec(151.0, "discovery", 5, flow=5, rreq_id=3, attempt=1),  # a retry: not counted
        rec(160.0, "route_up", 5, flow=5, route=[5, 7, 8, 3, 0], hops=4, how="discovery"),
        rec(200.0, "route_break", 9, flow=9, route=[9, 0], reason="link"),  # at the end: out
        rec(250.0, "flow_started", 12, flow=12),
    ]


LEDGER_COUNTS = {
    5: {"generated": 100, "delivered": 80, "ttl": 10, "no_route": 5, "queue": 2, "link": 2,
        "in_flight": 1},
    9: {"generated": 50, "delivered": 45, "ttl": 5},
}  # fmt: skip
DELAYS = {5: (0.04, 0.09), 9: (0.02, 0.03), None: (0.0333, 0.085)}


def metrics(records: list[Record] | None = None, end_time_s: float = 200.0, **kw: Any) -> Any:
    ledger = FakeLedger(kw.pop("counts", LEDGER_COUNTS), kw.pop("delays", DELAYS))
    control = kw.pop("control", {"hello": 6000, "rreq": 1500, "ack": 300, "unknown": 200})
    return routing_metrics(
        two_flows() if records is None else records, ledger, control, WINDOW, 5, end_time_s, **kw
    )


def by_id(rows: list[FlowRow]) -> dict[int, FlowRow]:
    return {r.flow_id: r for r in rows}


def test_fake_ledger_satisfies_the_protocol() -> None:
    ledger: PacketLedgerLike = FakeLedger({})
    assert ledger.flows() == []


def test_route_up_time_with_breaks_and_switches() -> None:
    rows = by_id(metrics().flows)
    assert sorted(rows) == [5, 9]  # flow 12 starts after the window
    # Flow 5 over [100, 200): up 100-150 (the switch at 120 keeps it up), down 150-160,
    # up 160-200: 90 of 100 s.
    assert rows[5].route_up_time_pct == pytest.approx(90.0)
    # Flow 9 counts from its start at 130: up 140-200, 60 of 70 s.
    assert rows[9].route_up_time_pct == pytest.approx(100.0 * 60.0 / 70.0)


def test_route_length_is_time_weighted() -> None:
    result = metrics()
    rows = by_id(result.flows)
    # Flow 5: 3 hops x 20 s (100-120) + 2 x 30 s (120-150) + 4 x 40 s (160-200) over 90 s.
    assert rows[5].route_length_hops == pytest.approx(280.0 / 90.0)
    assert rows[9].route_length_hops == pytest.approx(1.0)
    # Pooled over route-seconds: (280 + 60) / (90 + 60).
    assert result.scalars["route_length"] == pytest.approx(340.0 / 150.0)


def test_event_counts_only_inside_the_window() -> None:
    result = metrics()
    rows = by_id(result.flows)
    # Flow 5's break at 80 is before the window, flow 9's at 200 is at its (open) end.
    assert (rows[5].route_breaks, rows[9].route_breaks) == (1, 0)
    assert (rows[5].route_switches, rows[9].route_switches) == (1, 0)
    # Attempt-0 discoveries in [100, 200): flow 5 at 150 (50 is early, 151 a retry); 9 at 130.
    assert (rows[5].discoveries, rows[9].discoveries) == (1, 1)
    s = result.scalars
    assert s["route_breaks"] == 0.5
    assert s["route_switches"] == 0.5
    assert s["discoveries"] == 1.0
    assert s["route_up_time"] == pytest.approx((90.0 + 6000.0 / 70.0) / 2)
    assert s["flows"] == 2.0


def test_packets_pdr_and_delay() -> None:
    result = metrics()
    rows = by_id(result.flows)
    f5 = rows[5]
    assert (f5.generated, f5.delivered, f5.dropped_ttl, f5.dropped_no_route) == (100, 80, 10, 5)
    assert (f5.dropped_queue, f5.dropped_link, f5.in_flight) == (2, 2, 1)
    assert f5.pdr == 80.0 and rows[9].pdr == 90.0
    assert (f5.delay_mean_s, f5.delay_p95_s) == (0.04, 0.09)
    assert f5.started_s == 50.0 and f5.first_route_up_s == 60.0
    assert rows[9].first_route_up_s == 140.0
    s = result.scalars
    assert s["pdr"] == pytest.approx(100.0 * 125.0 / 150.0)  # pooled, not the mean 85 %
    assert (s["delay_mean"], s["delay_p95"]) == (0.0333, 0.085)


def test_control_overhead_total_and_per_type() -> None:
    s = metrics().scalars
    # 8000 bytes over a 100 s window and 5 nodes.
    assert s["control_overhead"] == 16.0
    assert s["control_overhead_hello"] == 12.0
    assert s["control_overhead_rreq"] == 3.0
    assert s["control_overhead_ack"] == 0.6
    assert s["control_overhead_other"] == 0.4  # a type outside the fixed list
    assert s["control_overhead_rerr"] == 0.0  # a type never sent is 0, not missing


def test_control_types_are_the_mesh_packet_types_but_data() -> None:
    data = {PacketType.DATA, PacketType.DATA_BURST}
    named = {t.name.lower() for t in PacketType if t not in data}
    assert set(CONTROL_PACKET_TYPES) | set(OTHER_CONTROL_TYPES) == named
    assert not set(CONTROL_PACKET_TYPES) & set(OTHER_CONTROL_TYPES)


def test_a_run_stopped_early_counts_the_part_it_reached() -> None:
    result = metrics(end_time_s=180.0)
    rows = by_id(result.flows)
    assert rows[5].route_up_time_pct == pytest.approx(100.0 * 70.0 / 80.0)  # 100-150, 160-180
    assert rows[9].route_up_time_pct == pytest.approx(100.0 * 40.0 / 50.0)  # 140-180 of 130-180
    assert result.scalars["control_overhead"] == pytest.approx(8000.0 / (80.0 * 5))


def test_a_failed_source_has_no_route_from_its_failure() -> None:
    rows = by_id(metrics(failures={9: 170.0, 3: 120.0}).flows)
    assert rows[9].route_up_time_pct == pytest.approx(100.0 * 30.0 / 70.0)  # up 140-170 only
    assert rows[5].route_up_time_pct == pytest.approx(90.0)  # node 3 is only a relay


def test_no_flow_gives_nan_per_flow_metrics_and_zero_flows() -> None:
    result = metrics([rec(1.0, "waypoint", 1)], counts={}, delays={})
    assert result.flows == []
    s = result.scalars
    assert s["flows"] == 0.0
    for name in ("pdr", "route_breaks", "route_up_time", "route_length", "delay_mean",
                 "delay_p95", "route_switches", "discoveries"):  # fmt: skip
        assert math.isnan(s[name]), name
    assert s["control_overhead"] == 16.0  # Hellos flow without any data flow


def test_a_flow_that_never_gets_a_route() -> None:
    records = [
        rec(110.0, "flow_started", 4, flow=4),
        rec(110.0, "discovery", 4, flow=4, rreq_id=1, attempt=0),
        rec(113.0, "discovery_failed", 4, flow=4),
    ]
    result = metrics(records, counts={4: {"generated": 30, "no_route": 30}}, delays={})
    (row,) = result.flows
    assert row.route_up_time_pct == 0.0
    assert math.isnan(row.route_length_hops) and math.isnan(row.first_route_up_s)
    assert math.isnan(row.delay_mean_s) and row.pdr == 0.0
    assert result.scalars["pdr"] == 0.0 and math.isnan(result.scalars["route_length"])


def test_a_ledger_flow_without_flow_started_still_counts() -> None:
    result = metrics([], counts={7: {"generated": 10, "delivered": 4}}, delays={})
    (row,) = result.flows
    assert (row.flow_id, row.started_s, row.route_up_time_pct) == (7, 100.0, 0.0)
    assert result.scalars["pdr"] == 40.0


def test_names_match_routing_metrics_and_join_seed_metrics() -> None:
    result = metrics(control={"hello": 10})
    expected = {info.name for info in ROUTING_METRICS}
    assert set(result.scalars) == expected
    assert {f"control_overhead_{t}" for t in (*CONTROL_PACKET_TYPES, "other")} <= expected
    assert not expected & {info.name for info in SWARM_METRICS}
    recorder = SwarmMetricsRecorder(
        Grid(200.0, 200.0, 100.0), (50.0, 50.0), 100.0, WINDOW, n_uavs=1
    )
    recorder.on_sample(0.0, np.zeros((1, 2)), np.ones(1, dtype=bool))
    seed = recorder.result().with_scalars(result.scalars)
    assert seed.scalars["route_breaks"] == 0.5


def test_flow_row_field_order() -> None:
    assert FLOW_ROW_FIELDS[:2] == ("flow_id", "started_s")
    assert FLOW_ROW_FIELDS[-1] == "first_route_up_s"
    assert len(FLOW_ROW_FIELDS) == 18


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="n_nodes"):
        routing_metrics([], FakeLedger({}), {}, WINDOW, 0, 200.0)
    with pytest.raises(ValueError, match="rreq"):
        routing_metrics([], FakeLedger({}), {"rreq": -1}, WINDOW, 3, 200.0)
    with pytest.raises(ValueError, match="start_s < end_s"):
        routing_metrics([], FakeLedger({}), {}, (200.0, 100.0), 3, 200.0)


def relay_records() -> list[Record]:
    """Node 4 relays flows 5 and 9 (overlapping), node 7 relays flow 5 and then fails, node 8
    relayed before the window only. Window 100-200."""
    return [
        *two_flows(),
        rec(40.0, "relay_on", 8, flow=5, point=[0.0, 0.0], radius=50.0),
        rec(90.0, "relay_off", 8, flow=5, point=[0.0, 0.0], reason="idle"),
        rec(60.0, "relay_on", 4, flow=5, point=[1.0, 1.0], radius=50.0),
        rec(140.0, "relay_on", 4, flow=9, point=[1.0, 1.0], radius=50.0),
        rec(150.0, "relay_off", 4, flow=5, point=[1.0, 1.0], reason="relay_lost"),  # still 9
        rec(180.0, "relay_off", 4, flow=9, point=[1.0, 1.0], reason="idle"),
        rec(160.0, "relay_on", 7, flow=5, point=[2.0, 2.0], radius=50.0),  # on till it fails
    ]


def test_relays_used_and_on_duty_count_each_node_once_until_it_leaves_or_fails() -> None:
    s = metrics(relay_records(), failures={7: 190.0}).scalars
    assert s["relays_used"] == 2.0  # 4 and 7; 8 left before the window
    # Node 4: 100-180 (two flows overlap, counted once) = 80 s; node 7: 160-190 = 30 s.
    assert s["relays_mean"] == pytest.approx(110.0 / 100.0)


def test_relays_on_duty_to_the_end_of_a_run_stopped_early() -> None:
    s = metrics(relay_records(), end_time_s=170.0).scalars
    # Node 4: 100-170; node 7: 160-170; over the 70 s reached.
    assert s["relays_mean"] == pytest.approx(80.0 / 70.0)
    assert s["relays_used"] == 2.0


def test_no_relay_role_gives_zero_relays() -> None:
    s = metrics().scalars
    assert s["relays_used"] == 0.0
    assert s["relays_mean"] == 0.0
