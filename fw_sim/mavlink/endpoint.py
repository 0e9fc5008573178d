"""The MAVLink side of one simulated vehicle, as a sans-IO state machine.

Shape (after aioquic's QuicConnection): ``receive_datagram(data, peer, now)`` feeds bytes in,
``handle_timer(now)`` runs what is due, ``datagrams_to_send()`` hands back (bytes, peer) pairs
and ``get_timer()`` says when to call again. ``peer`` is any hashable the adapter chooses (a UDP
address); ``None`` as a destination means "every known peer". Nothing here touches a socket or a
clock, so the same endpoint runs under a UDP adapter, a lockstep driver or a unit test.

Bytes that are not MAVLink, or whose CRC or signature fails, are counted and dropped. Every
field a handler uses is range-checked first (``fw_sim.mavlink.guard``) and refused with
ArduPilot's answer; a message that cannot be built or packed is dropped and counted. Nothing a
peer sends raises out of ``receive_datagram``, ``handle_timer`` or ``datagrams_to_send``; each
kind of bad input is logged in one rate-limited line (``BadInputLog``), never a traceback.
"""

from __future__ import annotations

import logging
from collections import Counter, OrderedDict
from collections.abc import Hashable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.autopilot import events as ev
from fw_sim.autopilot.vehicle import SimVehicle
from fw_sim.mavlink import telemetry
from fw_sim.mavlink.codec import SIGNING_EPOCH_UNIX, new_mavlink
from fw_sim.mavlink.commands import POSITION_FRAMES, CommandIn, handle_command
from fw_sim.mavlink.flavour import ARDUPILOT, Flavour
from fw_sim.mavlink.guard import (
    BadInputLog,
    degrees_to_e7,
    valid_alt,
    valid_lat_lon_e7,
)
from fw_sim.mavlink.mission_protocol import MissionFlavour, MissionProtocol, MissionResult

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
# Parsers, one per source address, kept least recently used first: a sender spraying garbage
# from many ports (which never becomes a peer) costs at most this many parsers.
MAX_PARSERS = 64
MAX_STREAM_HZ = 1000.0  # as SET_MESSAGE_INTERVAL's 1 ms floor
INT64_MAX = 2**63 - 1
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
        bad_input: BadInputLog | None = None,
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
        self._parsers: OrderedDict[Hashable, Any] = OrderedDict()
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
        # Shared by the endpoints of a process, so one kind of bad input is one log line.
        self.bad_input = bad_input if bad_input is not None else BadInputLog()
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
        self.counters["datagrams_in"] += 1
        parser = self._parser(peer)
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception as exc:  # pymavlink may still raise on pathological input
            self.counters["bad_frames"] += 1
            self._bad("unparsable datagram", f"{type(exc).__name__} from {peer}")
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
            except Exception as exc:  # a handler bug must not stop the vehicle
                self.counters["handler_errors"] += 1
                self._bad(f"{kind} handler error", f"{type(exc).__name__}: {exc}")
                log.debug("error handling %s from %s", kind, peer, exc_info=True)

    def _parser(self, peer: Hashable) -> Any:
        parser = self._parsers.get(peer)
        if parser is not None:
            self._parsers.move_to_end(peer)
            return parser
        parser = new_mavlink(self.sysid, COMPID, self._key)
        self._parsers[peer] = parser
        if len(self._parsers) > MAX_PARSERS:
            # The least recently used that is not a peer: a flood from many ports must not
            # cost a ground station its parser (and its signing replay state).
            victim = next((p for p in self._parsers if p not in self.peers), None)
            if victim is not None:
                del self._parsers[victim]
                self.counters["parsers_evicted"] += 1
        return parser

    def _bad(self, kind: str, detail: str) -> None:
        """Count one bad input of ``kind`` and let the shared log decide whether to say so."""
        self.counters["bad_input"] += 1
        self.bad_input.report(kind, f"vehicle {self.sysid}: {detail}")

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
                    # Addressed to the requester, as ArduPilot's COMMAND_ACK always is.
                    ack = M.MAVLink_command_ack_message(
                        M.MAVLINK_MSG_ID_SET_MODE,
                        result,
                        0,
                        0,
                        msg.get_srcSystem(),
                        msg.get_srcComponent(),
                    )
                    self._reply(ack, peer)
        elif kind == "TIMESYNC":
            # ArduPilot's handle_timesync: a request (tc1 = 0) is answered with our time since
            # boot in nanoseconds and the requester's ts1; a reply (tc1 != 0) needs nothing.
            if msg.tc1 == 0:
                # Never 0 (at boot): a tc1 of 0 would read as a request and be answered back.
                tc1 = min(max(int(now * 1e9), 1), INT64_MAX)
                self._reply(M.MAVLink_timesync_message(tc1, msg.ts1), peer)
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
                hz = min(float(msg.req_message_rate), MAX_STREAM_HZ) if msg.start_stop else 0.0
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
        if result == M.MAV_RESULT_DENIED:
            self.counters["commands_denied"] += 1
            shown = ", ".join(f"{p:g}" for p in params)
            self._bad(f"{kind_name(is_int)} {msg.command} denied", f"params ({shown})")
        # The ack goes ahead of whatever the command asked for, as ArduPilot sends them.
        ack = M.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._out.insert(mark, (ack, peer))

    def _guided_item(self, msg: Any, is_int: bool, peer: Hashable, now: float) -> None:
        v = self.vehicle
        result, target = self._guided_target(msg, is_int)
        if target is None:
            self.counters["guided_items_rejected"] += 1
            self._bad(
                f"{msg.get_type()} current={msg.current} rejected",
                f"{result.name} (frame {msg.frame}, x {msg.x}, y {msg.y}, z {msg.z})",
            )
            ok = False
        elif msg.current == 3:
            # ArduPlane: current=3 changes only the altitude of the guided target.
            v.change_altitude(target.alt)
            ok = True
        else:
            ok = v.guided_goto(target, now)
        if target is not None:
            result = MissionResult.ACCEPTED if ok else MissionResult.ERROR
        self._reply(
            M.MAVLink_mission_ack_message(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                int(result),
                getattr(msg, "mission_type", 0) or 0,
            ),
            peer,
        )

    def _guided_target(self, msg: Any, is_int: bool) -> tuple[MissionResult, Any]:
        """The place a guided MISSION_ITEM(_INT) names, or the MAV_MISSION_RESULT AP_Mission's
        conversion gives it (UNSUPPORTED_FRAME, INVALID_PARAM5_X / 6_Y / 7) and None."""
        if msg.frame not in POSITION_FRAMES:
            return MissionResult.UNSUPPORTED_FRAME, None
        if is_int:
            lat: int | None = msg.x
            lon: int | None = msg.y
        else:
            lat, lon = degrees_to_e7(msg.x), degrees_to_e7(msg.y)
        if lat is None or not valid_lat_lon_e7(lat, 0):
            return MissionResult.INVALID_PARAM5_X, None
        if lon is None or not valid_lat_lon_e7(0, lon):
            return MissionResult.INVALID_PARAM6_Y, None
        if not valid_alt(msg.z):
            return MissionResult.INVALID_PARAM7, None
        target = self.vehicle.place(lat, lon, float(msg.z), msg.frame)
        if not valid_alt(target.alt):
            return MissionResult.INVALID_PARAM7, None
        return MissionResult.ACCEPTED, target

    # --- parameters -------------------------------------------------------------------------

    def _param_value(self, name: str) -> Any:
        table = self.vehicle.params
        spec = table.spec(name)
        return M.MAVLink_param_value_message(
            name.encode("ascii"), float(table[name]), int(spec.ptype), len(table), table.index(name)
        )

    def _param_read(self, msg: Any, peer: Hashable) -> None:
        table = self.vehicle.params
        name: str | None = (
            table.name_at(msg.param_index) if msg.param_index >= 0 else _param_name(msg.param_id)
        )
        if name is None or name not in table:
            self.counters["unknown_params"] += 1
            self._bad("PARAM_REQUEST_READ unknown", f"{name!r} / index {msg.param_index}")
            return
        self._reply(self._param_value(name), peer)

    def _param_set(self, msg: Any, peer: Hashable) -> None:
        table = self.vehicle.params
        name = _param_name(msg.param_id)
        if name not in table:
            # ArduPilot ignores a set of a parameter it does not have.
            self.counters["unknown_params"] += 1
            self._bad("PARAM_SET unknown", repr(name))
            return
        value = float(msg.param_value)
        try:
            table.set(name, value)
        except ValueError as exc:
            self.counters["rejected_params"] += 1
            self._bad("PARAM_SET rejected", str(exc))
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
        """The message ``msg_id`` as of ``now``; None if there is no builder for it or the
        builder failed (counted, logged once per decade: the vehicle goes on)."""
        try:
            return self._build(msg_id, now)
        except Exception as exc:
            self.counters["build_errors"] += 1
            self._bad(f"cannot build message {msg_id}", f"{type(exc).__name__}: {exc}")
            return None

    def _build(self, msg_id: int, now: float) -> Any | None:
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
            try:
                data = msg.pack(mav)
            except Exception as exc:  # struct.error, OverflowError: a field out of its type
                self.counters["pack_errors"] += 1
                self._bad(f"cannot pack {msg.get_type()}", f"{type(exc).__name__}: {exc}")
                continue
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


def kind_name(is_int: bool) -> str:
    return "COMMAND_INT" if is_int else "COMMAND_LONG"


def _param_name(raw: Any) -> str:
    """A param_id as the C string ArduPilot reads: up to the first NUL."""
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\x00", 1)[0]
