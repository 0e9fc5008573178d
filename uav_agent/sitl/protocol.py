"""The run-control protocol of a SITL run: the ground station's phase commands, the nodes'
acknowledgements and their monitor reports, over Zenoh.

These are not radio frames (those are mesh packets in envelopes, range-gated): they travel
outside the range gate, between each node and the ground station, like the wired back channel
of a test range. They are JSON objects (version ``v`` = 1), small and few per phase; the
schema is in ``docs/sitl.md``. Keys, under the run's prefix ``P`` (default ``swarm``):

``P/sync/phase``
    the ground station's command: one phase of the run clock (every agent subscribes).
``P/sync/ack/{id}``
    a node's acknowledgement of a phase: what it sent, its backlog, its data work.
``P/monitor/{id}``
    a node's records (route events, waypoint decisions), and at the end its packet ledger,
    counters and control bytes; the ground station computes the metrics from these.

Decoding bad bytes raises :class:`SyncError` (a ``ValueError``) with one line naming the key
and field; the receiver counts and drops it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

VERSION = 1
DEFAULT_PREFIX = "swarm"


class SyncError(ValueError):
    """A run-control message that does not decode."""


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


def phase_key(prefix: str) -> str:
    return f"{prefix}/sync/phase"


def ack_key(prefix: str, node_id: int | str) -> str:
    return f"{prefix}/sync/ack/{node_id}"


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


def _float(obj: dict[str, Any], name: str, what: str) -> float:
    value = obj.get(name)
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise SyncError(f"{what}.{name}: expected a finite number, got {value!r}")
    return float(value)


def _dumps(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode()


@dataclass(frozen=True, slots=True)
class Phase:
    """One phase of the run clock. ``seq`` counts phases from 1; ``t`` is the run time."""

    seq: int
    t: float
    kind: PhaseKind
    shares: dict[int, float] = field(default_factory=dict)
    """Data slots per node for this MAC frame (SERVE only); a node not named gets none."""
    marks: dict[int, int] = field(default_factory=dict)
    """Watermarks: node id -> how many frames it had sent when the phases before this one
    ended (only the ones that changed; every node in the first phase). A receiver takes in
    a frame of a named sender only once its envelope seq is below the sender's mark, so a
    frame is heard in the phase after it was sent however fast its sender was."""

    def encode(self) -> bytes:
        obj: dict[str, Any] = {"v": VERSION, "seq": self.seq, "t": self.t, "kind": str(self.kind)}
        if self.shares:
            obj["shares"] = {str(k): v for k, v in sorted(self.shares.items())}
        if self.marks:
            obj["marks"] = {str(k): v for k, v in sorted(self.marks.items())}
        return _dumps(obj)

    @classmethod
    def decode(cls, data: bytes) -> Phase:
        what = "Phase"
        obj = _load(data, what)
        try:
            kind = PhaseKind(str(obj.get("kind")))
        except ValueError:
            raise SyncError(f"{what}.kind: unknown phase {obj.get('kind')!r}") from None
        raw = obj.get("shares", {})
        if not isinstance(raw, dict):
            raise SyncError(f"{what}.shares: expected an object")
        shares: dict[int, float] = {}
        for k, v in raw.items():
            if not k.isdigit() or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise SyncError(f"{what}.shares[{k!r}]: expected node id -> slots >= 0")
            shares[int(k)] = float(v)
        raw = obj.get("marks", {})
        if not isinstance(raw, dict):
            raise SyncError(f"{what}.marks: expected an object")
        marks: dict[int, int] = {}
        for k, v in raw.items():
            if not k.isdigit() or not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise SyncError(f"{what}.marks[{k!r}]: expected node id -> frames >= 0")
            marks[int(k)] = v
        return cls(_int(obj, "seq", what), _float(obj, "t", what), kind, shares, marks)


@dataclass(frozen=True, slots=True)
class Ack:
    """A node's answer to phase ``seq``: sent after everything it sent in that phase."""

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

    def encode(self) -> bytes:
        obj: dict[str, Any] = {"v": VERSION, "id": self.node_id, "seq": self.seq}
        if self.generated:
            obj["gen"] = self.generated
        if self.route:
            obj["route"] = True
        if self.sent:
            obj["sent"] = self.sent
        if self.control:
            obj["control"] = self.control
        if self.backlog:
            obj["backlog"] = self.backlog
        if self.busy:
            obj["busy"] = True
        if self.bursts_to:
            obj["to"] = list(self.bursts_to)
        return _dumps(obj)

    @classmethod
    def decode(cls, data: bytes) -> Ack:
        what = "Ack"
        obj = _load(data, what)
        to = obj.get("to", [])
        if not isinstance(to, list) or not all(isinstance(x, int) for x in to):
            raise SyncError(f"{what}.to: expected a list of node ids")
        for name in ("control", "backlog", "gen", "sent"):
            obj.setdefault(name, 0)
        return cls(
            _int(obj, "id", what),
            _int(obj, "seq", what),
            _int(obj, "control", what),
            _int(obj, "backlog", what),
            bool(obj.get("busy", False)),
            tuple(to),
            _int(obj, "gen", what),
            bool(obj.get("route", False)),
            _int(obj, "sent", what),
        )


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
