"""The emulated mesh between agent processes: radio frames over Zenoh, with a range gate.

Every frame travels in a :mod:`~uav_agent.adapters.mesh_envelope` envelope. A broadcast is
published on the key of the sender's cell, ``{prefix}/cell/{ix}/{iy}`` (cells of ``cell_m``,
1 km by default); a node subscribes to the 3 x 3 cells around its own, so every sender
within ``radius_m <= cell_m`` is heard wherever the cell borders fall. A unicast is published
on ``{prefix}/node/{dest}``; every node subscribes to its own node key. The receiver keeps a
frame only if its tag verifies under the run key, its sender is one of the run's nodes, its
frame counter is fresh in the sender's replay window, and the sender's position in the
envelope lies within ``radius_m`` of its own. What fails is counted (``auth_<reason>``,
:mod:`uav_agent.security.replay`) and dropped. The session itself presents the Zenoh
user and password derived from the run key: the router admits no other
(``docs/security.md``).

Threading: every subscriber has a FIFO channel handler, so Zenoh's threads only enqueue
samples; :meth:`ZenohMesh.poll` drains them on the caller's thread, the one that runs the
agent core. A ``ZenohMesh`` is not thread-safe: use it from that one thread.

Closing: a live subscriber keeps Zenoh's runtime busy and can hang the interpreter at exit.
Call :meth:`ZenohMesh.close` (or use it as a context manager); there is no ``__del__``.
``docs/mesh.md`` has the full story.
"""

from __future__ import annotations

import json
import logging
import math
import tempfile
from collections import Counter
from collections.abc import Callable, Collection
from pathlib import Path
from types import TracebackType
from typing import Any, Self, TypeAlias

import zenoh

from uav_agent.adapters.mesh_envelope import (
    BROADCAST,
    MIN_SIZE,
    Envelope,
    EnvelopeError,
    authentic,
    decode,
)
from uav_agent.core.io import Frame
from uav_agent.mobility.grid import Vec2
from uav_agent.security.keys import ZENOH_USER, RunKey, write_zenoh_dictionary
from uav_agent.security.mac import Mac
from uav_agent.security.replay import Rejections, ReplayWindow

log = logging.getLogger(__name__)

MeshCell: TypeAlias = tuple[int, int]
"""A mesh cell, ``(ix, iy)``: ``floor(east / cell_m), floor(north / cell_m)``."""

_Subscriber: TypeAlias = "zenoh.Subscriber[zenoh.handlers.Handler[zenoh.Sample]]"

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_CAPACITY = 4096
"""Samples each subscriber's FIFO holds. A full FIFO blocks Zenoh's receive thread for the
whole session (every key stalls) until :meth:`ZenohMesh.poll` drains it."""

MODES = ("peer", "client")
_PEER_LISTEN = "tcp/127.0.0.1:0"
_BLOCK = zenoh.CongestionControl.BLOCK
"""A radio frame is never dropped by Zenoh for congestion (its default for puts): losses are
the range gate's and the MAC's to decide, and a lockstep run must not depend on load."""
_U32_MOD = 2**32
REPLAY_WINDOW = 1024
"""Frame counters per sender a receiver remembers: a frame may arrive this far out of
order (over another subscription) and still be taken once."""


def zenoh_config(
    mode: str, *, listen: list[str], connect: list[str], key: RunKey | None = None
) -> zenoh.Config:
    """A Zenoh configuration with exactly these endpoints and multicast scouting off; with
    ``key``, the run's Zenoh user and password (``transport.auth.usrpwd``)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    if key is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(ZENOH_USER))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(key.zenoh_password))
    return config


def open_router(
    listen: str = DEFAULT_ENDPOINT, *, dictionary_file: Path | None = None
) -> zenoh.Session:
    """A Zenoh router session listening on ``listen`` only (the ground station hosts it).

    With ``dictionary_file`` (``user:password`` lines, mode 0600:
    :func:`uav_agent.security.keys.write_zenoh_dictionary`) the router refuses every
    session that does not present one of its users' passwords. The caller owns the session
    and closes it (:func:`close_session`), after the meshes that use it.
    """
    log.info("zenoh router listening on %s", listen)
    config = zenoh_config("router", listen=[listen], connect=[])
    if dictionary_file is not None:
        config.insert_json5(
            "transport/auth/usrpwd/dictionary_file", json.dumps(str(dictionary_file))
        )
    return zenoh.open(config)


def _open_keyed(mode: str, listen: list[str], endpoint: str, key: RunKey) -> zenoh.Session:
    """A session presenting the run's Zenoh credentials. A peer also accepts links from
    other peers, which then authenticate to it: it needs the run's user dictionary too,
    in a private file that Zenoh reads when the session opens."""
    config = zenoh_config(mode, listen=listen, connect=[endpoint], key=key)
    if mode != "peer":
        return zenoh.open(config)
    with tempfile.TemporaryDirectory(prefix="zenoh-peer-") as private:
        users = Path(private) / "users"
        write_zenoh_dictionary(users, key)
        config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(users)))
        return zenoh.open(config)


def _release(release: Callable[[], object]) -> None:
    """Call a Zenoh ``undeclare`` or ``close``: their stubs are unannotated (untyped)."""
    release()


def undeclare(entity: zenoh.Subscriber[Any] | zenoh.Publisher) -> None:
    """Undeclare a subscriber or publisher; a session already closing is not an error."""
    try:
        _release(entity.undeclare)
    except zenoh.ZError as err:
        log.debug("undeclare failed: %s", err)


def close_session(session: zenoh.Session) -> None:
    """Close a Zenoh session (a typed wrapper: ``Session.close`` is unannotated)."""
    _release(session.close)


def cell_of(position: Vec2, cell_m: float) -> MeshCell:
    """The mesh cell holding ``position``."""
    return (math.floor(position[0] / cell_m), math.floor(position[1] / cell_m))


def neighbourhood(cell: MeshCell) -> frozenset[MeshCell]:
    """The 3 x 3 cells centred on ``cell``."""
    ix, iy = cell
    return frozenset((ix + dx, iy + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1))


def _check_prefix(prefix: str) -> None:
    chunks = prefix.split("/")
    if not prefix or any(not chunk for chunk in chunks):
        raise ValueError(f"mesh prefix {prefix!r}: empty chunk (no leading, trailing or '//')")
    if any(ch in prefix for ch in "*$#?"):
        raise ValueError(f"mesh prefix {prefix!r}: wildcards and '$#?' are not allowed")


class ZenohMesh:
    """One node's emulated radio: publishes its frames, gates and returns what it hears.

    ``endpoint`` is the router to connect to (``"tcp/HOST:PORT"``); or pass an open
    ``session`` instead (the caller then owns it: :meth:`close` leaves it open). ``mode``
    is ``"client"`` (everything goes through the router, nothing listens) or ``"peer"``
    (also listens on a loopback port and may link to other local peers directly).
    ``position``, if given, subscribes to the cells around it at once; otherwise the first
    :meth:`update_position` or :meth:`poll` does. ``key`` is the run key: it tags what is
    sent, checks what is heard and opens the session with the run's Zenoh credentials.
    ``senders``, if given, are the only node ids taken in (the run's nodes).
    """

    def __init__(
        self,
        node_id: int,
        endpoint: str | None,
        radius_m: float,
        *,
        cell_m: float = 1000.0,
        prefix: str = "swarm/mesh",
        session: zenoh.Session | None = None,
        mode: str = "client",
        capacity: int = DEFAULT_CAPACITY,
        position: Vec2 | None = None,
        key: RunKey,
        senders: Collection[int] | None = None,
    ) -> None:
        if not 0 <= node_id < BROADCAST:
            raise ValueError(f"node id {node_id} outside 0..{BROADCAST - 1}")
        if not (math.isfinite(cell_m) and cell_m > 0.0):
            raise ValueError(f"cell_m {cell_m} must be a positive number")
        if not (math.isfinite(radius_m) and 0.0 < radius_m <= cell_m):
            raise ValueError(
                f"radius_m {radius_m} must be in (0, cell_m={cell_m}]: "
                "the 3 x 3 cell subscription only covers one cell's width around a node"
            )
        if mode not in MODES:
            raise ValueError(f"mode {mode!r}: expected one of {', '.join(MODES)}")
        if capacity < 1:
            raise ValueError(f"capacity {capacity} must be at least 1")
        _check_prefix(prefix)
        if (session is None) == (endpoint is None):
            raise ValueError("give a router endpoint or an open session (exactly one)")

        self.node_id = node_id
        self.radius_m = float(radius_m)
        self.cell_m = float(cell_m)
        self.prefix = prefix
        self.capacity = capacity
        self.counters: Counter[str] = Counter()
        self._mac = Mac(key.mac_key)
        self._senders = None if senders is None else frozenset(senders)
        self._windows: dict[int, ReplayWindow] = {}
        self._rejections = Rejections(self.counters, log, f"node {node_id} mesh")
        self._seq = 0
        self._stash: list[Envelope] = []
        self._closed = False
        self._cell: MeshCell | None = None
        self._cell_subs: dict[MeshCell, _Subscriber] = {}
        self._node_sub: _Subscriber | None = None
        self._pub_cell: MeshCell | None = None
        self._pub: zenoh.Publisher | None = None
        self._owns_session = session is None
        if session is None:
            assert endpoint is not None
            listen = [_PEER_LISTEN] if mode == "peer" else []
            log.info("node %d: zenoh %s session to %s", node_id, mode, endpoint)
            session = _open_keyed(mode, listen, endpoint, key)
        self._session: zenoh.Session = session
        try:
            self._node_sub = self._subscribe(self.node_key(node_id))
            if position is not None:
                self.update_position(position)
        except BaseException:
            self.close()
            raise

    # --- keys and state -------------------------------------------------------------------

    def cell_key(self, cell: MeshCell) -> str:
        return f"{self.prefix}/cell/{cell[0]}/{cell[1]}"

    def node_key(self, node_id: int) -> str:
        return f"{self.prefix}/node/{node_id}"

    @property
    def cell(self) -> MeshCell | None:
        """The cell the subscriptions are centred on (None before the first position)."""
        return self._cell

    @property
    def subscribed_cells(self) -> frozenset[MeshCell]:
        return frozenset(self._cell_subs)

    @property
    def session(self) -> zenoh.Session:
        """The Zenoh session (closed with the mesh only if the mesh opened it)."""
        return self._session

    @property
    def closed(self) -> bool:
        return self._closed

    # --- the radio ------------------------------------------------------------------------

    def update_position(self, position: Vec2) -> None:
        """Centre the cell subscriptions on ``position``'s cell (nothing if it is unchanged).

        Moving to a neighbouring cell keeps the cells both neighbourhoods share, declares
        the new ones first and undeclares the old ones after, so no shared cell goes deaf.
        """
        self._check_open()
        cell = cell_of(position, self.cell_m)
        if cell == self._cell:
            return
        wanted = neighbourhood(cell)
        for new in sorted(wanted - self._cell_subs.keys()):
            self._cell_subs[new] = self._subscribe(self.cell_key(new))
        for old in sorted(self._cell_subs.keys() - wanted):
            sub = self._cell_subs.pop(old)
            self._stash.extend(self._drain(sub))  # what it still held is heard all the same
            self._undeclare(sub)
        log.debug("node %d: cell %s -> %s", self.node_id, self._cell, cell)
        self._cell = cell
        self.counters["cell_changes"] += 1

    def send(self, now: float, position: Vec2, frame: Frame) -> None:
        """Wrap ``frame`` in an envelope (sent at ``now`` from ``position``) and publish it.

        :class:`EnvelopeError` if it does not fit (payload over 65535 bytes, bad position).
        """
        self._check_open()
        envelope = Envelope.make(self.node_id, frame.dest, position, now, self._seq, frame.data)
        data = envelope.encode(self._mac)
        self._seq = (self._seq + 1) % _U32_MOD
        if frame.dest is None:
            self._cell_publisher(cell_of(position, self.cell_m)).put(data)
            self.counters["sent_broadcast"] += 1
        else:
            self._session.put(self.node_key(frame.dest), data, congestion_control=_BLOCK)
            self.counters["sent_unicast"] += 1

    def poll(self, now: float, position: Vec2) -> list[tuple[int, bytes]]:
        """The frames heard since the last poll, as ``(sender, payload)``.

        Drains every subscription (at most ``capacity`` samples each), keeps a frame only
        if it is well formed, not this node's own, a broadcast or a unicast to this node,
        and sent from within ``radius_m`` of ``position`` (the receiver's position at
        ``now``); then moves the subscriptions to ``position``'s cell. Frames come in send
        order (run-clock send time, then sender id, then frame seq): per subscription that
        is Zenoh's arrival order, and it keeps each sender's frames in sequence across
        subscriptions.
        """
        frames = self.gate(self.receive(), position)
        self.update_position(position)
        return frames

    def receive(self) -> list[Envelope]:
        """Every well-formed frame for this node heard since the last call, in arrival order,
        not yet range-gated (a lockstep driver gates them when it releases them)."""
        self._check_open()
        out, self._stash = self._stash, []
        subscribers = list(self._cell_subs.values())
        if self._node_sub is not None:
            subscribers.append(self._node_sub)
        for subscriber in subscribers:
            out.extend(self._drain(subscriber))
        return out

    def gate(self, envelopes: list[Envelope], position: Vec2) -> list[tuple[int, bytes]]:
        """The range gate: the frames sent from within ``radius_m`` of ``position``, as
        ``(sender, payload)`` in send order (send time, sender id, frame seq)."""
        heard: list[Envelope] = []
        r = self.radius_m
        for envelope in envelopes:
            east, north = envelope.position
            if math.hypot(east - position[0], north - position[1]) > r:
                self.counters["out_of_range"] += 1
            else:
                heard.append(envelope)
        heard.sort(key=lambda e: (e.send_time_us, e.sender, e.seq))
        self.counters["received"] += len(heard)
        return [(e.sender, e.payload) for e in heard]

    @property
    def frames_sent(self) -> int:
        """Frames sent so far: every frame of this node with an envelope seq below it is out
        (modulo 2**32)."""
        return self._seq

    def _drain(self, subscriber: _Subscriber) -> list[Envelope]:
        out: list[Envelope] = []
        for _ in range(self.capacity):
            sample = subscriber.try_recv()
            if sample is None:
                break
            envelope = self._accept(sample)
            if envelope is not None:
                out.append(envelope)
        return out

    def _accept(self, sample: zenoh.Sample) -> Envelope | None:
        data = sample.payload.to_bytes()
        try:
            envelope = decode(data)
        except EnvelopeError as err:
            reason = "truncated" if len(data) < MIN_SIZE else "malformed"
            self._rejections.reject(reason, f"on {sample.key_expr}: {err}")
            return None
        sender = envelope.sender
        # Cheap refusals first: neither needs the tag (dropping a forgery is no loss).
        if sender == self.node_id:
            self.counters["own"] += 1
            return None
        if envelope.dest is not None and envelope.dest != self.node_id:
            self.counters["not_for_me"] += 1
            return None
        if self._senders is not None and sender not in self._senders:
            self._rejections.reject("unknown_sender", f"node {sender} on {sample.key_expr}")
            return None
        if not authentic(data, self._mac):
            self._rejections.reject("bad_mac", f"'node {sender}' on {sample.key_expr}")
            return None
        window = self._windows.get(sender)
        if window is None:
            window = self._windows[sender] = ReplayWindow(REPLAY_WINDOW)
        if not window.accept(envelope.seq):
            self._rejections.reject(
                "replay", f"node {sender} frame {envelope.seq} (highest {window.highest})"
            )
            return None
        return envelope

    # --- Zenoh entities -------------------------------------------------------------------

    def _subscribe(self, key: str) -> _Subscriber:
        return self._session.declare_subscriber(key, zenoh.handlers.FifoChannel(self.capacity))

    def _cell_publisher(self, cell: MeshCell) -> zenoh.Publisher:
        if self._pub is None or cell != self._pub_cell:
            if self._pub is not None:
                self._undeclare(self._pub)
                self._pub = None
            self._pub = self._session.declare_publisher(
                self.cell_key(cell), congestion_control=_BLOCK
            )
            self._pub_cell = cell
        return self._pub

    def _undeclare(self, entity: _Subscriber | zenoh.Publisher) -> None:
        undeclare(entity)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"ZenohMesh of node {self.node_id} is closed")

    # --- closing --------------------------------------------------------------------------

    def close(self) -> None:
        """Undeclare every subscriber and the publisher; close the session if it is ours.

        Idempotent. A session passed in by the caller stays open.
        """
        if self._closed:
            return
        self._closed = True
        try:
            entities: list[_Subscriber | zenoh.Publisher] = list(self._cell_subs.values())
            if self._node_sub is not None:
                entities.append(self._node_sub)
            if self._pub is not None:
                entities.append(self._pub)
            self._cell_subs.clear()
            self._node_sub = None
            self._pub = None
            self._cell = None
            for entity in entities:
                self._undeclare(entity)
        finally:
            if self._owns_session:
                _release(self._session.close)
        log.debug("node %d: zenoh mesh closed", self.node_id)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
