"""A deterministic test network for the routing schemes (h11's ConnectionPair, for N nodes).

:class:`RoutingNet` holds N routing nodes (the BS is id 0), each behind a
:class:`FakeNode` view: scripted own state (position moving on a constant velocity, energy),
a real :class:`~uav_agent.mesh.neighbours.NeighbourTable` fed with real Hellos, and the
active links the data pump has used. A manual clock runs events in time order:

* every ``hello_period_s`` (at 0, period, 2 period, ...) each live node's Hello (built
  from its scripted state and its routing's IL, mask and per-neighbour list, encoded and
  decoded) reaches every live node within ``radius_m``;
* control frames cross one hop in ``hop_delay_s``: a broadcast reaches every live node in
  range; a unicast reaches its destination if it is live and in range, otherwise the
  sender gets ``on_link_break`` (the unacknowledged unicast), both ``hop_delay_s`` later;
* with ``data_period_s`` set, the data pump walks every active flow hop by hop from its
  source along ``next_hop`` (calling ``on_data`` at each receiver, marking the links
  active, and ``on_link_break`` when a next hop is out of range or dead);
* routing timers run at their exact deadlines (each node checked to have moved its timer
  past ``now``);
* ``at(t, fn)`` scripts anything at a time (positions, velocities, energy, failures).

Ties are broken by event insertion order, then node id, so runs are reproducible.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uav_agent.core.io import Frame, Record
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.neighbours import NeighbourTable
from uav_agent.mesh.packet_types import PacketType
from uav_agent.mesh.routing_packets import CONTROL_DECODERS, ControlPacket
from uav_agent.mobility.grid import Vec2
from uav_agent.routing.base import ROUTED_STATES, OwnState, RoutingParams, RoutingScheme
from uav_agent.routing.reactive import ReactiveRouting
from uav_agent.routing.registry import create_routing

BS_ID = 0
BS_POSITION: Vec2 = (3000.0, 200.0)


def timer_checked(r: RoutingScheme) -> float:
    """``r.get_timer()``, checked against the deadline recomputed from scratch (the scheme
    keeps it between inputs)."""
    t = r.get_timer()
    if isinstance(r, ReactiveRouting):
        assert t == r._next_deadline(), "kept routing deadline out of date"
    return t


class FakeNode:
    """What a routing scheme may read of its node: scripted state, real neighbour table."""

    def __init__(
        self,
        node_id: int,
        clock: Callable[[], float],
        position: Vec2,
        velocity: Vec2,
        energy_pct: float,
        active_window_s: float,
    ) -> None:
        self._id = node_id
        self._clock = clock
        self._table = NeighbourTable(node_id, is_bs=node_id == BS_ID)
        self._p0 = position
        self._v = velocity
        self._t0 = 0.0
        self.energy_pct = energy_pct
        self.alive = True
        self.telemetry = True
        self.active_window_s = active_window_s
        self.data_peers: dict[int, float] = {}
        self.busy_peers: set[int] = set()

    @property
    def node_id(self) -> int:
        return self._id

    @property
    def is_bs(self) -> bool:
        return self._id == BS_ID

    @property
    def neighbours(self) -> NeighbourTable:
        return self._table

    def position_at(self, t: float) -> Vec2:
        dt = t - self._t0
        return (self._p0[0] + self._v[0] * dt, self._p0[1] + self._v[1] * dt)

    @property
    def velocity(self) -> Vec2:
        return self._v

    def set_motion(self, t: float, position: Vec2 | None, velocity: Vec2 | None) -> None:
        """From ``t`` on: at ``position`` (default: where it is now), moving at ``velocity``."""
        self._p0 = self.position_at(t) if position is None else position
        self._t0 = t
        if velocity is not None:
            self._v = velocity

    def own_state(self) -> OwnState | None:
        if not self.telemetry:
            return None
        return OwnState(self.position_at(self._clock()), self._v, self.energy_pct)

    def active_peers(self, now: float) -> frozenset[int]:
        recent = {p for p, t in self.data_peers.items() if now - t < self.active_window_s}
        return frozenset(recent | self.busy_peers)


@dataclass(frozen=True, slots=True)
class Delivery:
    """A control packet as it arrived (or was lost): for assertions."""

    time_s: float
    sender: int
    dest: int | None
    receiver: int | None
    packet: ControlPacket


def decode_control(data: bytes) -> ControlPacket:
    return CONTROL_DECODERS[PacketType(data[2])].decode(data)


class RoutingNet:
    """N routing nodes under a manual clock (see the module docstring)."""

    def __init__(
        self,
        scheme: str,
        positions: Mapping[int, Vec2],
        *,
        velocities: Mapping[int, Vec2] | None = None,
        energies: Mapping[int, float] | None = None,
        params: RoutingParams | None = None,
        hello_period_s: float = 2.0,
        hop_delay_s: float = 0.001,
        data_period_s: float | None = 0.5,
        radius_m: float = 1000.0,
        seed: int = 0,
    ) -> None:
        self.params = params if params is not None else RoutingParams(scheme=scheme)
        self.now = 0.0
        self.radius_m = radius_m
        self.hop_delay_s = hop_delay_s
        self.hello_period_s = hello_period_s
        self.data_period_s = data_period_s
        self.nodes: dict[int, FakeNode] = {}
        self.routing: dict[int, RoutingScheme] = {}
        positions = dict(positions)
        positions.setdefault(BS_ID, BS_POSITION)
        for nid in sorted(positions):
            v = (velocities or {}).get(nid, (0.0, 0.0))
            en = (energies or {}).get(nid, 100.0 if nid == BS_ID else 90.0)
            node = FakeNode(
                nid, lambda: self.now, positions[nid], v, en, self.params.active_link_window_s
            )
            self.nodes[nid] = node
            self.routing[nid] = create_routing(
                scheme, node, self.params, np.random.default_rng(seed + nid)
            )
        self.records: list[Record] = []
        self.sent: list[Delivery] = []
        self.delivered: list[Delivery] = []
        self.link_breaks: list[tuple[float, int, int]] = []
        self.hellos: dict[int, Hello] = {}
        self.data_delivered: Counter[int] = Counter()
        self._bs_seq = 0
        self._queue: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self.at(0.0, self._hello_round)
        if data_period_s is not None:
            self.at(0.0, self._data_round)

    # --- scripting -----------------------------------------------------------------------

    def at(self, t: float, fn: Callable[[], None]) -> None:
        heapq.heappush(self._queue, (t, next(self._seq), fn))

    def start_flow(self, source: int, t: float | None = None) -> None:
        def go() -> None:
            self.routing[source].start_flow(self.now, source)

        self.at(self.now if t is None else t, go)

    def move(
        self, nid: int, t: float, position: Vec2 | None = None, velocity: Vec2 | None = None
    ) -> None:
        self.at(t, lambda: self.nodes[nid].set_motion(self.now, position, velocity))

    def set_energy(self, nid: int, t: float, pct: float) -> None:
        def go() -> None:
            self.nodes[nid].energy_pct = pct

        self.at(t, go)

    def kill(self, nid: int, t: float) -> None:
        def go() -> None:
            self.nodes[nid].alive = False

        self.at(t, go)

    def set_busy(self, a: int, b: int) -> None:
        """Script an active link a-b (traffic of some other flow), now and from now on."""
        self.nodes[a].busy_peers.add(b)
        self.nodes[b].busy_peers.add(a)

    # --- geometry ---------------------------------------------------------------------------

    def position(self, nid: int) -> Vec2:
        return self.nodes[nid].position_at(self.now)

    def in_range(self, a: int, b: int) -> bool:
        pa, pb = self.position(a), self.position(b)
        return math.hypot(pa[0] - pb[0], pa[1] - pb[1]) <= self.radius_m

    def _reachable(self, a: int, b: int) -> bool:
        return b in self.nodes and self.nodes[b].alive and self.in_range(a, b)

    # --- running ------------------------------------------------------------------------------

    def _next_timer(self) -> float:
        return min(
            (timer_checked(r) for nid, r in self.routing.items() if self.nodes[nid].alive),
            default=math.inf,
        )

    def run_until(self, t_end: float) -> None:
        """Run every event and timer due at or before ``t_end``; the clock ends there."""
        self._flush()
        while True:
            t_timer = self._next_timer()
            t_event = self._queue[0][0] if self._queue else math.inf
            t = min(t_timer, t_event)
            if t > t_end:
                break
            self.now = max(self.now, t)
            if t_timer <= t_event:
                for nid in sorted(self.routing):
                    r = self.routing[nid]
                    if self.nodes[nid].alive and r.get_timer() <= self.now:
                        r.handle_timer(self.now)
                        after = r.get_timer()
                        assert after > self.now, f"node {nid}: timer {after} not past {self.now}"
            else:
                _, _, fn = heapq.heappop(self._queue)
                fn()
            self._flush()
        self.now = max(self.now, t_end)

    def _flush(self) -> None:
        for nid in sorted(self.routing):
            r = self.routing[nid]
            frames = r.frames_to_send()
            self.records.extend(r.records())
            if not self.nodes[nid].alive:
                continue
            for frame in frames:
                self._transmit(nid, frame)

    def _transmit(self, sender: int, frame: Frame) -> None:
        packet = decode_control(frame.data)
        self.sent.append(Delivery(self.now, sender, frame.dest, None, packet))
        if frame.dest is None:
            receivers = [
                n for n in sorted(self.nodes) if n != sender and self._reachable(sender, n)
            ]
        elif self._reachable(sender, frame.dest):
            receivers = [frame.dest]
        else:
            dest = frame.dest

            def lost() -> None:
                self.link_breaks.append((self.now, sender, dest))
                if self.nodes[sender].alive:
                    self.routing[sender].on_link_break(self.now, dest)

            self.at(self.now + self.hop_delay_s, lost)
            return

        def arrive() -> None:
            for n in receivers:
                if not self.nodes[n].alive:
                    continue
                self.delivered.append(Delivery(self.now, sender, frame.dest, n, packet))
                self.routing[n].on_packet(self.now, sender, packet)

        self.at(self.now + self.hop_delay_s, arrive)

    def _hello_round(self) -> None:
        now = self.now
        self._bs_seq += 1
        hellos = [self._hello(nid, now) for nid in sorted(self.nodes) if self.nodes[nid].alive]
        for hello in hellos:
            self.hellos[hello.node_id] = hello
            for nid in sorted(self.nodes):
                if nid != hello.node_id and self._reachable(hello.node_id, nid):
                    self.nodes[nid].neighbours.on_hello(hello, now)
        for node in self.nodes.values():
            node.neighbours.handle_timer(now)
        self.at(now + self.hello_period_s, self._hello_round)

    def _hello(self, nid: int, now: float) -> Hello:
        node = self.nodes[nid]
        r = self.routing[nid]
        pos = node.position_at(now)
        grid = self.params.grid
        hello = Hello(
            node_id=nid,
            send_time_s=now,
            position=pos,
            velocity=node.velocity,
            patch_centre_cell=grid.clamp_cell(*grid.cell_of(*pos)),
            patch=(0,) * 25,
            hop_count=node.neighbours.hop_count(now),
            energy_pct=min(100.0, max(0.0, node.energy_pct)),
            il=r.interfering_links(now),
            mask=r.mask(now),
            neighbours=tuple(r.neighbour_list(now)),
            bs_seq=self._bs_seq if nid == BS_ID else node.neighbours.bs_seq(now),
        )
        return Hello.decode(hello.encode())  # what the air carries

    def _data_round(self) -> None:
        assert self.data_period_s is not None
        for src in sorted(self.routing):
            if src == BS_ID or not self.nodes[src].alive:
                continue
            if self.routing[src].flow_state(src) in ROUTED_STATES:
                self._send_data(src)
        self.at(self.now + self.data_period_s, self._data_round)

    def _send_data(self, flow: int) -> None:
        cur = flow
        for _ in range(64):
            if cur == BS_ID:
                self.data_delivered[flow] += 1
                return
            nh = self.routing[cur].next_hop(self.now, flow)
            if nh is None:
                return
            if not self._reachable(cur, nh):
                self.link_breaks.append((self.now, cur, nh))
                self.routing[cur].on_link_break(self.now, nh)
                return
            self.nodes[cur].data_peers[nh] = self.now
            self.nodes[nh].data_peers[cur] = self.now
            self.routing[nh].on_data(self.now, flow, cur)
            cur = nh

    # --- reading --------------------------------------------------------------------------------

    def records_of(self, kind: str, node: int | None = None) -> list[Record]:
        return [r for r in self.records if r.kind == kind and (node is None or r.node_id == node)]

    def records_of_flow(self, flow: int) -> list[Record]:
        """The source's route records of ``flow``, in order."""
        kinds = ("route_up", "route_switch", "route_break")
        return [r for r in self.records if r.kind in kinds and r.details.get("flow") == flow]

    def kinds(self, node: int | None = None) -> list[str]:
        return [r.kind for r in self.records if node is None or r.node_id == node]

    def sent_of(self, kind: type[Any], sender: int | None = None) -> list[Delivery]:
        return [d for d in self.sent if isinstance(d.packet, kind) and sender in (None, d.sender)]

    def delivered_of(self, kind: type[Any], receiver: int | None = None) -> list[Delivery]:
        return [
            d
            for d in self.delivered
            if isinstance(d.packet, kind) and receiver in (None, d.receiver)
        ]

    def r(self, nid: int) -> ReactiveRouting:
        """Node ``nid``'s routing, typed as the shared coordinator (for its internals)."""
        r = self.routing[nid]
        assert isinstance(r, ReactiveRouting)
        return r

    def route(self, source: int) -> tuple[int, ...] | None:
        return self.routing[source].active_route(source)

    def next_hops(self, flow: int, nodes: Iterable[int]) -> dict[int, int | None]:
        return {n: self.routing[n].next_hop(self.now, flow) for n in nodes}
