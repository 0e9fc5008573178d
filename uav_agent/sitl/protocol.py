"""The run-control protocol of a SITL run: the ground station's phase commands, the nodes'
acknowledgements and their monitor reports, over Zenoh.

These are not radio frames (those are mesh packets in envelopes, range-gated): they travel
outside the range gate, between each node and the ground station, like the wired back channel
of a test range. The phase commands and acknowledgements are binary (one per node and
phase); the monitor reports are JSON objects (version ``v`` = 2). Every message travels
sealed (:func:`seal`): its body, then the sender's id, the sender's message counter and a
16-byte HMAC-SHA256 tag under the run key over all of them. The layouts are in
``docs/sitl.md``. Keys, under the run's prefix ``P`` (default ``swarm``):

``P/sync/phase``
    the ground station's command of a phase every node takes part in (STEP, END).
``P/sync/phase/{id}``
    a phase only some nodes take part in (DATA, SERVE, DELIVER): sent to each of them.
``P/sync/ack/{id}``
    a node's acknowledgement of a phase: what it sent, its backlog, its data work.
``P/sync/oracle``
    only with ``mobility.connectivity: oracle``: every live UAV's next waypoint, published
    right before each STEP phase (the BS-CAP authors' global view; a
    simulation device, not something a real swarm has).
``P/monitor/{id}``
    a node's records (route events, waypoint decisions), and at the end its packet ledger,
    counters and control bytes; the ground station computes the metrics from these.

Decoding bad bytes raises :class:`SyncError` (a ``ValueError``) with one line naming the key
and field; the receiver counts and drops it. A seal that does not verify raises its subclass
:class:`SyncAuthError`, whose ``reason`` says why (``truncated``, ``bad_mac``).
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from uav_agent.core.agent import Role
from uav_agent.security.mac import TAG_SIZE, Mac

VERSION = 2
"""Of every run-control layout (1 had no seal; it is refused)."""
DEFAULT_PREFIX = "swarm"
GROUND_STATION = 0
"""The sender id in the seal of the ground station's messages (the BS's node id)."""


class SyncError(ValueError):
    """A run-control message that does not decode."""


class SyncAuthError(SyncError):
    """A seal that does not verify: ``reason`` is ``truncated`` or ``bad_mac``."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


_SEAL = struct.Struct(">HQ")
SEAL_SIZE = _SEAL.size + TAG_SIZE
"""Bytes a seal adds after the body: u16 sender, u64 counter, the 16-byte tag (26)."""
_U64_MAX = 2**64 - 1


def seal(body: bytes, sender: int, counter: int, mac: Mac) -> bytes:
    """``body``, then ``sender`` (u16) and ``counter`` (u64), then the tag over all three."""
    if not 0 <= sender <= 0xFFFF:
        raise SyncError(f"seal.sender: {sender} outside 0..65535")
    if not 0 <= counter <= _U64_MAX:
        raise SyncError(f"seal.counter: {counter} outside 0..2**64-1")
    head = body + _SEAL.pack(sender, counter)
    return head + mac.tag(head)


def unseal(data: bytes, mac: Mac) -> tuple[bytes, int, int]:
    """``(body, sender, counter)`` of a sealed message whose tag verifies under ``mac``;
    :class:`SyncAuthError` otherwise. The body is not decoded here."""
    if len(data) < SEAL_SIZE:
        raise SyncAuthError(
            "truncated", f"seal: {len(data)} bytes, shorter than the {SEAL_SIZE}-byte seal"
        )
    head, tag = data[:-TAG_SIZE], data[-TAG_SIZE:]
    if not mac.verify(tag, head):
        raise SyncAuthError("bad_mac", "seal.tag: does not verify under the run key")
    sender, counter = _SEAL.unpack_from(head, len(head) - _SEAL.size)
    return head[: -_SEAL.size], int(sender), int(counter)


class PhaseKind(StrEnum):
    """What a phase asks of every node (all of them drain their mesh first)."""

    DATA = "data"
    """A MAC frame begins at ``t``: generate due CBR packets, drop expired ones, report the
    backlog (the channel emulator computes the frame's TDMA shares from it)."""
    SERVE = "serve"
    """Send this frame's share of the backlog (``shares``), EDF, to the next hops."""
    STEP = "step"
    """The autopilots have stepped to ``t``: read telemetry, look with the sensor, run
    timers, send what is due."""
    DELIVER = "deliver"
    """Another round at the same ``t``: answer what the last round delivered."""
    END = "end"
    """The run is over: send the final report and exit."""


def phase_key(prefix: str, node_id: int | None = None) -> str:
    base = f"{prefix}/sync/phase"
    return base if node_id is None else f"{base}/{node_id}"


def ack_key(prefix: str, node_id: int | str) -> str:
    return f"{prefix}/sync/ack/{node_id}"


def oracle_key(prefix: str) -> str:
    return f"{prefix}/sync/oracle"


def monitor_key(prefix: str, node_id: int | str) -> str:
    return f"{prefix}/monitor/{node_id}"


def _load(data: bytes, what: str) -> dict[str, Any]:
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise SyncError(f"{what}: not JSON ({err.msg if hasattr(err, 'msg') else err})") from None
    if not isinstance(obj, dict):
        raise SyncError(f"{what}: expected a JSON object")
    if obj.get("v") != VERSION:
        raise SyncError(f"{what}.v: expected version {VERSION}, got {obj.get('v')!r}")
    return obj


def _int(obj: dict[str, Any], name: str, what: str) -> int:
    value = obj.get(name)
    if not isinstance(value, int) or isinstance(value, bool):
        raise SyncError(f"{what}.{name}: expected an integer, got {value!r}")
    return value


_KINDS = tuple(PhaseKind)
_PHASE_HEAD = struct.Struct(">2sBBIdHHH")
_SHARE = struct.Struct(">Hf")
_MARK = struct.Struct(">HI")
_NODE = struct.Struct(">H")
PHASE_MAGIC = b"SP"
ALL_NODES = 0xFFFF
"""``n_nodes`` on the wire when every node takes part."""


@dataclass(frozen=True, slots=True)
class Phase:
    """One phase of the run clock. ``seq`` counts phases from 1; ``t`` is the run time.

    Every node decodes every phase it takes part in, so this one message is binary
    (big-endian; ``docs/sitl.md`` has the table and a pinned vector)::

        off size field      encoding
          0    2 magic      "SP"
          2    1 version    2
          3    1 kind       0 data, 1 serve, 2 step, 3 deliver, 4 end
          4    4 seq        u32
          8    8 t          f64, seconds
         16    2 n_shares   u16, then n_shares x (u16 node, f32 slots)
         18    2 n_marks    u16, then n_marks x (u16 node, u32 frames)
         20    2 n_nodes    u16 (0xFFFF: every node), then n_nodes x u16 node
    """

    seq: int
    t: float
    kind: PhaseKind
    shares: dict[int, float] = field(default_factory=dict)
    """Data slots per node for this MAC frame (SERVE only); a node not named gets none."""
    marks: dict[int, int] = field(default_factory=dict)
    """Watermarks: node id -> how many frames it had sent when the phases before this one
    ended (every node of the run). A receiver takes in a frame of a named sender only once
    its envelope seq is below the sender's mark, so a frame is heard in the phase after it
    was sent however fast its sender was."""
    nodes: tuple[int, ...] | None = None
    """The nodes that take part (None: every node). A MAC phase concerns only the nodes
    with data work, a DELIVER round only the nodes that can have heard the last one; the
    others are not sent it."""

    def takes_part(self, node_id: int) -> bool:
        return self.nodes is None or node_id in self.nodes

    def encode(self) -> bytes:
        nodes = self.nodes
        parts = [
            _PHASE_HEAD.pack(
                PHASE_MAGIC,
                VERSION,
                _KINDS.index(self.kind),
                self.seq,
                self.t,
                len(self.shares),
                len(self.marks),
                ALL_NODES if nodes is None else len(nodes),
            )
        ]
        parts += [_SHARE.pack(k, v) for k, v in sorted(self.shares.items())]
        parts += [_MARK.pack(k, v) for k, v in sorted(self.marks.items())]
        if nodes is not None:
            parts += [_NODE.pack(k) for k in nodes]
        return b"".join(parts)

    @classmethod
    def decode(cls, data: bytes) -> Phase:
        what = "Phase"
        if len(data) < _PHASE_HEAD.size:
            raise SyncError(f"{what}: {len(data)} bytes, shorter than the 22-byte header")
        magic, version, kind, seq, t, n_shares, n_marks, n_nodes = _PHASE_HEAD.unpack_from(data)
        if magic != PHASE_MAGIC:
            raise SyncError(f"{what}.magic: expected {PHASE_MAGIC!r}, got {magic!r}")
        if version != VERSION:
            raise SyncError(f"{what}.version: expected {VERSION}, got {version}")
        if kind >= len(_KINDS):
            raise SyncError(f"{what}.kind: unknown phase {kind}")
        if not math.isfinite(t):
            raise SyncError(f"{what}.t: expected a finite number, got {t}")
        listed = 0 if n_nodes == ALL_NODES else n_nodes
        size = _PHASE_HEAD.size + n_shares * _SHARE.size + n_marks * _MARK.size + listed * 2
        if len(data) != size:
            raise SyncError(f"{what}: {len(data)} bytes, the counts say {size}")
        off = _PHASE_HEAD.size
        end = off + n_shares * _SHARE.size
        shares = {k: float(v) for k, v in _SHARE.iter_unpack(data[off:end])}
        if any(not (math.isfinite(v) and v >= 0) for v in shares.values()):
            raise SyncError(f"{what}.shares: slots must be finite and >= 0")
        off, end = end, end + n_marks * _MARK.size
        marks = dict(_MARK.iter_unpack(data[off:end]))
        nodes = None
        if n_nodes != ALL_NODES:
            nodes = tuple(k for (k,) in _NODE.iter_unpack(data[end:]))
        return cls(seq, t, _KINDS[kind], shares, marks, nodes)


@dataclass(frozen=True, slots=True)
class Ack:
    """A node's answer to phase ``seq``: sent after everything it sent in that phase.

    Binary, big-endian (the ground station decodes one per node and phase)::

        off size field      encoding
          0    2 magic      "SA"
          2    1 version    2
          3    1 flags      1 busy, 2 route, 4 control_broadcast,
                            bits 3-4 role: 0 search, 1 target, 2 relay, 3 home
          4    2 node       u16
          6    4 seq        u32 (0: connected and ready)
         10    2 control    u16, non-Hello control frames sent (capped)
         12    4 backlog    u32, packets queued
         16    4 generated  u32, packets its source generated so far
         20    4 sent       u32, frames sent on the mesh so far
         24    2 n_to       u16, then n_to x u16: next hops of its bursts
         26    2 n_cto      u16, then n_cto x u16: destinations of its control unicasts
         ..   16 waypoint   only with flags bit 5: f64 east, f64 north, metres (its next
                            waypoint, for the oracle's global view)
         ..    . demand     only with flags bit 6 (a DATA phase's answer with a backlog):
                            u16 n_due, then n_due x (u32 class, u32 packets), its backlog
                            by deadline class (ascending, summing to backlog); u16 n_data,
                            then n_data x u16, the next hops of its queued data
    """

    node_id: int
    seq: int
    control: int = 0
    """Control frames other than Hellos sent in this phase (answers need another round)."""
    backlog: int = 0
    """Packets queued in its radio after the phase."""
    busy: bool = False
    """It has data work: a CBR source, or a backlog."""
    bursts_to: tuple[int, ...] = ()
    """Next hops it sent data bursts to in this phase."""
    generated: int = 0
    """Data packets its source generated so far (for the live PDR line)."""
    route: bool = False
    """Its flow has a route up."""
    sent: int = 0
    """Frames it has sent on the mesh so far (its next envelope seq): the next watermark."""
    control_to: tuple[int, ...] = ()
    """Destinations of the unicast control frames it sent in this phase."""
    control_broadcast: bool = False
    """It broadcast a control frame other than a Hello in this phase."""
    role: Role = Role.SEARCH
    """The UAV's role after the phase (the BS answers search): only searching UAVs scan, so
    the ground station's coverage metrics need it."""
    waypoint: tuple[float, float] | None = None
    """Its next waypoint after the phase, sent only when the run uses the oracle
    connectivity rule (the ground station builds the global view from them)."""
    due: tuple[tuple[int, int], ...] | None = None
    """Its backlog by deadline class (``RadioLayer.due_split``), with ``data_to``: sent in a
    DATA phase's answer when it has a backlog (the frame's shares go earliest deadline
    first, and its next hops are listeners the schedule keeps free of collisions)."""
    data_to: tuple[int, ...] = ()
    """The next hops of its queued data (with ``due``)."""

    def encode(self) -> bytes:
        flags = (
            (self.busy and _BUSY)
            | (self.route and _ROUTE)
            | (self.control_broadcast and _CBCAST)
            | _ROLES.index(self.role) << _ROLE_SHIFT
            | (self.waypoint is not None and _WAYPOINT)
            | (self.due is not None and _DEMAND)
        )
        head = _ACK_HEAD.pack(
            ACK_MAGIC,
            VERSION,
            flags,
            self.node_id,
            self.seq,
            min(self.control, 0xFFFF),
            self.backlog,
            self.generated,
            self.sent,
            len(self.bursts_to),
            len(self.control_to),
        )
        ids = self.bursts_to + self.control_to
        tail = b"" if self.waypoint is None else _POINT.pack(*self.waypoint)
        if self.due is not None:
            tail += _COUNT.pack(len(self.due)) + b"".join(_DUE.pack(c, n) for c, n in self.due)
            tail += _COUNT.pack(len(self.data_to))
            tail += struct.pack(f">{len(self.data_to)}H", *self.data_to)
        return head + struct.pack(f">{len(ids)}H", *ids) + tail

    @classmethod
    def decode(cls, data: bytes) -> Ack:
        what = "Ack"
        if len(data) < _ACK_HEAD.size:
            raise SyncError(f"{what}: {len(data)} bytes, shorter than the 28-byte header")
        magic, version, flags, node, seq, control, backlog, gen, sent, n_to, n_cto = (
            _ACK_HEAD.unpack_from(data)
        )
        if magic != ACK_MAGIC:
            raise SyncError(f"{what}.magic: expected {ACK_MAGIC!r}, got {magic!r}")
        if version != VERSION:
            raise SyncError(f"{what}.version: expected {VERSION}, got {version}")
        if flags & ~_ACK_FLAGS:
            raise SyncError(f"{what}.flags: reserved bits set (0x{flags:02x})")
        ids_end = _ACK_HEAD.size + 2 * (n_to + n_cto)
        size = ids_end + (_POINT.size if flags & _WAYPOINT else 0)
        due: tuple[tuple[int, int], ...] | None = None
        data_to: tuple[int, ...] = ()
        if flags & _DEMAND:
            due, data_to, size = _decode_demand(data, size, backlog)
        if len(data) != size:
            raise SyncError(f"{what}: {len(data)} bytes, the counts say {size}")
        ids = struct.unpack_from(f">{n_to + n_cto}H", data, _ACK_HEAD.size)
        waypoint = None
        if flags & _WAYPOINT:
            waypoint = _POINT.unpack_from(data, ids_end)
            if not all(math.isfinite(v) for v in waypoint):
                raise SyncError(f"{what}.waypoint: expected finite numbers, got {waypoint}")
        return cls(
            node,
            seq,
            control,
            backlog,
            bool(flags & _BUSY),
            tuple(ids[:n_to]),
            gen,
            bool(flags & _ROUTE),
            sent,
            tuple(ids[n_to:]),
            bool(flags & _CBCAST),
            _ROLES[(flags >> _ROLE_SHIFT) & 3],
            waypoint,
            due,
            data_to,
        )


def _decode_demand(
    data: bytes, off: int, backlog: int
) -> tuple[tuple[tuple[int, int], ...], tuple[int, ...], int]:
    """An Ack's demand fields from ``off``: the classes, the next hops and the end offset."""
    what = "Ack.due"
    if len(data) < off + _COUNT.size:
        raise SyncError(f"{what}: {len(data)} bytes, ends before its count at {off}")
    (n_due,) = _COUNT.unpack_from(data, off)
    off += _COUNT.size
    if len(data) < off + n_due * _DUE.size + _COUNT.size:
        raise SyncError(f"{what}: {len(data)} bytes, too short for {n_due} classes")
    due = tuple(_DUE.unpack_from(data, off + i * _DUE.size) for i in range(n_due))
    off += n_due * _DUE.size
    classes = [c for c, _ in due]
    if any(n < 1 for _, n in due) or classes != sorted(set(classes)):
        raise SyncError(f"{what}: classes must ascend with >= 1 packet each, got {due}")
    packets = sum(n for _, n in due)
    if packets != backlog:
        raise SyncError(f"{what}: {packets} packets, the backlog says {backlog}")
    (n_data,) = _COUNT.unpack_from(data, off)
    off += _COUNT.size
    if len(data) < off + 2 * n_data:
        raise SyncError(f"Ack.data_to: {len(data)} bytes, too short for {n_data} next hops")
    data_to = struct.unpack_from(f">{n_data}H", data, off)
    return due, tuple(data_to), off + 2 * n_data


_ACK_HEAD = struct.Struct(">2sBBHIHIIIHH")
ACK_MAGIC = b"SA"
_BUSY, _ROUTE, _CBCAST = 1, 2, 4
_ROLE_SHIFT = 3
_WAYPOINT = 32
_DEMAND = 64
_ACK_FLAGS = _BUSY | _ROUTE | _CBCAST | 3 << _ROLE_SHIFT | _WAYPOINT | _DEMAND
_POINT = struct.Struct(">dd")
_COUNT = struct.Struct(">H")
_DUE = struct.Struct(">II")
_ROLES: tuple[Role, ...] = (Role.SEARCH, Role.TARGET, Role.RELAY, Role.HOME)
"""Role codes of the Ack's flags bits 3-4 (a sender from before the role field sends 0)."""


@dataclass(frozen=True, slots=True)
class Report:
    """A node's monitor report: records since the last report; ``final`` at the end."""

    node_id: int
    records: list[tuple[float, int, str, dict[str, Any]]] = field(default_factory=list)
    final: dict[str, Any] | None = None
    """``{"ledger": PacketLedger.to_dict(), "counters": {...}, "control_bytes": {...}}``."""

    def encode(self) -> bytes:
        obj: dict[str, Any] = {"v": VERSION, "id": self.node_id}
        if self.records:
            obj["records"] = [list(r) for r in self.records]
        if self.final is not None:
            obj["final"] = self.final
        return json.dumps(obj, separators=(",", ":"), default=_plain).encode()

    @classmethod
    def decode(cls, data: bytes) -> Report:
        what = "Report"
        obj = _load(data, what)
        raw = obj.get("records", [])
        if not isinstance(raw, list):
            raise SyncError(f"{what}.records: expected a list")
        records: list[tuple[float, int, str, dict[str, Any]]] = []
        for i, r in enumerate(raw):
            ok = (
                isinstance(r, list)
                and len(r) == 4
                and isinstance(r[0], int | float)
                and isinstance(r[1], int)
                and isinstance(r[2], str)
                and isinstance(r[3], dict)
            )
            if not ok:
                raise SyncError(f"{what}.records[{i}]: expected [t, node, kind, details]")
            records.append((float(r[0]), r[1], r[2], r[3]))
        final = obj.get("final")
        if final is not None and not isinstance(final, dict):
            raise SyncError(f"{what}.final: expected an object")
        return cls(_int(obj, "id", what), records, final)


def _plain(value: object) -> object:
    """JSON for the odd non-JSON value in a record's details (tuples are lists already)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


_ORACLE_HEAD = struct.Struct(">2sBBIH")
_ORACLE_ENTRY = struct.Struct(">Hdd")
ORACLE_MAGIC = b"SO"


@dataclass(frozen=True, slots=True)
class OracleFrame:
    """The global view of the oracle connectivity rule for the STEP phase ``seq``: every
    live UAV's next waypoint, from its latest Ack (a UAV with none yet is left out). A
    simulation device (``docs/sitl.md``), published on ``P/sync/oracle``.

    Binary, big-endian::

        off size field      encoding
          0    2 magic      "SO"
          2    1 version    2
          3    1 reserved   0
          4    4 seq        u32, the STEP phase it is for
          8    2 n          u16, then n x 18 bytes, by node id:
                            u16 node, f64 waypoint east, f64 north (metres)
    """

    seq: int
    waypoints: dict[int, tuple[float, float]]

    def encode(self) -> bytes:
        parts = [_ORACLE_HEAD.pack(ORACLE_MAGIC, VERSION, 0, self.seq, len(self.waypoints))]
        parts += [_ORACLE_ENTRY.pack(k, e, n) for k, (e, n) in sorted(self.waypoints.items())]
        return b"".join(parts)

    @classmethod
    def decode(cls, data: bytes) -> OracleFrame:
        what = "OracleFrame"
        if len(data) < _ORACLE_HEAD.size:
            raise SyncError(f"{what}: {len(data)} bytes, shorter than the 10-byte header")
        magic, version, reserved, seq, n = _ORACLE_HEAD.unpack_from(data)
        if magic != ORACLE_MAGIC:
            raise SyncError(f"{what}.magic: expected {ORACLE_MAGIC!r}, got {magic!r}")
        if version != VERSION:
            raise SyncError(f"{what}.version: expected {VERSION}, got {version}")
        if reserved:
            raise SyncError(f"{what}.reserved: expected 0, got {reserved}")
        size = _ORACLE_HEAD.size + n * _ORACLE_ENTRY.size
        if len(data) != size:
            raise SyncError(f"{what}: {len(data)} bytes, the count says {size}")
        waypoints: dict[int, tuple[float, float]] = {}
        for node, e, north in _ORACLE_ENTRY.iter_unpack(data[_ORACLE_HEAD.size :]):
            if node in waypoints:
                raise SyncError(f"{what}.node: {node} listed twice")
            if not (math.isfinite(e) and math.isfinite(north)):
                raise SyncError(f"{what}.waypoint: node {node}: expected finite numbers")
            waypoints[node] = (e, north)
        return cls(seq, waypoints)
