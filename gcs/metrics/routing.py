"""Routing metrics of one seed: PDR, Rb, Ru, route length, control overhead, delay, per flow.

    result = routing_metrics(records, ledger, control_bytes, (1000.0, 3000.0), n_nodes=31,
                             end_time_s=3000.0)
    seed_metrics = seed_metrics.with_scalars(result.scalars)   # names: ROUTING_METRICS
    result.flows                                               # one FlowRow per flow

Inputs are what the engine has after a run: the routing :class:`~uav_agent.core.io.Record`
list (kinds in :mod:`uav_agent.routing.base`), the radio layer's packet ledger (packet fates
and delays), and the control bytes sent in the window by packet type. Pure and deterministic:
the same inputs give the same numbers.

Decisions (docs/results.md gives the definitions with their units):

* A *flow* is identified by its source node id. The flows of a seed are those with a
  ``flow_started`` record before the window end, plus any flow the ledger saw generate
  packets in the window (a flow without ``flow_started`` starts at its first record).
* The *observed span* of a flow is ``[max(flow start, window start), min(end_time_s,
  window end))``: Ru counts a flow only from when it exists, and a run stopped early only
  over the part of the window it reached.
* A route is *up* from a ``route_up`` (or a ``route_switch``, which means the source has the
  new route) until the next ``route_break``, or until the source fails (``failures``).
* Event counts (breaks, switches, discoveries) take records with ``start <= t < end``.
* Per-flow metrics are averaged over flows; PDR, delay and route length are pooled over
  packets and route-seconds instead (see each). With no flow they are NaN and ``flows`` is 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Protocol

from gcs.metrics import names
from gcs.metrics.window import MetricWindow
from uav_agent.core.io import Record

__all__ = [
    "FLOW_ROW_FIELDS",
    "FlowRow",
    "PacketLedgerLike",
    "RoutingSeedResult",
    "routing_metrics",
]

FATES: tuple[str, ...] = ("delivered", "ttl", "no_route", "queue", "link", "in_flight")
"""The ledger's packet fates besides ``generated`` (``counts()`` keys)."""

DELAY_QUANTILE = 0.95


class PacketLedgerLike(Protocol):
    """What the metrics read of the radio layer's packet ledger (``PacketLedger``)."""

    def flows(self) -> list[int]:
        """Ids of the flows that generated packets."""
        ...

    def counts(self, flow_id: int, window: bool = True) -> Mapping[str, int]:
        """Packets of a flow by fate: ``generated`` and the :data:`FATES` keys."""
        ...

    def delay_mean_s(self, flow_id: int | None = None) -> float:
        """Mean delay of delivered in-window packets (of one flow, or all); NaN if none."""
        ...

    def delay_quantile_s(self, q: float, flow_id: int | None = None) -> float:
        """Quantile ``q`` of that delay; NaN if none."""
        ...


@dataclass(frozen=True, slots=True)
class FlowRow:
    """One flow of one seed (a row of flows.csv). Counts are of packets generated in the window.

    Attributes:
        flow_id: the flow's id, which is its source node's id.
        started_s: simulated time of its ``flow_started`` record.
        generated: packets generated in the window.
        delivered: ... delivered to the BS.
        dropped_ttl / dropped_no_route / dropped_queue / dropped_link: ... dropped, by cause.
        in_flight: ... still queued or in the air when the run ended.
        pdr: ``100 * delivered / generated`` (%), NaN with no packet.
        route_breaks: ``route_break`` records in the window.
        route_up_time_pct: Ru (%) over the flow's observed span; NaN for an empty span.
        route_length_hops: time-weighted mean hops of its active routes; NaN if never up.
        route_switches: ``route_switch`` records in the window.
        discoveries: new discoveries (``discovery`` with attempt 0) in the window.
        delay_mean_s / delay_p95_s: delay of its delivered in-window packets; NaN if none.
        first_route_up_s: time of its first ``route_up`` (whole run); NaN if never.
    """

    flow_id: int
    started_s: float
    generated: int
    delivered: int
    dropped_ttl: int
    dropped_no_route: int
    dropped_queue: int
    dropped_link: int
    in_flight: int
    pdr: float
    route_breaks: int
    route_up_time_pct: float
    route_length_hops: float
    route_switches: int
    discoveries: int
    delay_mean_s: float
    delay_p95_s: float
    first_route_up_s: float


FLOW_ROW_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(FlowRow))
"""The FlowRow field names, in order (the flows.csv columns after ``seed``)."""


@dataclass(frozen=True, slots=True)
class RoutingSeedResult:
    """The routing metrics of one seed: scalars (names in ROUTING_METRICS) and flow rows."""

    scalars: dict[str, float]
    flows: list[FlowRow]


@dataclass(slots=True)
class _Timeline:
    """Route-up seconds and hop-seconds of one flow inside its observed span."""

    up_s: float = 0.0
    hop_s: float = 0.0
    span_s: float = 0.0


def routing_metrics(
    records: Sequence[Record],
    ledger: PacketLedgerLike,
    control_bytes: Mapping[str, int],
    window: tuple[float, float],
    n_nodes: int,
    end_time_s: float,
    *,
    failures: Mapping[int, float] | None = None,
) -> RoutingSeedResult:
    """The routing metrics of one seed's run.

    Args:
        records: every record of the run (other kinds are ignored), in emission order.
        ledger: the packet ledger of the run.
        control_bytes: control bytes sent in the window, by packet type (``hello``, ``rreq``
            ...); types of :data:`~gcs.metrics.names.CONTROL_PACKET_TYPES` missing here count
            0, any other type counts as ``other``.
        window: the metric window ``(start_s, end_s)``, half-open.
        n_nodes: nodes that may send control traffic (the UAVs and the BS).
        end_time_s: simulated time the run reached (the window end or less for a partial run).
        failures: node id -> time it failed; a failed source's route is down from then.

    Returns:
        The scalars and one :class:`FlowRow` per flow, by flow id.
    """
    win = MetricWindow(float(window[0]), float(window[1]))
    if n_nodes < 1:
        raise ValueError(f"n_nodes must be >= 1, got {n_nodes}")
    observed_end = min(float(end_time_s), win.end_s)
    by_flow = _records_by_flow(records)
    starts = _flow_starts(by_flow, ledger, win)
    failed = dict(failures or {})

    rows: list[FlowRow] = []
    timelines: list[_Timeline] = []
    for flow_id in sorted(starts):
        flow_records = by_flow.get(flow_id, [])
        span = (max(starts[flow_id], win.start_s), observed_end)
        timeline = _timeline(flow_records, span, failed.get(flow_id, math.inf))
        timelines.append(timeline)
        rows.append(_flow_row(flow_id, starts[flow_id], flow_records, timeline, ledger, win))

    scalars = _flow_scalars(rows, timelines, ledger)
    scalars.update(_relay_scalars(records, win.start_s, observed_end, failed))
    scalars.update(_overhead(control_bytes, observed_end - win.start_s, n_nodes))
    return RoutingSeedResult(scalars=scalars, flows=rows)


# -- internals ----------------------------------------------------------------------------


def _records_by_flow(records: Sequence[Record]) -> dict[int, list[Record]]:
    """Records that carry a ``flow``, per flow, sorted by time (stable: ties keep order)."""
    out: dict[int, list[Record]] = {}
    for rec in records:
        flow = rec.details.get("flow")
        if flow is None:
            continue
        out.setdefault(int(flow), []).append(rec)
    for recs in out.values():
        recs.sort(key=lambda r: r.time_s)
    return out


def _flow_starts(
    by_flow: Mapping[int, Sequence[Record]], ledger: PacketLedgerLike, win: MetricWindow
) -> dict[int, float]:
    """Flow id -> start time, for every flow of the seed (see the module docstring)."""
    starts: dict[int, float] = {}
    for flow_id, recs in by_flow.items():
        started = [r.time_s for r in recs if r.kind == "flow_started"]
        if started and started[0] < win.end_s:
            starts[flow_id] = started[0]
    for flow_id in ledger.flows():
        if flow_id in starts or int(ledger.counts(flow_id, window=True).get("generated", 0)) < 1:
            continue
        recs = by_flow.get(flow_id, [])
        starts[flow_id] = recs[0].time_s if recs else win.start_s
    return starts


def _hops(route: object) -> int:
    if not isinstance(route, Sequence) or len(route) < 2:
        raise ValueError(f"a route needs at least two nodes, got {route!r}")
    return len(route) - 1


def _timeline(recs: Sequence[Record], span: tuple[float, float], failed_at: float) -> _Timeline:
    """Integrate the flow's up state (and its hops) over ``span``."""
    lo, hi = span
    out = _Timeline(span_s=max(0.0, hi - lo))
    up = False
    hops = 0
    prev = -math.inf

    def hold(until: float) -> None:
        if up:
            seconds = max(0.0, min(until, hi) - max(prev, lo))
            out.up_s += seconds
            out.hop_s += seconds * hops

    events = [(r.time_s, r.kind, r.details) for r in recs]
    if math.isfinite(failed_at):
        events.append((failed_at, "_source_failed", {}))
        events.sort(key=lambda e: e[0])
    for t, kind, details in events:
        if kind == "route_up":
            hold(t)
            up, prev = True, t
            hops = int(details["hops"]) if "hops" in details else _hops(details.get("route"))
        elif kind == "route_switch":
            hold(t)
            up, prev = True, t
            hops = _hops(details.get("new"))
        elif kind in ("route_break", "_source_failed"):
            hold(t)
            up, prev = False, t
        if t >= failed_at:
            up = False  # nothing a failed source logs afterwards revives its route
    hold(hi)
    return out


def _count(recs: Sequence[Record], kind: str, win: MetricWindow) -> int:
    return sum(1 for r in recs if r.kind == kind and win.contains(r.time_s))


def _ratio(num: float, den: float, scale: float = 1.0) -> float:
    return scale * num / den if den > 0 else math.nan


def _flow_row(
    flow_id: int,
    started_s: float,
    recs: Sequence[Record],
    timeline: _Timeline,
    ledger: PacketLedgerLike,
    win: MetricWindow,
) -> FlowRow:
    counts = ledger.counts(flow_id, window=True) if flow_id in ledger.flows() else {}
    n = {key: int(counts.get(key, 0)) for key in ("generated", *FATES)}
    first_up = [r.time_s for r in recs if r.kind == "route_up"]
    discoveries = sum(
        1
        for r in recs
        if r.kind == "discovery"
        and int(r.details.get("attempt", 0)) == 0
        and win.contains(r.time_s)
    )
    return FlowRow(
        flow_id=flow_id,
        started_s=float(started_s),
        generated=n["generated"],
        delivered=n["delivered"],
        dropped_ttl=n["ttl"],
        dropped_no_route=n["no_route"],
        dropped_queue=n["queue"],
        dropped_link=n["link"],
        in_flight=n["in_flight"],
        pdr=_ratio(n["delivered"], n["generated"], 100.0),
        route_breaks=_count(recs, "route_break", win),
        route_up_time_pct=_ratio(timeline.up_s, timeline.span_s, 100.0),
        route_length_hops=_ratio(timeline.hop_s, timeline.up_s),
        route_switches=_count(recs, "route_switch", win),
        discoveries=discoveries,
        delay_mean_s=float(ledger.delay_mean_s(flow_id)) if n["delivered"] else math.nan,
        delay_p95_s=(
            float(ledger.delay_quantile_s(DELAY_QUANTILE, flow_id)) if n["delivered"] else math.nan
        ),
        first_route_up_s=first_up[0] if first_up else math.nan,
    )


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return math.fsum(finite) / len(finite) if finite else math.nan


def _flow_scalars(
    rows: Sequence[FlowRow], timelines: Sequence[_Timeline], ledger: PacketLedgerLike
) -> dict[str, float]:
    if not rows:
        nan = math.nan
        return {
            names.PDR: nan,
            names.ROUTE_BREAKS: nan,
            names.ROUTE_UP_TIME: nan,
            names.ROUTE_LENGTH: nan,
            names.DELAY_MEAN: nan,
            names.DELAY_P95: nan,
            names.ROUTE_SWITCHES: nan,
            names.DISCOVERIES: nan,
            names.FLOWS: 0.0,
        }
    generated = sum(r.generated for r in rows)
    delivered = sum(r.delivered for r in rows)
    up_s = math.fsum(t.up_s for t in timelines)
    hop_s = math.fsum(t.hop_s for t in timelines)
    return {
        names.PDR: _ratio(delivered, generated, 100.0),
        names.ROUTE_BREAKS: _mean([float(r.route_breaks) for r in rows]),
        names.ROUTE_UP_TIME: _mean([r.route_up_time_pct for r in rows]),
        names.ROUTE_LENGTH: _ratio(hop_s, up_s),
        names.DELAY_MEAN: float(ledger.delay_mean_s(None)) if delivered else math.nan,
        names.DELAY_P95: (
            float(ledger.delay_quantile_s(DELAY_QUANTILE, None)) if delivered else math.nan
        ),
        names.ROUTE_SWITCHES: _mean([float(r.route_switches) for r in rows]),
        names.DISCOVERIES: _mean([float(r.discoveries) for r in rows]),
        names.FLOWS: float(len(rows)),
    }


def _relay_scalars(
    records: Sequence[Record], start_s: float, end_s: float, failures: Mapping[int, float]
) -> dict[str, float]:
    """Relays used and relays on duty: a node is a relay while it holds the role for at least
    one flow (``relay_on`` .. ``relay_off`` per flow), until it fails.

    A relay taken off the search is the price Relay pays for its routes (the paper), so this
    is what the scheme spends; it is 0 for schemes that never take the role.
    """
    flows_of: dict[int, set[int]] = {}
    since: dict[int, float] = {}
    duty_s: dict[int, float] = {}

    def close(node: int, t: float) -> None:
        lo = max(since.pop(node), start_s)
        hi = min(t, end_s, failures.get(node, math.inf))
        if hi > lo:
            duty_s[node] = duty_s.get(node, 0.0) + (hi - lo)

    for rec in sorted(records, key=lambda r: r.time_s):
        if rec.kind not in ("relay_on", "relay_off"):
            continue
        flow = rec.details.get("flow")
        if not isinstance(flow, int):
            continue
        held = flows_of.setdefault(rec.node_id, set())
        if rec.kind == "relay_on":
            if not held:
                since[rec.node_id] = rec.time_s
            held.add(flow)
        elif flow in held:
            held.discard(flow)
            if not held:
                close(rec.node_id, rec.time_s)
    for node in sorted(since):
        close(node, end_s)
    span = end_s - start_s
    return {
        names.RELAYS_USED: float(len(duty_s)),
        names.RELAYS_MEAN: math.fsum(duty_s.values()) / span if span > 0 else math.nan,
    }


def _overhead(control_bytes: Mapping[str, int], seconds: float, n_nodes: int) -> dict[str, float]:
    """Total and per-type control overhead, bytes per second per node."""
    per_type = dict.fromkeys((*names.CONTROL_PACKET_TYPES, names.OTHER_PACKET_TYPE), 0)
    for ptype, n in control_bytes.items():
        if n < 0:
            raise ValueError(f"control_bytes[{ptype!r}] must be >= 0, got {n}")
        key = ptype if ptype in names.CONTROL_PACKET_TYPES else names.OTHER_PACKET_TYPE
        per_type[key] += int(n)
    den = seconds * n_nodes
    out = {names.CONTROL_OVERHEAD: _ratio(float(sum(per_type.values())), den)}
    for ptype in sorted(per_type):
        out[names.control_overhead_name(ptype)] = _ratio(float(per_type[ptype]), den)
    return out
