"""The telemetry monitor of a SITL run: one UDP socket hearing every vehicle's MAVLink stream.

fw-sim started with ``--gcs HOST:PORT`` pushes each vehicle's heartbeat and telemetry to that
address without being asked, as ArduPilot does to a ``--out`` address. The monitor binds that
address and, per vehicle,

- writes the raw traffic to ``uav{sysid:03d}.tlog`` in the tlog format MAVProxy and Mission
  Planner write and pymavlink reads (each record: 8-byte big-endian microseconds since the Unix
  epoch, then one complete MAVLink frame), so a run can be replayed or plotted with the usual
  tools afterwards;
- keeps the latest ground truth (position, velocity, altitude, battery, when last heard) in SI
  units and the run's local east/north frame, which is what the metrics of a SITL run are
  computed from: the vehicles' own reports, not anything the agents claim;
- learns the UDP address each vehicle sends from, so that it can talk back (PARAM_SET for
  failure injection, stream rate requests) without being told the vehicles' ports.

It never trusts the network: bytes that do not parse as MAVLink, frames with a bad CRC, frames
of message ids the dialect does not know (their CRC cannot be checked) and truncated frames are
counted and dropped; frames from system ids that are not the run's vehicles are counted and
logged once per id. Each UDP datagram is parsed on its own (MAVLink over UDP never splits a
frame across datagrams), so one bad datagram cannot corrupt the parse of the next.

The monitor is not thread-safe: one thread polls it and sends through it.
"""

from __future__ import annotations

import collections
import logging
import math
import selectors
import socket
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.geo import GeoFrame

log = logging.getLogger(__name__)
M: Any = mavlink2

Address = tuple[str, int]

TARGET_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1: the component that owns parameters and streams
MAX_DATAGRAMS_PER_POLL = 20_000  # bounds one poll() under a flood, so the caller keeps control
RECV_BUFFER_BYTES = 4 << 20  # asked of the kernel (which may cap it): absorbs bursts between polls
TLOG_BUFFER_BYTES = 1 << 16
_STAMP = struct.Struct(">Q")
_MSG_SYS_STATUS = 1
_MSG_PARAM_VALUE = 22
_MSG_GLOBAL_POSITION_INT = 33
_MSG_BATTERY_STATUS = 147
_TRACKED = frozenset(
    {_MSG_SYS_STATUS, _MSG_PARAM_VALUE, _MSG_GLOBAL_POSITION_INT, _MSG_BATTERY_STATUS}
)


@dataclass(frozen=True, slots=True)
class VehicleTruth:
    """What one vehicle last reported about itself, in SI units and the run's local frame.

    Before the first GLOBAL_POSITION_INT the position, velocity and altitude are NaN.
    """

    sysid: int
    position: tuple[float, float]
    """east, north, m"""
    velocity: tuple[float, float]
    """east, north, m/s"""
    alt_m: float
    """above the frame origin, m"""
    battery_pct: float | None
    """remaining charge, percent (None: never reported)"""
    heard_s: float
    """the monitor's ``now`` when any valid frame of this vehicle last arrived"""
    fixes: int
    """GLOBAL_POSITION_INT messages received"""
    fix_s: float | None = None
    """the monitor's ``now`` when the latest GLOBAL_POSITION_INT arrived"""
    time_boot_s: float | None = None
    """that message's time_boot_ms in seconds: the vehicle's clock at the fix"""


class _Vehicle:
    """Mutable per-vehicle state; VehicleTruth is the frozen copy handed out."""

    __slots__ = (
        "addr",
        "alt",
        "battery",
        "east",
        "fix_s",
        "fixes",
        "heard",
        "north",
        "params",
        "sysid",
        "time_boot_s",
        "tlog",
        "ve",
        "vn",
    )

    def __init__(self, sysid: int, tlog: BinaryIO | None) -> None:
        self.sysid = sysid
        self.tlog = tlog
        self.addr: Address | None = None
        self.east = math.nan
        self.north = math.nan
        self.ve = math.nan
        self.vn = math.nan
        self.alt = math.nan
        self.battery: float | None = None
        self.heard: float | None = None
        self.fixes = 0
        self.fix_s: float | None = None
        self.time_boot_s: float | None = None
        self.params: dict[str, float] = {}


class _Outbox:
    """The file-like sink pymavlink's MAVLink object writes each packed frame to."""

    def __init__(self) -> None:
        self._frames: list[bytes] = []

    def write(self, data: bytes | bytearray) -> None:
        self._frames.append(bytes(data))

    def take(self) -> bytes:
        data = b"".join(self._frames)
        self._frames.clear()
        return data


def _new_parser() -> Any:
    parser = M.MAVLink(None)
    # Robust parsing turns bad bytes into BAD_DATA messages instead of exceptions.
    parser.robust_parsing = True
    return parser


class TelemetryMonitor:
    """Receives, logs and tracks the MAVLink streams of ``sysids``; can send them MAVLink.

    ``geo`` is the run's map frame: positions come out as east/north metres from its origin
    and altitudes above its ``origin_alt``. ``tlog_dir`` (created if missing) receives one
    tlog per vehicle, overwritten if present; None logs nothing. tlog timestamps are
    ``unix_time_at_start + now`` when given (a simulated run then has simulated-time logs),
    else the wall clock at each poll; either way they never go backwards.
    """

    def __init__(
        self,
        geo: GeoFrame,
        sysids: Sequence[int],
        *,
        tlog_dir: Path | None = None,
        bind: Address = ("127.0.0.1", 0),
        unix_time_at_start: float | None = None,
        source_system: int = 255,
        source_component: int = 190,
        signing_key: bytes | None = None,
    ) -> None:
        ids = [int(s) for s in sysids]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate system ids in {ids}")
        for s in ids:
            if not 1 <= s <= 255:
                raise ValueError(f"system id {s} is outside 1..255")
        if source_system in ids:
            raise ValueError(f"system id {source_system} is the monitor's own")
        self.geo = geo
        self.unix_time_at_start = unix_time_at_start
        self.counters: collections.Counter[str] = collections.Counter()
        self._vehicles: dict[int, _Vehicle] = {}
        self._unknown_logged: set[int] = set()
        self._parser = _new_parser()
        self._outbox = _Outbox()
        # MAVLink 2 from the first byte: a v20 dialect object never falls back to MAVLink 1.
        self._mav = M.MAVLink(self._outbox, srcSystem=source_system, srcComponent=source_component)
        if signing_key is not None:
            # What it sends (a PARAM_SET that kills a vehicle) must pass a signed vehicle's
            # check; what it hears is parsed whether signed or not.
            if len(signing_key) != 32:
                raise ValueError(f"signing key must be 32 bytes, got {len(signing_key)}")
            self._mav.signing.secret_key = signing_key
            self._mav.signing.sign_outgoing = True
            self._mav.signing.link_id = 0
        self._last_usec = 0
        self._closed = False
        host = bind[0]
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._selector = selectors.DefaultSelector()
        try:
            try:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
            except OSError as exc:  # not fatal: the default buffer only drops more in bursts
                log.debug("cannot enlarge the receive buffer: %s", exc)
            self._sock.bind(bind)
            self._sock.setblocking(False)
            self._selector.register(self._sock, selectors.EVENT_READ)
            if tlog_dir is not None:
                tlog_dir.mkdir(parents=True, exist_ok=True)
            for s in ids:
                tlog = (
                    None
                    if tlog_dir is None
                    else open(tlog_dir / f"uav{s:03d}.tlog", "wb", buffering=TLOG_BUFFER_BYTES)  # noqa: SIM115
                )
                self._vehicles[s] = _Vehicle(s, tlog)
        except BaseException:
            self.close()
            raise

    # --- lifecycle ------------------------------------------------------------------------------

    @property
    def address(self) -> Address:
        """The bound (host, port): what fw-sim's ``--gcs`` must be given, spelled the same."""
        name = self._sock.getsockname()
        return str(name[0]), int(name[1])

    @property
    def gcs_arg(self) -> str:
        """``udp:HOST:PORT`` for fw-sim's ``--gcs``.

        The vehicle keys its peers by address as written: a static peer spelled ``localhost``
        and the ``127.0.0.1`` this socket sends from are two peers to it, and once the monitor
        has sent anything every message would arrive twice.
        """
        host, port = self.address
        return f"udp:{host}:{port}"

    @property
    def sysids(self) -> tuple[int, ...]:
        return tuple(self._vehicles)

    @property
    def closed(self) -> bool:
        return self._closed

    def flush(self) -> None:
        """Push buffered tlog records to the files, for a reader that looks during the run."""
        for v in self._vehicles.values():
            if v.tlog is not None:
                v.tlog.flush()

    def close(self) -> None:
        """Flush and close the tlogs and the socket; calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            for v in self._vehicles.values():
                if v.tlog is not None:
                    try:
                        v.tlog.close()
                    except OSError:
                        log.exception("closing the tlog of vehicle %d failed", v.sysid)
                    v.tlog = None
        finally:
            self._selector.close()
            self._sock.close()

    def __enter__(self) -> TelemetryMonitor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError("the telemetry monitor is closed")

    # --- input ----------------------------------------------------------------------------------

    def wait(self, timeout_s: float) -> bool:
        """Block until a datagram is waiting or ``timeout_s`` (wall seconds) has passed."""
        self._check_open()
        return bool(self._selector.select(max(0.0, timeout_s)))

    def poll(self, now: float) -> int:
        """Read every datagram already waiting (never blocks); returns the valid frames read.

        ``now`` is the caller's clock (simulated seconds in a SITL run): it becomes ``heard_s``
        and, with ``unix_time_at_start``, the tlog timestamps.
        """
        self._check_open()
        stamp = self._stamp(now)
        recv = self._sock.recvfrom
        frames = 0
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. an ICMP error reported on some platforms
                self.counters["recv_errors"] += 1
                log.debug("recvfrom failed: %s", exc)
                continue
            frames += self._ingest(data, (str(addr[0]), int(addr[1])), now, stamp)
        return frames

    def receive_datagram(self, data: bytes, addr: Address, now: float) -> int:
        """Handle one datagram as if it had arrived from ``addr``; returns the valid frames.

        ``poll`` calls this for each datagram; it is public so that a driver that owns its
        own sockets, or a test, can feed the monitor directly.
        """
        self._check_open()
        return self._ingest(data, addr, now, self._stamp(now))

    def _stamp(self, now: float) -> bytes:
        t = time.time() if self.unix_time_at_start is None else self.unix_time_at_start + now
        # The two low bits carry the link id in MAVProxy's tlogs; link 0 here.
        usec = max(int(t * 1e6) & ~3, self._last_usec)
        self._last_usec = usec
        return _STAMP.pack(usec)

    def _ingest(self, data: bytes, addr: Address, now: float, stamp: bytes) -> int:
        self.counters["datagrams"] += 1
        parser = self._parser
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink may still raise on pathological input
            log.debug("parser error on a datagram from %s", addr, exc_info=True)
            self.counters["bad_frames"] += 1
            self._parser = _new_parser()
            return 0
        if parser.buf_len() > 0:
            # A frame cut short: its rest will never come, and must not swallow the next
            # datagram's bytes.
            self.counters["bad_frames"] += 1
            self._parser = _new_parser()
        good = 0
        vehicles = self._vehicles
        for msg in msgs:
            mid = msg.get_msgId()
            if mid < 0:  # BAD_DATA (-1) or a message id the dialect lacks (-2)
                self.counters["bad_frames" if mid == -1 else "unknown_messages"] += 1
                continue
            good += 1
            sysid = msg.get_srcSystem()
            v = vehicles.get(sysid)
            if v is None:
                self._unknown(sysid, addr)
                continue
            if v.addr != addr:
                if v.addr is not None:
                    log.info("vehicle %d now sends from %s (was %s)", sysid, addr, v.addr)
                v.addr = addr
            v.heard = now
            if v.tlog is not None:
                v.tlog.write(stamp)
                v.tlog.write(msg.get_msgbuf())
            if mid in _TRACKED:
                try:
                    self._update(v, mid, msg, now)
                except Exception:  # a value we did not foresee must not stop the monitor
                    log.exception("cannot use %s from vehicle %d", msg.get_type(), sysid)
                    self.counters["handler_errors"] += 1
        self.counters["frames"] += good
        return good

    def _unknown(self, sysid: int, addr: Address) -> None:
        self.counters["unknown_sysid"] += 1
        if sysid not in self._unknown_logged:
            self._unknown_logged.add(sysid)
            log.warning(
                "MAVLink from system id %d at %s, which is not a vehicle of this run: ignored",
                sysid,
                addr,
            )

    def _update(self, v: _Vehicle, mid: int, msg: Any, now: float) -> None:
        if mid == _MSG_GLOBAL_POSITION_INT:
            if msg.lat == 0 and msg.lon == 0:  # ArduPilot's "no position yet"
                self.counters["no_position"] += 1
                return
            v.east, v.north = self.geo.to_local_e7(msg.lat, msg.lon)
            v.alt = msg.alt * 1e-3 - self.geo.origin_alt
            v.ve = msg.vy * 1e-2  # MAVLink vx is north, vy east (NED)
            v.vn = msg.vx * 1e-2
            v.fixes += 1
            v.fix_s = now
            v.time_boot_s = msg.time_boot_ms * 1e-3
        elif mid == _MSG_SYS_STATUS:
            if msg.battery_remaining >= 0:
                v.battery = float(msg.battery_remaining)
        elif mid == _MSG_BATTERY_STATUS:
            # SYS_STATUS reports the primary battery; BATTERY_STATUS id 0 is the same one.
            if msg.id == 0 and msg.battery_remaining >= 0:
                v.battery = float(msg.battery_remaining)
        elif mid == _MSG_PARAM_VALUE:
            raw = msg.param_id
            name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
            v.params[name.rstrip("\x00")] = float(msg.param_value)

    # --- state ----------------------------------------------------------------------------------

    def truth(self, sysid: int) -> VehicleTruth | None:
        """The latest state of ``sysid``; None if it was never heard (or is not monitored)."""
        v = self._vehicles.get(sysid)
        if v is None or v.heard is None:
            return None
        return VehicleTruth(
            sysid=sysid,
            position=(v.east, v.north),
            velocity=(v.ve, v.vn),
            alt_m=v.alt,
            battery_pct=v.battery,
            heard_s=v.heard,
            fixes=v.fixes,
            fix_s=v.fix_s,
            time_boot_s=v.time_boot_s,
        )

    def positions(self, sysids: Sequence[int]) -> npt.NDArray[np.float64]:
        """(n, 2) east/north of ``sysids`` in that order; NaN rows for vehicles with no fix."""
        out = np.full((len(sysids), 2), np.nan)
        for row, s in enumerate(sysids):
            v = self._vehicles.get(s)
            if v is not None and v.fixes:
                out[row, 0] = v.east
                out[row, 1] = v.north
        return out

    def vehicle_address(self, sysid: int) -> Address | None:
        """Where ``sysid``'s datagrams last came from: where messages to it are sent."""
        v = self._vehicles.get(sysid)
        return None if v is None else v.addr

    def param_value(self, sysid: int, name: str) -> float | None:
        """The latest PARAM_VALUE ``sysid`` reported for ``name`` (a set is answered so)."""
        v = self._vehicles.get(sysid)
        return None if v is None else v.params.get(name)

    # --- output ---------------------------------------------------------------------------------

    def set_param(
        self, sysid: int, name: str, value: float, *, param_type: int = M.MAV_PARAM_TYPE_REAL32
    ) -> bool:
        """Send PARAM_SET; False if ``sysid`` was not heard yet (no address) or sending failed.

        The vehicle answers with PARAM_VALUE (see ``param_value``). fw_sim honours, among
        others, ``SIM_FAIL_TIME``: the simulated time at which the vehicle dies (a time already
        past kills it at its next step), after which it sends nothing at all.
        """
        try:
            param_id = name.encode("ascii")
        except UnicodeEncodeError:
            raise ValueError(f"parameter name {name!r} is not ASCII") from None
        if not 1 <= len(param_id) <= 16:
            raise ValueError(f"parameter name {name!r} must have 1 to 16 characters")
        msg = self._mav.param_set_encode(
            sysid, TARGET_COMPONENT, param_id, float(value), int(param_type)
        )
        return self._send(sysid, msg, "params_set")

    def request_streams(
        self, sysid: int, rate_hz: float, *, message_ids: Sequence[int] | None = None
    ) -> bool:
        """Ask ``sysid`` to stream at ``rate_hz`` (0 stops); False if it cannot be reached.

        Without ``message_ids``: one REQUEST_DATA_STREAM for MAV_DATA_STREAM_ALL, which sets
        every streamed message (not the 1 Hz heartbeat) to the rate; the field is whole Hz.
        With ``message_ids``: one MAV_CMD_SET_MESSAGE_INTERVAL per id, any rate. fw_sim and
        ArduPilot honour both; each command is answered with a COMMAND_ACK.
        """
        if not (math.isfinite(rate_hz) and rate_hz >= 0):
            raise ValueError(f"rate must be a finite number >= 0, got {rate_hz}")
        if message_ids is None:
            if rate_hz != round(rate_hz) or rate_hz > 0xFFFF:
                raise ValueError(
                    f"REQUEST_DATA_STREAM takes whole Hz up to 65535, got {rate_hz}; "
                    "pass message_ids for other rates"
                )
            hz = round(rate_hz)
            msg = self._mav.request_data_stream_encode(
                sysid, TARGET_COMPONENT, M.MAV_DATA_STREAM_ALL, hz, 1 if hz > 0 else 0
            )
            return self._send(sysid, msg, "stream_requests")
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
        ok = True
        for mid in message_ids:
            msg = self._mav.command_long_encode(
                sysid,
                TARGET_COMPONENT,
                M.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                float(mid),
                interval_us,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            )
            ok = self._send(sysid, msg, "stream_requests") and ok
        return ok

    def _send(self, sysid: int, msg: Any, counter: str) -> bool:
        self._check_open()
        v = self._vehicles.get(sysid)
        if v is None or v.addr is None:
            self.counters["send_no_address"] += 1
            return False
        self._mav.send(msg)
        data = self._outbox.take()
        try:
            self._sock.sendto(data, v.addr)
        except OSError as exc:
            self.counters["send_errors"] += 1
            log.warning(
                "sending %s to vehicle %d at %s failed: %s", msg.get_type(), sysid, v.addr, exc
            )
            return False
        self.counters[counter] += 1
        return True
