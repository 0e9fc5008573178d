"""One mesh node (a UAV's agent or the BS) driven phase by phase: sans-IO.

A SITL run advances in phases (:mod:`uav_agent.sitl.protocol`): for each MAC frame a DATA
phase (generate, expire, report the backlog) and a SERVE phase (send the share the channel
emulator granted), then a STEP phase (telemetry, sensor, timers), then DELIVER rounds at the
same instant while control frames are still answering each other. Before each phase the
adapter feeds in every frame the mesh delivered (:meth:`NodeDriver.on_frames`); the phase
returns the frames to send and the facts for the acknowledgement.

The data plane over the mesh: a burst the radio layer serves goes to its next hop as a
:class:`~uav_agent.mesh.data_burst.DataBurstPacket`; the next hop, if it hears it (the range
gate decides), takes it in and answers a :class:`~uav_agent.mesh.routing_packets.LinkAck`.
Frames sent in phase ``s`` are heard in phase ``s + 1`` and the acknowledgement in phase
``s + 2``; a transmission still unacknowledged then is a link failure (the radio layer drops
it as ``link`` and routing hears of the break). No clock, no sockets: ``now`` comes with the
phase.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from uav_agent.core.agent import UavAgent
from uav_agent.core.io import Command, Frame, Record, Telemetry
from uav_agent.core.mesh_node import MeshNode
from uav_agent.core.route_map import route_map_part
from uav_agent.core.sensor import TargetSensor
from uav_agent.mesh.data_burst import DataBurstPacket
from uav_agent.mesh.packet_types import HEADER_SIZE, MAGIC, PacketType, WireFormatError
from uav_agent.mesh.routing_packets import LinkAck
from uav_agent.radio.layer import Transmission
from uav_agent.radio.ledger import IN_FLIGHT, PacketLedger
from uav_agent.sitl.protocol import Phase, PhaseKind

log = logging.getLogger(__name__)


ACK_AFTER_PHASES = 2
"""Phases after its sending by which a burst's LinkAck must have been heard."""
_U32 = 2**32
_TYPE_NAMES = {int(t): t.name.lower() for t in PacketType}


@dataclass(slots=True)
class PhaseResult:
    """What a phase produced: frames for the mesh and the facts of the acknowledgement."""

    frames: list[Frame] = field(default_factory=list)
    control: int = 0
    backlog: int = 0
    busy: bool = False
    bursts_to: tuple[int, ...] = ()
    control_to: tuple[int, ...] = ()
    control_broadcast: bool = False
    due: tuple[tuple[int, int], ...] | None = None
    """A DATA phase with a backlog: the backlog by deadline class (``RadioLayer.due_split``)."""
    data_to: tuple[int, ...] = ()
    """With ``due``: the next hops of the queued data."""


class NodeDriver:
    """Drives ``node`` phase by phase; ``sensor`` (UAVs only) looks for targets."""

    def __init__(self, node: MeshNode, *, sensor: TargetSensor | None = None) -> None:
        self.node = node
        self.sensor = sensor
        self.counters: Counter[str] = Counter()
        self.control_bytes: dict[str, int] = {}
        """Bytes of control frames sent within the metric window, by packet type."""
        self._window = node.params.metrics_window
        self._payload_bytes = node.params.radio.packet_bytes
        self._frame_seq = 0
        self._pending: dict[int, tuple[Transmission, int]] = {}
        self._acks: list[Frame] = []
        self._seq = 0

    @property
    def node_id(self) -> int:
        return self.node.node_id

    # --- inputs -----------------------------------------------------------------------------

    def on_telemetry(self, now: float, telemetry: Telemetry) -> None:
        """The UAV's own autopilot state (UAV nodes only), then a look with the sensor."""
        agent = self.node
        if not isinstance(agent, UavAgent):
            raise TypeError("on_telemetry: only a UAV's agent has an autopilot")
        agent.on_telemetry(now, telemetry)
        if self.sensor is not None:
            self.sensor.look(agent, now, telemetry.position)

    def on_frames(self, now: float, frames: Iterable[tuple[int, bytes]]) -> None:
        """Frames the mesh delivered (sender, bytes), in order; bad ones counted and dropped."""
        node = self.node
        for sender, data in frames:
            kind = data[2] if len(data) > HEADER_SIZE and data[0] == MAGIC else -1
            if kind == PacketType.DATA_BURST:
                self._on_burst(now, sender, data)
            elif kind == PacketType.ACK:
                self._on_ack(now, data)
            else:
                node.on_frame(now, data, sender)

    def _on_burst(self, now: float, sender: int, data: bytes) -> None:
        try:
            packet = DataBurstPacket.decode(data)
        except WireFormatError as err:
            self.counters["bursts_malformed"] += 1
            log.debug("node %d: dropped a malformed DataBurst: %s", self.node_id, err)
            return
        if packet.next_hop_id != self.node_id or packet.sender_id != sender:
            self.counters["bursts_not_for_us"] += 1
            return
        self.counters["bursts_in"] += 1
        self.node.data_receive(now, sender, packet.to_burst())
        self._acks.append(Frame(LinkAck(self.node_id, packet.frame_seq).encode(), sender))

    def _on_ack(self, now: float, data: bytes) -> None:
        try:
            ack = LinkAck.decode(data)
        except WireFormatError as err:
            self.counters["acks_malformed"] += 1
            log.debug("node %d: dropped a malformed LinkAck: %s", self.node_id, err)
            return
        entry = self._pending.pop(ack.frame_seq, None)
        if entry is None or entry[0].next_hop != ack.acker_id:
            self.counters["acks_unmatched"] += 1
            return
        self.counters["acks_in"] += 1
        self.node.data_sent(now, entry[0])

    # --- a phase ----------------------------------------------------------------------------

    def run_phase(self, phase: Phase) -> PhaseResult:
        """Run ``phase`` (after :meth:`on_frames` has fed what the mesh delivered)."""
        node = self.node
        now = phase.t
        self._seq = phase.seq
        self._expire(now)
        out = PhaseResult(frames=self._acks)
        self._acks = []
        kind = phase.kind
        if kind is PhaseKind.DATA:
            if node.has_data_work():
                node.data_tick(now)
        elif kind is PhaseKind.SERVE:
            share = phase.shares.get(self.node_id, 0.0)
            if share > 0:
                out.bursts_to = self._serve(now, share, out.frames)
        elif kind is PhaseKind.STEP and now + 1e-9 >= node.get_timer():
            node.handle_timer(now)
        in_window = self._window[0] <= now < self._window[1]
        for frame in node.frames_to_send():
            data = frame.data
            ptype = data[2] if len(data) > HEADER_SIZE else -1
            if ptype != PacketType.HELLO:
                out.control += 1
                if frame.dest is None:
                    out.control_broadcast = True
                elif frame.dest not in out.control_to:
                    out.control_to += (frame.dest,)
            if in_window:
                name = _TYPE_NAMES.get(ptype, "unknown")
                self.control_bytes[name] = self.control_bytes.get(name, 0) + len(data)
            out.frames.append(frame)
        out.backlog = node.radio.backlog()
        out.busy = node.has_data_work()
        if kind is PhaseKind.DATA and out.backlog > 0:
            out.due = tuple(node.radio.due_split())
            out.data_to = tuple(node.data_next_hops(now))
        return out

    def _serve(self, now: float, share: float, frames: list[Frame]) -> tuple[int, ...]:
        hops: list[int] = []
        for tx in self.node.data_serve(now, share):
            self._frame_seq = (self._frame_seq + 1) % _U32
            seq = self._frame_seq
            packet = DataBurstPacket.from_burst(
                tx.burst, self.node_id, tx.next_hop, seq, self._payload_bytes
            )
            self._pending[seq] = (tx, self._seq)
            frames.append(Frame(packet.encode(), tx.next_hop))
            self.counters["bursts_out"] += 1
            if tx.next_hop not in hops:
                hops.append(tx.next_hop)
        return tuple(hops)

    def _expire(self, now: float) -> None:
        """Transmissions whose acknowledgement is overdue failed: a link break each."""
        if not self._pending:
            return
        late = [s for s, (_, sent) in self._pending.items() if sent <= self._seq - ACK_AFTER_PHASES]
        for s in sorted(late):
            tx, _ = self._pending.pop(s)
            self.counters["bursts_unacked"] += 1
            self.node.data_link_failed(now, tx)

    # --- outputs ----------------------------------------------------------------------------

    def commands(self) -> list[Command]:
        node = self.node
        return node.commands() if isinstance(node, UavAgent) else []

    def records(self) -> list[Record]:
        return self.node.records()

    def snapshot(self, now: float) -> dict[str, Any]:
        """This node's part of the route map at ``now`` (``uav_agent.core.route_map``)."""
        return {"t": now, **route_map_part(self.node, now)}

    def stop(self, now: float) -> None:
        """The node dies now: its radio loses what it held, unacknowledged bursts included."""
        for tx, _ in self._pending.values():
            self.node.radio.link_failed(now, tx)
        self._pending.clear()
        self.node.radio_off(now)

    def final_report(self, now: float) -> dict[str, Any]:
        """The node's ledger, counters and control bytes, as plain data for the monitor.

        Call it once, at the end, after the mesh's last frames were fed in (the ground
        station's last phase is a DELIVER, so every acknowledgement that will ever come has
        come): a burst still unacknowledged then was not heard, and is lost as ``link``; what
        is still queued is settled as in flight (in the reported copy only).
        """
        for s in sorted(self._pending):
            tx, _ = self._pending.pop(s)
            self.node.radio.link_failed(now, tx)
        ledger = PacketLedger(self.node.params.metrics_window)
        ledger.merge(self.node.radio.ledger)
        for burst in self.node.radio.queue.peek():
            ledger.settle(IN_FLIGHT, burst, now)
        counters: Counter[str] = Counter()
        counters.update(self.node.counters)
        counters.update(self.node.radio.counters)
        counters.update(self.counters)
        return {
            "ledger": ledger.to_dict(),
            "counters": dict(sorted(counters.items())),
            "routing_counters": dict(sorted(self.node.routing.counters.items())),
            "control_bytes": dict(sorted(self.control_bytes.items())),
        }
