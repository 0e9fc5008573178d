"""The MAVLink side of one simulated vehicle, as a sans-IO state machine.

Shape (after aioquic's QuicConnection): ``receive_datagram(data, peer, now)`` feeds bytes in,
``handle_timer(now)`` runs what is due, ``datagrams_to_send()`` hands back (bytes, peer) pairs
and ``get_timer()`` says when to call again. ``peer`` is any hashable the adapter chooses (a UDP
address); ``None`` as a destination means "every known peer". Nothing here touches a socket or a
clock, so the same endpoint runs under a UDP adapter, a lockstep driver or a unit test.

Bytes that are not MAVLink, or whose CRC or signature fails, are counted and dropped.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Hashable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.autopilot import events as ev
from fw_sim.autopilot.vehicle import SimVehicle
from fw_sim.mavlink import telemetry
from fw_sim.mavlink.codec import SIGNING_EPOCH_UNIX, new_mavlink
from fw_sim.mavlink.commands import CommandIn, handle_command
from fw_sim.mavlink.flavour import ARDUPILOT, Flavour
from fw_sim.mavlink.mission_protocol import MissionFlavour, MissionProtocol

log = logging.getLogger(__name__)
M = mavlink2

# MAVLink renamed this capability bit MAV_PROTOCOL_CAPABILITY_RESERVED2 (same value, 65536);
# pymavlink 2.4.50 and later lack the old name. ArduPilot still sets the bit.
CAPABILITY_FLIGHT_INFORMATION: int = getattr(
    M,
    "MAV_PROTOCOL_CAPABILITY_FLIGHT_INFORMATION",
    getattr(M, "MAV_PROTOCOL_CAPABILITY_RESERVED2", 65536),
)

MAX_DATAGRAM = 1200  # bytes; several messages share one UDP datagram up to this size
MAX_PEERS = 16
HEARTBEAT_INTERVAL = 1.0
COMPID = M.MAV_COMP_ID_AUTOPILOT1
FIRMWARE_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255  # "4.5.7-official", as ArduPlane

Outgoing = tuple[Any, Hashable | None]


class VehicleEndpoint:
    """MAVLink 2 endpoint of ``vehicle``: heartbeat, telemetry, commands, params, missions."""

    def __init__(
        self,
        vehicle: SimVehicle,
        *,
        flavour: Flavour = ARDUPILOT,
        signing_key: bytes | None = None,
        unix_time_at_start: float = 0.0,
        stream_rates: dict[int, float] | None = None,
        start: float = 0.0,
    ) -> None:
        self.vehicle = vehicle
        self.flavour = flavour
        self.sysid = vehicle.sysid
        self._key = signing_key
        self._mav = new_mavlink(self.sysid, COMPID, signing_key)
        # Signing timestamps count 10 us since 2015; the adapter supplies the Unix time at start.
        self._signing_base = (
            int((unix_time_at_start - SIGNING_EPOCH_UNIX) * 1e5) if unix_time_at_start else 0
        )
        vehicle.unix_time_at_boot = unix_time_at_start
        self._parsers: dict[Hashable, Any] = {}
        self.peers: dict[Hashable, float] = {}
        self.static_peers: set[Hashable] = set()
        self.schedule = telemetry.StreamSchedule(stream_rates, start)
        self._next_heartbeat = start
        self._out: list[Outgoing] = []
        self.mission = MissionProtocol(
            vehicle.store,
            vehicle,
            MissionFlavour.ARDUPILOT if flavour.item0_is_home else MissionFlavour.GENERIC,
            self.sysid,
            COMPID,
        )
        self.counters: Counter[str] = Counter()
        self.kill_after_flush: str | None = None
        self._silent = False

    # --- peers ------------------------------------------------------------------------------

    def add_peer(self, peer: Hashable, *, static: bool = False) -> None:
        """A destination for everything the vehicle broadcasts (a --gcs address is static)."""
        if static:
            self.static_peers.add(peer)
        self.peers[peer] = self.peers.get(peer, 0.0)

    def _heard_from(self, peer: Hashable, now: float) -> None:
        if peer not in self.peers and len(self.peers) >= MAX_PEERS:
            dynamic = [p for p in self.peers if p not in self.static_peers]
            if not dynamic:
                return
            oldest = min(dynamic, key=lambda p: self.peers[p])
            del self.peers[oldest]
            self._parsers.pop(oldest, None)
        new = peer not in self.peers
        self.peers[peer] = now
        if new and not self.silent:
            # Greet a new ground station at once rather than at the next 1 Hz beat: under a
            # lockstep clock that does not move while it connects, it would wait forever.
            self._reply(self.build_by_id(M.MAVLINK_MSG_ID_HEARTBEAT, now), peer)

    @property
    def silent(self) -> bool:
        """A dead vehicle says nothing and hears nothing."""
        return self._silent or self.vehicle.dead

    # --- input ------------------------------------------------------------------------------

    def receive_datagram(self, data: bytes, peer: Hashable, now: float) -> None:
        if self.silent:
            return
        parser = self._parsers.get(peer)
        if parser is None:
            parser = new_mavlink(self.sysid, COMPID, self._key)
            self._parsers[peer] = parser
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink may still raise on pathological input
            log.debug("parser error from %s", peer, exc_info=True)
            self.counters["bad_frames"] += 1
            self._parsers.pop(peer, None)
            return
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                reason = getattr(msg, "reason", "")
                self.counters["bad_signature" if "signature" in reason else "bad_frames"] += 1
                continue
            self._heard_from(peer, now)
            self.counters["messages_in"] += 1
            try:
                self._dispatch(msg, kind, peer, now)
            except Exception:  # a handler bug must not stop the vehicle
                log.exception("error handling %s from %s", kind, peer)
                self.counters["handler_errors"] += 1

    def _for_us(self, msg: Any) -> bool:
        target = getattr(msg, "target_system", 0)
        return target in (0, self.sysid)

    def _dispatch(self, msg: Any, kind: str, peer: Hashable, now: float) -> None:
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg) and msg.target_component in (0, COMPID):
                self._command(msg, kind == "COMMAND_INT", peer, now)
        elif kind == "SET_MODE":
            if self._for_us(msg):
                ok = (
                    self.vehicle.set_mode(msg.custom_mode, now)
                    if (msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
                    else False
                )
                if self.flavour.ack_set_mode:
                    result = M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED
                    self._reply(
                        M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, result), peer
                    )
        elif kind == "PARAM_REQUEST_LIST":
            if self._for_us(msg):
                for name in self.vehicle.params:
                    self._reply(self._param_value(name), peer)
        elif kind == "PARAM_REQUEST_READ":
            if self._for_us(msg):
                self._param_read(msg, peer)
        elif kind == "PARAM_SET":
            if self._for_us(msg):
                self._param_set(msg, peer)
        elif kind == "REQUEST_DATA_STREAM":
            if self._for_us(msg):
                hz = float(msg.req_message_rate) if msg.start_stop else 0.0
                self.schedule.set_group_rate(msg.req_stream_id, hz, now)
        elif (
            kind in ("MISSION_ITEM_INT", "MISSION_ITEM")
            and msg.current in (2, 3)
            and (self.flavour.guided_mission_item)
        ):
            if self._for_us(msg):
                self._guided_item(msg, kind == "MISSION_ITEM_INT", peer, now)
        elif kind.startswith("MISSION_"):
            self._queue_all(self.mission.handle_message(msg, peer, now))
        # Anything else (GCS heartbeats, RC overrides, ...) needs no answer.

    def _command(self, msg: Any, is_int: bool, peer: Hashable, now: float) -> None:
        if is_int:
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                float(msg.x),
                float(msg.y),
                msg.z,
            )
            frame = msg.frame
        else:
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            )
            frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        c = CommandIn(
            msg.command, params, is_int, frame, peer, (msg.get_srcSystem(), msg.get_srcComponent())
        )
        mark = len(self._out)
        result = handle_command(self, c, now)
        self.counters["commands"] += 1
        # The ack goes ahead of whatever the command asked for, as ArduPilot sends them.
        ack = M.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._out.insert(mark, (ack, peer))

    def _guided_item(self, msg: Any, is_int: bool, peer: Hashable, now: float) -> None:
        v = self.vehicle
        x, y = (msg.x, msg.y) if is_int else (round(msg.x * 1e7), round(msg.y * 1e7))
        target = v.place(x, y, float(msg.z), msg.frame)
        if msg.current == 3:
            # ArduPlane: current=3 changes only the altitude of the guided target.
            v.fleet.alt_target[v.i] = target.alt
            ok = True
        else:
            ok = v.guided_goto(target, now)
        result = M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR
        self._reply(
            M.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), result, msg.mission_type
            ),
            peer,
        )

    # --- parameters -------------------------------------------------------------------------

    def _param_value(self, name: str) -> Any:
        table = self.vehicle.params
        spec = table.spec(name)
        return M.MAVLink_param_value_message(
            name.encode("ascii"), float(table[name]), int(spec.ptype), len(table), table.index(name)
        )

    def _param_read(self, msg: Any, peer: Hashable) -> None:
        table = self.vehicle.params
        name: str | None
        if msg.param_index >= 0:
            name = table.name_at(msg.param_index)
        else:
            raw = msg.param_id
            name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
            name = name.rstrip("\x00")
        if name is None or name not in table:
            self.counters["unknown_params"] += 1
            return
        self._reply(self._param_value(name), peer)

    def _param_set(self, msg: Any, peer: Hashable) -> None:
        table = self.vehicle.params
        raw = msg.param_id
        name = (raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)).rstrip(
            "\x00"
        )
        if name not in table:
            self.counters["unknown_params"] += 1
            return
        try:
            table.set(name, float(msg.param_value))
        except ValueError as exc:
            self.counters["rejected_params"] += 1
            self._reply(
                M.MAVLink_statustext_message(
                    M.MAV_SEVERITY_WARNING, str(exc)[:50].encode("ascii", "replace")
                ),
                peer,
            )
        # The spec answers a set, accepted or not, with the value now held.
        self.queue_now(self._param_value(name))

    # --- output -----------------------------------------------------------------------------

    def build(self, name: str, now: float) -> Any:
        return self.build_by_id(telemetry.ID[name], now)

    def build_by_id(self, msg_id: int, now: float) -> Any | None:
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return telemetry.build_heartbeat(self.vehicle, now, self.flavour.autopilot)
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version()
        builder = telemetry.BUILDERS.get(msg_id)
        return builder(self.vehicle, now) if builder is not None else None

    def _autopilot_version(self) -> Any:
        caps = (
            M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
            | CAPABILITY_FLIGHT_INFORMATION
        )
        return M.MAVLink_autopilot_version_message(
            caps,
            FIRMWARE_VERSION,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0x1209,
            0x5740,
            self.sysid,
            [0] * 18,
        )

    def queue_now(self, msg: Any | None) -> None:
        if msg is not None:
            self._out.append((msg, None))

    def _reply(self, msg: Any, peer: Hashable) -> None:
        self._out.append((msg, peer))

    def _queue_all(self, items: list[tuple[Any, Hashable]]) -> None:
        self._out.extend(items)

    def _drain_events(self, now: float) -> None:
        for e in self.vehicle.events:
            if isinstance(e, ev.ItemReached):
                self.queue_now(M.MAVLink_mission_item_reached_message(e.seq))
            elif isinstance(e, ev.CurrentChanged):
                self.queue_now(self.build("MISSION_CURRENT", now))
            elif isinstance(e, ev.HomeChanged):
                self.queue_now(self.build("HOME_POSITION", now))
            elif isinstance(e, ev.StatusText):
                self.queue_now(
                    M.MAVLink_statustext_message(
                        int(e.severity), e.text[:50].encode("ascii", "replace")
                    )
                )
            elif isinstance(e, ev.ModeChanged):
                self.queue_now(self.build_by_id(M.MAVLINK_MSG_ID_HEARTBEAT, now))
            elif isinstance(e, ev.Died):
                self.counters["died"] += 1
        self.vehicle.events.clear()

    def handle_timer(self, now: float) -> None:
        if self.silent:
            self.vehicle.events.clear()
            return
        listening = bool(self.peers)
        if listening:
            self._drain_events(now)
        else:
            # Nobody to tell: keep the schedule moving but build nothing.
            self.vehicle.events.clear()
        if now + telemetry.DUE_EPSILON >= self._next_heartbeat:
            if listening:
                self.queue_now(self.build_by_id(M.MAVLINK_MSG_ID_HEARTBEAT, now))
            self._next_heartbeat += HEARTBEAT_INTERVAL
            if self._next_heartbeat <= now:
                self._next_heartbeat = now + HEARTBEAT_INTERVAL
        for msg_id in self.schedule.due(now):
            if listening:
                self.queue_now(self.build_by_id(msg_id, now))
        self._queue_all(self.mission.handle_timer(now))

    def get_timer(self) -> float | None:
        if self.silent:
            return None
        deadlines = [self._next_heartbeat]
        nxt = self.schedule.next_deadline()
        if nxt is not None:
            deadlines.append(nxt)
        mission = self.mission.get_timer()
        if mission is not None:
            deadlines.append(mission)
        return min(deadlines)

    def datagrams_to_send(self, now: float) -> list[tuple[bytes, Hashable]]:
        """Pack what is queued; consecutive messages for the same peers share a datagram."""
        if self.silent:
            self._out.clear()
            return []
        out: list[tuple[bytes, Hashable]] = []
        if not self._out:
            return out
        peers = list(self.peers)
        pending: dict[Hashable, bytearray] = {}
        mav = self._mav
        if self._key is not None:
            ts = self._signing_base + int(now * 1e5)
            mav.signing.timestamp = max(mav.signing.timestamp, ts)
        for msg, dest in self._out:
            data = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
            self.counters["messages_out"] += 1
            for p in peers if dest is None else [dest]:
                buf = pending.get(p)
                if buf is None:
                    pending[p] = bytearray(data)
                elif len(buf) + len(data) > MAX_DATAGRAM:
                    out.append((bytes(buf), p))
                    pending[p] = bytearray(data)
                else:
                    buf.extend(data)
        for p, buf in pending.items():
            out.append((bytes(buf), p))
        self._out.clear()
        if self.kill_after_flush is not None:
            self.vehicle.kill(self.kill_after_flush)
            self.kill_after_flush = None
        return out
