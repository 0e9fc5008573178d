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
"""

from __future__ import annotations

import logging
import queue
import time
from collections import Counter
from collections.abc import Callable
from typing import TypeAlias, TypeVar

import zenoh

from uav_agent.adapters.zenoh_mesh import undeclare
from uav_agent.sitl.protocol import (
    DEFAULT_PREFIX,
    ORACLE_MAGIC,
    Ack,
    OracleFrame,
    Phase,
    Report,
    SyncError,
    ack_key,
    monitor_key,
    oracle_key,
    phase_key,
)

log = logging.getLogger(__name__)

_Subscriber: TypeAlias = "zenoh.Subscriber[zenoh.handlers.Handler[zenoh.Sample]]"
CAPACITY = 65536
T = TypeVar("T")
_BLOCK = zenoh.CongestionControl.BLOCK  # a lost phase or ack would stall or skew the run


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

    def next(
        self, timeout_s: float, decode: Callable[[bytes], T], counters: Counter[str], bad: str
    ) -> T | None:
        """The next sample that decodes, or None after ``timeout_s`` wall seconds; one that
        does not is counted under ``bad``, logged and dropped."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                data = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            try:
                return decode(data)
            except SyncError as err:
                counters[bad] += 1
                log.warning("dropped a bad run-control message: %s", err)

    def undeclare(self) -> None:
        for sub in self._subs:
            undeclare(sub)


class SyncClient:
    """A node's end: ``next_phase()`` blocks for the ground station's next command."""

    def __init__(self, session: zenoh.Session, node_id: int, prefix: str = DEFAULT_PREFIX) -> None:
        self.node_id = node_id
        self.counters: Counter[str] = Counter()
        self._session = session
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
            got = self._phases.next(
                max(0.0, deadline - time.monotonic()), _phase_or_oracle, self.counters, "phases_bad"
            )
            if not isinstance(got, OracleFrame):
                return got
            self.oracle = got

    def ack(self, ack: Ack) -> None:
        self._ack.put(ack.encode())

    def report(self, report: Report) -> None:
        self._monitor.put(report.encode())

    def close(self) -> None:
        self._phases.undeclare()
        undeclare(self._ack)
        undeclare(self._monitor)


def _phase_or_oracle(data: bytes) -> Phase | OracleFrame:
    if data[:2] == ORACLE_MAGIC:
        return OracleFrame.decode(data)
    return Phase.decode(data)


class SyncServer:
    """The ground station's end: publishes phases, gathers acknowledgements and reports."""

    def __init__(self, session: zenoh.Session, prefix: str = DEFAULT_PREFIX) -> None:
        self.counters: Counter[str] = Counter()
        self._session = session
        self._prefix = prefix
        self._phase = session.declare_publisher(phase_key(prefix), congestion_control=_BLOCK)
        self._acks = _Inbox(session, ack_key(prefix, "*"))
        self._reports: _Subscriber = session.declare_subscriber(
            monitor_key(prefix, "*"), zenoh.handlers.FifoChannel(CAPACITY)
        )

    def publish(self, phase: Phase) -> None:
        """To every node, or to each node that takes part (the others never wake for it)."""
        data = phase.encode()
        if phase.nodes is None:
            self._phase.put(data)
            return
        for node in phase.nodes:
            self._session.put(phase_key(self._prefix, node), data, congestion_control=_BLOCK)

    def publish_oracle(self, frame: OracleFrame) -> None:
        """The oracle's global view, to every node, ahead of the STEP phase it is for."""
        self._session.put(oracle_key(self._prefix), frame.encode(), congestion_control=_BLOCK)

    def recv_ack(self, timeout_s: float) -> Ack | None:
        """The next well-formed acknowledgement, or None after ``timeout_s`` wall seconds."""
        return self._acks.next(timeout_s, Ack.decode, self.counters, "acks_bad")

    def reports(self) -> list[Report]:
        """Every report received so far (bad ones counted and dropped)."""
        out: list[Report] = []
        while True:
            sample = self._reports.try_recv()
            if sample is None:
                return out
            try:
                out.append(Report.decode(sample.payload.to_bytes()))
            except SyncError as err:
                self.counters["reports_bad"] += 1
                log.warning("dropped a bad monitor report: %s", err)

    def close(self) -> None:
        self._acks.undeclare()
        undeclare(self._phase)
        undeclare(self._reports)
