"""The run-control channel of a lockstep SITL run over Zenoh (:mod:`uav_agent.sitl.protocol`).

:class:`SyncClient` is a node's side (it waits for phases, answers acknowledgements, sends
monitor reports); :class:`SyncServer` is the ground station's (it publishes phases and
collects acknowledgements and reports). Both use an open session they do not own. The
subscribers whose messages a node waits on (phases; acknowledgements at the ground station)
hand each sample to a ``queue.SimpleQueue`` from a direct Zenoh callback: Zenoh's thread only
enqueues (no Python thread per subscriber), and the waiting thread wakes at once, with a
timeout, which a FIFO handler cannot give. The others use FIFO handlers.

Ordering: a node publishes its radio frames of a phase, then its report, then its
acknowledgement, all on one session; the router forwards each session's messages in order,
so by the time the ground station holds every acknowledgement of phase ``s``, every frame of
phase ``s`` is queued towards its receivers ahead of the command of phase ``s + 1``.

Authentication: every message is sealed (:func:`uav_agent.sitl.protocol.seal`) with the
sender's id and its message counter. Each channel is ordered (one session, one router),
so a receiver takes a message only if its counter is above the last one it took from that
sender on that channel (:class:`~uav_agent.security.replay.StrictCounter`; a node sees
gaps: the phases of other nodes), and only from the senders it expects: the ground station
at a node, the run's nodes at the ground station. Whatever fails is counted
(``auth_<reason>``) and dropped, so a forged Phase with sequence 2**32 - 1 never reaches
the phase-order check it would otherwise poison.
"""

from __future__ import annotations

import logging
import queue
import time
from collections import Counter
from collections.abc import Callable, Collection
from typing import TypeAlias, TypeVar

import zenoh

from uav_agent.adapters.zenoh_mesh import undeclare
from uav_agent.security.keys import RunKey
from uav_agent.security.mac import Mac
from uav_agent.security.replay import Rejections, StrictCounter
from uav_agent.sitl.protocol import (
    DEFAULT_PREFIX,
    GROUND_STATION,
    ORACLE_MAGIC,
    Ack,
    OracleFrame,
    Phase,
    Report,
    SyncAuthError,
    SyncError,
    ack_key,
    monitor_key,
    oracle_key,
    phase_key,
    seal,
    unseal,
)

log = logging.getLogger(__name__)

_Subscriber: TypeAlias = "zenoh.Subscriber[zenoh.handlers.Handler[zenoh.Sample]]"
CAPACITY = 65536
T = TypeVar("T")
_BLOCK = zenoh.CongestionControl.BLOCK  # a lost phase or ack would stall or skew the run


class _Guard:
    """Unseals, checks the sender and the counter, and decodes one channel's messages;
    what fails is counted in ``counters`` and dropped."""

    def __init__(
        self, mac: Mac, senders: Collection[int], counters: Counter[str], who: str
    ) -> None:
        self._mac = mac
        self._senders = frozenset(senders)
        self._counters = counters
        self._last: dict[int, StrictCounter] = {}
        self._rejections = Rejections(counters, log, who)

    def open(self, data: bytes, decode: Callable[[bytes], T], bad: str) -> tuple[int, T] | None:
        """``(sender, message)``, or None if it was dropped (and counted)."""
        try:
            body, sender, counter = unseal(data, self._mac)
        except SyncAuthError as err:
            self._rejections.reject(err.reason, str(err))
            return None
        if sender not in self._senders:
            self._rejections.reject("unknown_sender", f"sender {sender}")
            return None
        last = self._last.get(sender)
        if last is None:
            last = self._last[sender] = StrictCounter()
        if not last.accept(counter):
            self._rejections.reject("replay", f"sender {sender} counter {counter} <= {last.last}")
            return None
        try:
            return sender, decode(body)
        except SyncError as err:
            self._counters[bad] += 1
            log.warning("dropped a bad run-control message: %s", err)
            return None


class _Sealer:
    """One sender's seal: its id and its message counter."""

    def __init__(self, mac: Mac, sender: int) -> None:
        self._mac = mac
        self._sender = sender
        self._counter = 0

    def __call__(self, body: bytes) -> bytes:
        data = seal(body, self._sender, self._counter, self._mac)
        self._counter += 1
        return data


class _Inbox:
    """Subscriptions whose samples are waited for with a timeout, in arrival order."""

    def __init__(self, session: zenoh.Session, *keys: str) -> None:
        self._queue: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        put = self._queue.put

        def on_sample(sample: zenoh.Sample) -> None:
            put(sample.payload.to_bytes())

        self._subs = [
            session.declare_subscriber(key, zenoh.handlers.Callback(on_sample, indirect=False))
            for key in keys
        ]

    def next(self, timeout_s: float, accept: Callable[[bytes], T | None]) -> T | None:
        """The next sample ``accept`` takes (it counts and drops the others), or None after
        ``timeout_s`` wall seconds."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                data = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            got = accept(data)
            if got is not None:
                return got

    def undeclare(self) -> None:
        for sub in self._subs:
            undeclare(sub)


class SyncClient:
    """A node's end: ``next_phase()`` blocks for the ground station's next command.

    ``key`` is the run key: it seals the node's messages and checks the ground station's.
    """

    def __init__(
        self, session: zenoh.Session, node_id: int, prefix: str = DEFAULT_PREFIX, *, key: RunKey
    ) -> None:
        self.node_id = node_id
        self.counters: Counter[str] = Counter()
        self._session = session
        mac = Mac(key.mac_key)
        self._seal = _Sealer(mac, node_id)
        self._guard = _Guard(mac, (GROUND_STATION,), self.counters, f"node {node_id} sync")
        # All from the ground station's one session: the router keeps their order, so the
        # oracle's view of a STEP phase is in before that phase.
        self._phases = _Inbox(
            session, phase_key(prefix), phase_key(prefix, node_id), oracle_key(prefix)
        )
        self.oracle: OracleFrame | None = None
        """The latest oracle view heard (oracle connectivity rule only)."""
        self._ack = session.declare_publisher(ack_key(prefix, node_id), congestion_control=_BLOCK)
        self._monitor = session.declare_publisher(
            monitor_key(prefix, node_id), congestion_control=_BLOCK
        )

    def next_phase(self, timeout_s: float) -> Phase | None:
        """The next well-formed phase command, or None after ``timeout_s`` wall seconds; an
        oracle view on the way is kept in :attr:`oracle`."""
        deadline = time.monotonic() + timeout_s
        while True:
            got = self._phases.next(max(0.0, deadline - time.monotonic()), self._accept)
            if not isinstance(got, OracleFrame):
                return got
            self.oracle = got

    def _accept(self, data: bytes) -> Phase | OracleFrame | None:
        opened = self._guard.open(data, _phase_or_oracle, "phases_bad")
        return None if opened is None else opened[1]

    def ack(self, ack: Ack) -> None:
        self._ack.put(self._seal(ack.encode()))

    def report(self, report: Report) -> None:
        self._monitor.put(self._seal(report.encode()))

    def close(self) -> None:
        self._phases.undeclare()
        undeclare(self._ack)
        undeclare(self._monitor)


def _phase_or_oracle(data: bytes) -> Phase | OracleFrame:
    if data[:2] == ORACLE_MAGIC:
        return OracleFrame.decode(data)
    return Phase.decode(data)


class SyncServer:
    """The ground station's end: publishes phases, gathers acknowledgements and reports.

    ``key`` is the run key; ``nodes`` the node ids whose messages are taken (the run's
    UAVs).
    """

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str = DEFAULT_PREFIX,
        *,
        key: RunKey,
        nodes: Collection[int],
    ) -> None:
        self.counters: Counter[str] = Counter()
        self._session = session
        self._prefix = prefix
        mac = Mac(key.mac_key)
        self._seal = _Sealer(mac, GROUND_STATION)
        # Acks and reports come through two subscribers: a counter each, or the order in
        # which the two queues are read would look like replays.
        self._ack_guard = _Guard(mac, nodes, self.counters, "ground station sync")
        self._report_guard = _Guard(mac, nodes, self.counters, "ground station monitor")
        self._phase = session.declare_publisher(phase_key(prefix), congestion_control=_BLOCK)
        self._acks = _Inbox(session, ack_key(prefix, "*"))
        self._reports: _Subscriber = session.declare_subscriber(
            monitor_key(prefix, "*"), zenoh.handlers.FifoChannel(CAPACITY)
        )

    def publish(self, phase: Phase) -> None:
        """To every node, or to each node that takes part (the others never wake for it)."""
        data = self._seal(phase.encode())
        if phase.nodes is None:
            self._phase.put(data)
            return
        for node in phase.nodes:
            self._session.put(phase_key(self._prefix, node), data, congestion_control=_BLOCK)

    def publish_oracle(self, frame: OracleFrame) -> None:
        """The oracle's global view, to every node, ahead of the STEP phase it is for."""
        data = self._seal(frame.encode())
        self._session.put(oracle_key(self._prefix), data, congestion_control=_BLOCK)

    def recv_ack(self, timeout_s: float) -> Ack | None:
        """The next authentic, well-formed acknowledgement, or None after ``timeout_s``
        wall seconds."""
        return self._acks.next(timeout_s, self._accept_ack)

    def _accept_ack(self, data: bytes) -> Ack | None:
        opened = self._ack_guard.open(data, Ack.decode, "acks_bad")
        if opened is None:
            return None
        sender, ack = opened
        if ack.node_id != sender:
            self.counters["auth_unknown_sender"] += 1
            log.warning("dropped an Ack of node %d sealed by node %d", ack.node_id, sender)
            return None
        return ack

    def reports(self) -> list[Report]:
        """Every report received so far (bad ones counted and dropped)."""
        out: list[Report] = []
        while True:
            sample = self._reports.try_recv()
            if sample is None:
                return out
            opened = self._report_guard.open(
                sample.payload.to_bytes(), Report.decode, "reports_bad"
            )
            if opened is None:
                continue
            sender, report = opened
            if report.node_id != sender:
                self.counters["auth_unknown_sender"] += 1
                log.warning("dropped a report of node %d sealed by %d", report.node_id, sender)
                continue
            out.append(report)

    def close(self) -> None:
        self._acks.undeclare()
        undeclare(self._phase)
        undeclare(self._reports)
