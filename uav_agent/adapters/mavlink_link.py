"""The MAVLink 2 adapter between an agent core and its ArduPlane-class autopilot.

``MavlinkLink`` turns the autopilot's stream into :class:`~uav_agent.core.io.Telemetry` (local
east/north metres from the caller's :class:`~fw_sim.geo.GeoFrame`) and the core's
:class:`~uav_agent.core.io.GoTo` / :class:`~uav_agent.core.io.Loiter` into the guided-mode
messages ArduPlane accepts. It talks to fw_sim today and to a real ArduPlane unchanged;
``docs/autopilots.md`` lists every ArduPlane behaviour relied on, with its source.

Shape: ``connect()`` blocks (with a deadline) until the autopilot is found, its streams are
requested and it flies GUIDED; after that everything is driven by ``poll(now)``, which never
blocks: it reads what is pending, runs the due timers (our 1 Hz heartbeat, command retries,
link-loss detection, the stream watchdog) and returns a fresh ``Telemetry`` when a new
GLOBAL_POSITION_INT arrived. ``get_timer()`` is the next deadline and ``wait(timeout_s)``
blocks until bytes arrive, so a process loop is::

    with MavlinkLink(url, geo) as link:
        link.connect(30.0)
        while running:
            link.wait(max(0.0, min(link.get_timer(), agent.get_timer()) - clock()))
            now = clock()
            tel = link.poll(now)
            if tel is not None:
                agent.on_telemetry(now, tel)
            agent.handle_timer(now)
            for command in agent.commands():
                link.send(command)

Every deadline is an absolute time on the link's ``clock`` (``time.monotonic`` by default);
a ``now`` passed to ``poll`` must come from the same clock. Not thread-safe: one thread.

Commands and their acknowledgements (the only state machine here). Each command lives in a
slot until its acknowledgement arrives:

- ``guided``: a GoTo as MISSION_ITEM_INT current=2, answered by MISSION_ACK (any MISSION_ACK:
  it names no item); a Loiter as COMMAND_INT DO_REPOSITION, answered by COMMAND_ACK 192.
- ``mode``: COMMAND_LONG DO_SET_MODE, COMMAND_ACK 176.
- ``arm``: COMMAND_LONG COMPONENT_ARM_DISARM, COMMAND_ACK 400.
- ``interval``: COMMAND_LONG SET_MESSAGE_INTERVAL, COMMAND_ACK 511; one message at a time,
  since the acknowledgement does not say which message it was for.

A slot holds one command; a new one replaces (supersedes) it. Unanswered, a command is sent
again every ``RETRY_PERIOD_S`` up to ``MAX_RETRIES`` times, then it has failed. ACCEPTED
acknowledges it; IN_PROGRESS extends its deadline; TEMPORARILY_REJECTED is retried like no
answer; any other result fails it. ``send()`` commands are counted as ``commands_*``, the
link's own requests as ``internal_*``.
"""

from __future__ import annotations

import errno
import logging
import math
import struct
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Literal, Self

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.geo import GeoFrame
from uav_agent.core.io import Command, GoTo, Loiter, Telemetry

log = logging.getLogger(__name__)
M = mavlink2

MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_COMP_ID_AUTOPILOT1 = 1
PLANE_MODE_GUIDED = 15
"""ArduPlane's GUIDED in HEARTBEAT.custom_mode and DO_SET_MODE param2."""
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1

DEFAULT_LINK_TIMEOUT_S = 3.0
HEARTBEAT_PERIOD_S = 1.0
RETRY_PERIOD_S = 1.0
MAX_RETRIES = 3
MAX_MESSAGES_PER_POLL = 2000
"""Bound on one poll's reading, so a flood cannot starve the caller's loop."""

_ACCEPTED = int(M.MAV_RESULT_ACCEPTED)
_IN_PROGRESS = int(M.MAV_RESULT_IN_PROGRESS)
_TEMPORARILY_REJECTED = int(M.MAV_RESULT_TEMPORARILY_REJECTED)
_NO_ANSWER = -1
"""Result passed to a completion callback when every retry went unanswered."""


class MavlinkLinkError(RuntimeError):
    """The autopilot refused what ``connect()`` needs (GUIDED, arming), or the link is closed."""


@dataclass(frozen=True, slots=True)
class StreamRequest:
    """A message the agent needs, its rate, and the ArduPilot stream group carrying it."""

    msg_id: int
    hz: float
    required: bool
    """Refused or unanswered, a required message makes the link fall back to
    REQUEST_DATA_STREAM (firmware older than ArduPilot 4.0)."""
    stream_id: int | None


STREAMS: tuple[StreamRequest, ...] = (
    StreamRequest(
        int(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT), 4.0, True, int(M.MAV_DATA_STREAM_POSITION)
    ),
    StreamRequest(
        int(M.MAVLINK_MSG_ID_SYS_STATUS), 1.0, True, int(M.MAV_DATA_STREAM_EXTENDED_STATUS)
    ),
    # Every autopilot sends its heartbeat at 1 Hz anyway; asked for, not insisted on.
    StreamRequest(int(M.MAVLINK_MSG_ID_HEARTBEAT), 1.0, False, None),
)


def _with_position_rate(hz: float) -> tuple[StreamRequest, ...]:
    if not (math.isfinite(hz) and hz > 0):
        raise ValueError(f"position_hz must be a positive number, got {hz}")
    pos = int(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    return tuple(
        StreamRequest(r.msg_id, hz, r.required, r.stream_id) if r.msg_id == pos else r
        for r in STREAMS
    )


LEAN_SILENCE: tuple[int, ...] = (
    int(M.MAVLINK_MSG_ID_ATTITUDE),
    int(M.MAVLINK_MSG_ID_VFR_HUD),
    int(M.MAVLINK_MSG_ID_GPS_RAW_INT),
    int(M.MAVLINK_MSG_ID_SYSTEM_TIME),
    int(M.MAVLINK_MSG_ID_MISSION_CURRENT),
    int(M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
    int(M.MAVLINK_MSG_ID_BATTERY_STATUS),
    int(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
)
"""Streamed messages an agent never reads (it needs position, SYS_STATUS and HEARTBEAT)."""


_POSITION_ID = int(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
_POSITION = M.MAVLink_global_position_int_message
_POSITION_LEN = _POSITION.unpacker.size
_POSITION_CRC_EXTRA = bytes([_POSITION.crc_extra])
_POSITION_FIELDS = struct.Struct("<Iiiii hh")
"""time_boot_ms, lat, lon, alt, relative_alt, vx, vy: the wire order's first seven."""
_V2_MAGIC = 0xFD
_V2_HEADER = 10
"""Magic, length, incompat and compat flags, seq, sysid, compid, 3-byte message id."""
_UDP_MAX = 65535


Slot = Literal["guided", "mode", "arm", "interval"]
Done = Callable[[int, float], None]
"""Completion callback: (MAV_RESULT or MAV_MISSION_RESULT, or _NO_ANSWER; now)."""


@dataclass(slots=True)
class _Pending:
    """A command waiting for its acknowledgement."""

    label: str
    ack: Literal["command", "mission"]
    command: int
    """MAV_CMD the COMMAND_ACK must name (unused for MISSION_ACK)."""
    build: Callable[[int], Any]
    """Attempt number (0 first) -> the MAVLink message to send."""
    agent: bool
    on_done: Done | None
    deadline: float = 0.0
    attempts: int = 0


class MavlinkLink:
    """One MAVLink 2 connection to one ArduPlane-class autopilot.

    ``url`` is any pymavlink connection string: ``udpin:0.0.0.0:14550`` (listen),
    ``udpout:127.0.0.1:14550`` (send first, as to fw_sim or SITL), ``tcp:127.0.0.1:5760``,
    or a serial device ``/dev/ttyAMA0,921600`` (needs pyserial). ``sysid_target`` pins the
    autopilot's system id (None: the first autopilot heard). ``signing_key`` (32 bytes)
    signs everything sent and rejects every message not signed with it.
    """

    def __init__(
        self,
        url: str,
        geo: GeoFrame,
        *,
        sysid_target: int | None = None,
        source_system: int = 1,
        source_component: int = MAV_COMP_ID_ONBOARD_COMPUTER,
        signing_key: bytes | None = None,
        clock: Callable[[], float] = time.monotonic,
        link_timeout_s: float = DEFAULT_LINK_TIMEOUT_S,
        reassert_guided: bool = True,
        position_hz: float | None = None,
        silence: tuple[int, ...] = (),
    ) -> None:
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(signing_key)}")
        if link_timeout_s <= 0:
            raise ValueError(f"link_timeout_s must be positive, got {link_timeout_s}")
        self.url = url
        self.geo = geo
        self.sysid_target = sysid_target
        self.source_system = source_system
        self.source_component = source_component
        self.link_timeout_s = link_timeout_s
        self.reassert_guided = reassert_guided
        # A lockstep run steps every physics tick: it wants a position every tick.
        self.streams = STREAMS if position_hz is None else _with_position_rate(position_hz)
        # Messages the agent does not read, turned off (interval -1) to save both ends the
        # parsing: LEAN_SILENCE for a swarm of agents on one machine.
        self.streams += tuple(StreamRequest(m, 0.0, False, None) for m in silence)
        self.counters: Counter[str] = Counter()
        self._clock = clock
        self._conn: Any = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=source_component
        )
        # mavutil starts in MAVLink 1 and switches (through a process-wide environment
        # variable) only once it hears MAVLink 2; give this connection its own MAVLink 2 codec
        # from the first byte instead, so that signing works before anything is heard.
        mav = M.MAVLink(self._conn, srcSystem=source_system, srcComponent=source_component)
        mav.robust_parsing = True
        self._conn.mav = mav
        self._conn.WIRE_PROTOCOL_VERSION = "2.0"
        self._conn.first_byte = False
        if signing_key is not None:
            self._conn.setup_signing(signing_key, sign_outgoing=True, link_id=0)
        # The autopilot's per-tick position is read here, not by pymavlink (its generic parse
        # is most of an agent's MAVLink cost): on a UDP link that sends to the autopilot
        # (udpout, the SITL case), unsigned. Everything else still goes to pymavlink.
        self._fast_socket: Any = None
        if (
            signing_key is None
            and isinstance(self._conn, mavutil.mavudp)
            and not self._conn.udp_server
            and not self._conn.broadcast
        ):
            self._fast_socket = self._conn.port
        self._closed = False
        # The autopilot, once heard.
        self._target: int | None = None
        self._connected = False
        self._last_heartbeat: float | None = None
        self._custom_mode: int | None = None
        self._base_mode = 0
        # Telemetry.
        self._position: tuple[float, float] | None = None
        self._velocity: tuple[float, float] = (0.0, 0.0)
        self._altitude = math.nan
        self._battery = math.nan
        self._fresh = False
        self._last_position_at: float | None = None
        self._position_boot_s = -math.inf
        # Timers and commands.
        self._next_heartbeat = -math.inf
        self._pending: dict[Slot, _Pending] = {}
        self._stream_queue: list[StreamRequest] = []
        self._use_data_stream = False
        self._streams_requested_at = -math.inf
        self._want_guided = False
        self._last_guided: Command | None = None
        self._refusal: str | None = None

    # --- read-outs ---------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """The autopilot's heartbeat was heard within ``link_timeout_s``."""
        return self._connected

    @property
    def target_system(self) -> int | None:
        return self._target

    @property
    def mode(self) -> int | None:
        """The autopilot's flight mode (HEARTBEAT.custom_mode, ArduPlane numbering)."""
        return self._custom_mode

    @property
    def armed(self) -> bool:
        return bool(self._base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def telemetry(self) -> Telemetry | None:
        """The latest state, fresh or not (None before the first GLOBAL_POSITION_INT)."""
        if self._position is None:
            return None
        return Telemetry(self._position, self._velocity, self._altitude, self._battery)

    @property
    def position_boot_s(self) -> float:
        """The autopilot's own time (GLOBAL_POSITION_INT.time_boot_ms) of the latest position;
        -inf before the first. fw-sim boots at run time 0, so in lockstep it is run time."""
        return self._position_boot_s

    def await_position(self, boot_s: float, timeout_s: float) -> bool:
        """Read what is pending and run due timers, then go on reading until a position
        stamped ``boot_s`` or later has come, or ``timeout_s`` wall seconds have passed; True
        if it came. (A lockstep driver knows the step was taken.)"""
        deadline = time.monotonic() + timeout_s
        self._service(self._clock())
        while self._position_boot_s < boot_s - 1e-6:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._conn.select(min(left, 0.05))
            self._service(self._clock())
        return True

    def take_fresh(self) -> Telemetry | None:
        """The telemetry if a new position came since the last take or poll (no reading:
        after :meth:`await_position`)."""
        if not self._fresh:
            return None
        self._fresh = False
        return self.telemetry

    def pending(self) -> list[str]:
        """Labels of the commands still waiting for their acknowledgement."""
        return [p.label for p in self._pending.values()]

    # --- connection --------------------------------------------------------------------------

    def connect(self, timeout_s: float = 30.0, *, arm: bool = False, guided: bool = True) -> None:
        """Find the autopilot, request its streams, fly GUIDED (and arm, if asked).

        Blocks until done or ``timeout_s`` has passed (``TimeoutError``). A refused GUIDED
        or arm raises ``MavlinkLinkError``. ``arm`` is for simulators: a real aircraft is
        armed by its pilot. With ``guided`` False the mode is left as it is.
        """
        self._check_open()
        deadline = self._clock() + timeout_s
        self._want_guided = guided
        self._refusal = None
        self._wait_until(lambda: self._target is not None, deadline, "no autopilot HEARTBEAT")
        now = self._clock()
        self._request_streams(now)
        if guided:
            if self._custom_mode != PLANE_MODE_GUIDED:
                self._set_guided(now)
            self._wait_until(
                lambda: self._custom_mode == PLANE_MODE_GUIDED, deadline, "not in GUIDED"
            )
        if arm and not self.armed:
            self._submit(
                "arm",
                _Pending(
                    "arm",
                    "command",
                    int(M.MAV_CMD_COMPONENT_ARM_DISARM),
                    lambda k: self._command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, k, 1.0),
                    agent=False,
                    on_done=self._refuse_unless_accepted("arm"),
                ),
                self._clock(),
            )
            self._wait_until(lambda: self.armed, deadline, "not armed")
        log.info(
            "connected to system %s (mode %s, %s)",
            self._target,
            self._custom_mode,
            "armed" if self.armed else "disarmed",
        )

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._connected = False
            self._conn.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # --- the loop ----------------------------------------------------------------------------

    def poll(self, now: float | None = None) -> Telemetry | None:
        """Read everything pending, run due timers; a Telemetry if a new position arrived."""
        if self._closed:
            return None
        now = self._clock() if now is None else now
        self._service(now)
        if not self._fresh:
            return None
        self._fresh = False
        return self.telemetry

    def get_timer(self) -> float:
        """The next deadline: heartbeat to send, retry, or link-loss check."""
        deadlines = [self._next_heartbeat]
        deadlines.extend(p.deadline for p in self._pending.values())
        if self._connected and self._last_heartbeat is not None:
            deadlines.append(self._last_heartbeat + self.link_timeout_s)
        return min(deadlines)

    def wait(self, timeout_s: float) -> bool:
        """Block until bytes are readable or ``timeout_s`` passes; True if readable."""
        self._check_open()
        return bool(self._conn.select(max(0.0, timeout_s)))

    def send(self, command: Command) -> None:
        """Command the autopilot: GoTo as a guided "fly to", Loiter as DO_REPOSITION."""
        self._check_open()
        if self._target is None:
            raise MavlinkLinkError("send() before connect(): no autopilot known")
        now = self._clock()
        self._last_guided = command
        if isinstance(command, GoTo) and self._custom_mode != PLANE_MODE_GUIDED:
            # ArduPlane takes a guided target only in GUIDED (a Loiter switches the mode).
            log.warning("GoTo while the autopilot is in mode %s: expect a refusal", self.mode)
        self._send_guided(command, now)

    # --- internals: I/O ----------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise MavlinkLinkError("the link is closed")

    def _transmit(self, msg: Any) -> None:
        try:
            self._conn.mav.send(msg)
        except OSError as exc:
            self.counters["send_errors"] += 1
            log.debug("send failed: %s", exc)

    def _service(self, now: float) -> None:
        if self._fast_socket is not None:
            self._read_fast(now)
        else:
            for _ in range(MAX_MESSAGES_PER_POLL):
                try:
                    msg = self._conn.recv_msg()
                except OSError as exc:
                    self.counters["read_errors"] += 1
                    log.debug("read failed: %s", exc)
                    break
                if msg is None:
                    break
                self._handle(msg, now)
        self._timers(now)

    def _read_fast(self, now: float) -> None:
        """Every waiting datagram, frame by frame and in order, as ``recv_msg`` would hand
        them over: an unsigned MAVLink 2 GLOBAL_POSITION_INT with a good checksum is decoded
        here; any other frame, and anything that is not a whole frame, goes to pymavlink's
        parser (which also keeps any bytes left over, so it then takes the whole datagram)."""
        sock = self._fast_socket
        mav = self._conn.mav
        messages = 0
        while messages < MAX_MESSAGES_PER_POLL:
            try:
                data = sock.recv(_UDP_MAX)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return
                self.counters["read_errors"] += 1
                log.debug("read failed: %s", exc)
                return
            size = len(data)
            off = 0
            while off < size:
                if mav.buf_len() > 0:
                    end = size  # pymavlink holds the start of a frame: it takes the rest
                elif data[off] != _V2_MAGIC or size - off < _V2_HEADER + 2:
                    end = size
                else:
                    plen = data[off + 1]
                    end = off + _V2_HEADER + plen + 2
                    if data[off + 2] & 1:  # signed: pymavlink checks the signature
                        end += 13
                    elif (
                        end <= size
                        and data[off + 7] == _POSITION_ID
                        and data[off + 8] == 0
                        and data[off + 9] == 0
                        and data[off + 2] == 0
                        and plen <= _POSITION_LEN
                        and self._fast_position(data, off, plen, now)
                    ):
                        messages += 1
                        off = end
                        continue
                    end = min(end, size)
                for msg in mav.parse_buffer(data[off:end]) or ():
                    self._conn.post_message(msg)
                    self._handle(msg, now)
                    messages += 1
                off = end

    def _fast_position(self, data: bytes, off: int, plen: int, now: float) -> bool:
        """Decode one GLOBAL_POSITION_INT frame at ``off``; False (nothing done) if its
        checksum is wrong, so that pymavlink reports it as bad data."""
        crc = M.x25crc(data[off + 1 : off + _V2_HEADER + plen])
        crc.accumulate(_POSITION_CRC_EXTRA)
        tail = off + _V2_HEADER + plen
        if crc.crc != data[tail] | data[tail + 1] << 8:
            return False
        payload = data[off + _V2_HEADER : tail]
        if plen < _POSITION_LEN:  # MAVLink 2 drops trailing zero bytes
            payload += bytes(_POSITION_LEN - plen)
        self.counters["messages_in"] += 1
        src, comp = data[off + 5], data[off + 6]
        if src != self._target or comp != MAV_COMP_ID_AUTOPILOT1:
            self.counters["messages_other"] += 1
            return True
        boot_ms, lat, lon, _alt, rel_alt, vx, vy = _POSITION_FIELDS.unpack_from(payload)
        self._on_position(lat, lon, rel_alt, vx, vy, boot_ms, now)
        return True

    def _on_position(
        self, lat: int, lon: int, rel_alt: int, vx: int, vy: int, boot_ms: int, now: float
    ) -> None:
        self._position = self.geo.to_local_e7(lat, lon)
        self._velocity = (float(vy) / 100.0, float(vx) / 100.0)
        self._altitude = float(rel_alt) / 1000.0
        self._fresh = True
        self._last_position_at = now
        self._position_boot_s = boot_ms / 1000.0
        self.counters["positions"] += 1

    def _wait_until(self, done: Callable[[], bool], deadline: float, what: str) -> None:
        while True:
            now = self._clock()
            self._service(now)
            if self._refusal is not None:
                raise MavlinkLinkError(self._refusal)
            if done():
                return
            if now >= deadline:
                raise TimeoutError(f"{self.url}: {what} before the deadline")
            self._conn.select(max(0.0, min(deadline, self.get_timer(), now + 0.1) - now))

    # --- internals: input --------------------------------------------------------------------

    def _handle(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counters["frames_bad"] += 1
            if "signature" in str(getattr(msg, "reason", "")):
                self.counters["frames_bad_signature"] += 1
            return
        self.counters["messages_in"] += 1
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "HEARTBEAT":
            if self._is_autopilot(msg, src, comp):
                self._on_heartbeat(msg, src, now)
            return
        if src != self._target or comp != MAV_COMP_ID_AUTOPILOT1:
            self.counters["messages_other"] += 1
            return
        if kind == "GLOBAL_POSITION_INT":
            self._on_position(
                int(msg.lat),
                int(msg.lon),
                int(msg.relative_alt),
                int(msg.vx),
                int(msg.vy),
                int(msg.time_boot_ms),
                now,
            )
        elif kind in ("SYS_STATUS", "BATTERY_STATUS"):
            remaining = int(msg.battery_remaining)
            if remaining >= 0 and (kind == "SYS_STATUS" or int(msg.id) == 0):
                self._battery = float(remaining)
        elif kind == "COMMAND_ACK":
            if self._addressed_to_us(msg):
                self._on_ack("command", int(msg.command), int(msg.result), now)
        elif kind == "MISSION_ACK":
            if self._addressed_to_us(msg):
                self._on_ack("mission", 0, int(msg.type), now)
        elif kind == "STATUSTEXT":
            log.info("autopilot %s: %s", src, msg.text)

    def _is_autopilot(self, msg: Any, src: int, comp: int) -> bool:
        if comp != MAV_COMP_ID_AUTOPILOT1 or int(msg.autopilot) == M.MAV_AUTOPILOT_INVALID:
            return False
        if self._target is not None:
            return src == self._target
        return self.sysid_target is None or src == self.sysid_target

    def _addressed_to_us(self, msg: Any) -> bool:
        # MAVLink 1 senders leave the (extension) target fields at 0.
        system = int(getattr(msg, "target_system", 0))
        component = int(getattr(msg, "target_component", 0))
        return system in (0, self.source_system) and component in (0, self.source_component)

    def _on_heartbeat(self, msg: Any, src: int, now: float) -> None:
        self.counters["heartbeats"] += 1
        first = self._target is None
        if first:
            self._target = src
            log.info("autopilot found: system %d (autopilot type %d)", src, int(msg.autopilot))
        was_connected = self._connected
        self._connected = True
        self._last_heartbeat = now
        self._custom_mode = int(msg.custom_mode)
        self._base_mode = int(msg.base_mode)
        if not first and not was_connected:
            self.counters["reconnects"] += 1
            log.warning("link to system %d is back", src)
            self._request_streams(now)
            if self._want_guided and self.reassert_guided:
                if self._custom_mode != PLANE_MODE_GUIDED:
                    self._set_guided(now, then_resend=True)
                elif self._last_guided is not None:
                    self._send_guided(self._last_guided, now)

    def _on_ack(
        self, ack: Literal["command", "mission"], command: int, result: int, now: float
    ) -> None:
        match = [
            slot
            for slot, q in self._pending.items()
            if q.ack == ack and (ack == "mission" or q.command == command)
        ]
        if not match:
            self.counters["acks_unmatched"] += 1
            return
        slot = match[0]
        p = self._pending[slot]
        if ack == "command" and result == _IN_PROGRESS:
            p.deadline = now + RETRY_PERIOD_S
            return
        if ack == "command" and result == _TEMPORARILY_REJECTED and p.attempts <= MAX_RETRIES:
            p.deadline = now + RETRY_PERIOD_S  # sent again by the timer
            return
        del self._pending[slot]
        prefix = "commands" if p.agent else "internal"
        if result == 0:  # MAV_RESULT_ACCEPTED == MAV_MISSION_ACCEPTED == 0
            self.counters[f"{prefix}_acked"] += 1
        else:
            self.counters[f"{prefix}_failed"] += 1
            if p.agent:
                self.counters["commands_rejected"] += 1
            log.log(
                logging.WARNING if p.agent else logging.DEBUG,
                "%s refused by the autopilot: result %d",
                p.label,
                result,
            )
        if p.on_done is not None:
            p.on_done(result, now)

    # --- internals: timers -------------------------------------------------------------------

    def _timers(self, now: float) -> None:
        if now >= self._next_heartbeat:
            self._transmit(
                self._conn.mav.heartbeat_encode(
                    M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE
                )
            )
            self.counters["heartbeats_sent"] += 1
            nxt = self._next_heartbeat + HEARTBEAT_PERIOD_S
            self._next_heartbeat = nxt if nxt > now else now + HEARTBEAT_PERIOD_S
        if (
            self._connected
            and self._last_heartbeat is not None
            and now - self._last_heartbeat > self.link_timeout_s
        ):
            self._connected = False
            self.counters["link_lost"] += 1
            log.warning(
                "link to system %s lost: no heartbeat for %.1f s",
                self._target,
                now - self._last_heartbeat,
            )
        if self._connected:
            self._stream_watchdog(now)
        for slot, p in list(self._pending.items()):
            if now < p.deadline:
                continue
            if p.attempts <= MAX_RETRIES:
                self.counters["commands_retried" if p.agent else "internal_retried"] += 1
                self._attempt(p, now)
                continue
            del self._pending[slot]
            self.counters["commands_failed" if p.agent else "internal_failed"] += 1
            if p.agent:
                self.counters["commands_timed_out"] += 1
            log.log(
                logging.WARNING if p.agent else logging.INFO,
                "%s unanswered after %d attempts",
                p.label,
                p.attempts,
            )
            if p.on_done is not None:
                p.on_done(_NO_ANSWER, now)

    def _stream_watchdog(self, now: float) -> None:
        """Streams silent while the heartbeat is heard (an autopilot reboot): ask again."""
        if self._streams_requested_at == -math.inf or self._stream_queue:
            return  # connect() has not asked yet, or a request is under way
        if "interval" in self._pending:
            return
        heard = self._last_position_at if self._last_position_at is not None else -math.inf
        if now - max(heard, self._streams_requested_at) > self.link_timeout_s:
            self.counters["stream_rerequests"] += 1
            log.info("no GLOBAL_POSITION_INT for %.1f s: requesting streams again", now - heard)
            self._request_streams(now)

    # --- internals: commands -----------------------------------------------------------------

    def _submit(self, slot: Slot, p: _Pending, now: float) -> None:
        old = self._pending.pop(slot, None)
        if old is not None and old.agent:
            self.counters["commands_superseded"] += 1
        self._pending[slot] = p
        self.counters["commands_sent" if p.agent else "internal_sent"] += 1
        self._attempt(p, now)

    def _attempt(self, p: _Pending, now: float) -> None:
        self._transmit(p.build(p.attempts))
        p.attempts += 1
        p.deadline = now + RETRY_PERIOD_S

    def _command_long(self, command: int, attempt: int, *params: float) -> Any:
        assert self._target is not None
        p = [*params, *([0.0] * (7 - len(params)))]
        return self._conn.mav.command_long_encode(
            self._target, MAV_COMP_ID_AUTOPILOT1, command, min(attempt, 255), *p
        )

    def _refuse_unless_accepted(self, what: str) -> Done:
        def done(result: int, now: float) -> None:
            if result != _ACCEPTED:
                reason = "no answer" if result == _NO_ANSWER else f"MAV_RESULT {result}"
                self._refusal = f"autopilot refused {what}: {reason}"

        return done

    def _set_guided(self, now: float, *, then_resend: bool = False) -> None:
        refuse = self._refuse_unless_accepted("GUIDED")

        def done(result: int, t: float) -> None:
            if result == _ACCEPTED:
                if then_resend and self._last_guided is not None:
                    self._send_guided(self._last_guided, t)
            elif not then_resend:
                refuse(result, t)
            else:
                log.warning("GUIDED not re-asserted after the link came back: %d", result)

        self._submit(
            "mode",
            _Pending(
                "DO_SET_MODE GUIDED",
                "command",
                int(M.MAV_CMD_DO_SET_MODE),
                lambda k: self._command_long(
                    M.MAV_CMD_DO_SET_MODE,
                    k,
                    float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                    float(PLANE_MODE_GUIDED),
                ),
                agent=False,
                on_done=done,
            ),
            now,
        )

    def _request_streams(self, now: float) -> None:
        self._streams_requested_at = now
        self.counters["stream_requests"] += 1
        if self._use_data_stream:
            self._request_data_streams()
            return
        self._stream_queue = list(self.streams)
        self._next_interval(now)

    def _next_interval(self, now: float) -> None:
        if not self._stream_queue:
            return
        req = self._stream_queue.pop(0)

        def done(result: int, t: float) -> None:
            if result != _ACCEPTED and req.required and not self._use_data_stream:
                log.info(
                    "SET_MESSAGE_INTERVAL(%d) answered %d: falling back to REQUEST_DATA_STREAM",
                    req.msg_id,
                    result,
                )
                self._use_data_stream = True
                self.counters["stream_fallbacks"] += 1
                self._stream_queue.clear()
                self._request_data_streams()
                return
            self._next_interval(t)

        interval_us = -1.0 if req.hz == 0 else 1e6 / req.hz
        self._submit(
            "interval",
            _Pending(
                f"SET_MESSAGE_INTERVAL({req.msg_id})",
                "command",
                int(M.MAV_CMD_SET_MESSAGE_INTERVAL),
                lambda k: self._command_long(
                    M.MAV_CMD_SET_MESSAGE_INTERVAL, k, float(req.msg_id), interval_us
                ),
                agent=False,
                on_done=done,
            ),
            now,
        )

    def _request_data_streams(self) -> None:
        assert self._target is not None
        for req in self.streams:
            if req.stream_id is not None:
                self._transmit(
                    self._conn.mav.request_data_stream_encode(
                        self._target, MAV_COMP_ID_AUTOPILOT1, req.stream_id, round(req.hz), 1
                    )
                )

    def _send_guided(self, command: Command, now: float) -> None:
        if isinstance(command, GoTo):
            pending = self._goto(command)
        elif isinstance(command, Loiter):
            pending = self._loiter(command)
        else:  # pragma: no cover - Command is exactly GoTo | Loiter
            raise TypeError(f"not an autopilot command: {command!r}")
        self._submit("guided", pending, now)

    def _goto(self, c: GoTo) -> _Pending:
        """ArduPlane's guided "fly to": MISSION_ITEM_INT current=2, answered by MISSION_ACK."""
        assert self._target is not None
        target = self._target
        lat, lon = self.geo.to_global_e7(*c.aim)
        msg = self._conn.mav.mission_item_int_encode(
            target,
            MAV_COMP_ID_AUTOPILOT1,
            0,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            2,  # current = 2: a guided-mode target, not a mission item
            0,
            0.0,
            0.0,
            0.0,
            0.0,
            lat,
            lon,
            float(c.altitude_m),
            M.MAV_MISSION_TYPE_MISSION,
        )
        label = f"GoTo aim=({c.aim[0]:.0f}, {c.aim[1]:.0f}) alt={c.altitude_m:.0f}"
        return _Pending(label, "mission", 0, lambda k: msg, agent=True, on_done=None)

    def _loiter(self, c: Loiter) -> _Pending:
        """DO_REPOSITION: param3 the radius (> 0), param4 the direction (0 cw, 1 ccw)."""
        assert self._target is not None
        target = self._target
        lat, lon = self.geo.to_global_e7(*c.centre)
        msg = self._conn.mav.command_int_encode(
            target,
            MAV_COMP_ID_AUTOPILOT1,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_DO_REPOSITION,
            0,
            0,
            -1.0,  # ground speed: default
            float(MAV_DO_REPOSITION_FLAGS_CHANGE_MODE),
            abs(float(c.radius_m)),
            0.0 if c.clockwise else 1.0,
            lat,
            lon,
            float(c.altitude_m),
        )
        label = (
            f"Loiter centre=({c.centre[0]:.0f}, {c.centre[1]:.0f}) r={c.radius_m:.0f}"
            f" {'cw' if c.clockwise else 'ccw'}"
        )
        return _Pending(
            label, "command", int(M.MAV_CMD_DO_REPOSITION), lambda k: msg, agent=True, on_done=None
        )
