"""The UDP adapter: one socket per vehicle, a selector, and a clock. All I/O lives here.

Vehicle i listens on ``base_port + 10 * i`` (ArduPilot's SITL layout) and answers whoever
talks to it, as an ArduPilot UDP server port does; ``--gcs`` addresses get the stream pushed
without asking (QGroundControl listens on 14550). Simulated time comes from a ``Clock``:
``run`` follows a real-time ``ScaledClock``; ``run_lockstep`` holds a ``ManualClock`` still
until a launcher's ``STEP`` datagram moves it (``fw_sim.lockstep``, docs/fw_sim_lockstep.md).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import selectors
import socket
from collections import Counter
from collections.abc import Callable, Sequence
from typing import cast

from fw_sim.clock import Clock, ManualClock, ScaledClock
from fw_sim.lockstep import (
    BYE,
    ControlError,
    Stop,
    done_reply,
    error_reply,
    parse_control,
)
from fw_sim.mavlink.telemetry import DUE_EPSILON
from fw_sim.simulation import Simulation

log = logging.getLogger(__name__)

Address = tuple[str, int]

_CONTROL = -1  # selector key data of the lockstep control socket
_DRAIN_LIMIT = 10_000  # datagrams per vehicle socket per STEP: a flood cannot hang a step
# Physics steps between two looks at the sockets when behind: a speed-up the CPU cannot follow
# (SIM_SPEEDUP may be set to 1000 by any peer) must not stop the vehicles answering.
_MAX_STEPS_PER_TURN = 100
# Real seconds the simulation may fall behind its clock before simulated time slips.
_MAX_LAG_WALL = 1.0


class PortInUseError(OSError):
    pass


def bind_udp(host: str, port: int, *, what: str, flag: str) -> socket.socket:
    """A non-blocking UDP socket bound to (host, port); PortInUseError names ``what``."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise PortInUseError(
                exc.errno,
                f"UDP port {host}:{port} ({what}) is already in use; choose another {flag}",
            ) from None
        raise
    sock.setblocking(False)
    return sock


class UdpHost:
    """Serves every vehicle of a ``Simulation`` over UDP until ``stop()`` or ``until``."""

    def __init__(
        self,
        sim: Simulation,
        clock: Clock,
        *,
        bind_host: str = "127.0.0.1",
        base_port: int = 14550,
        port_step: int = 10,
        gcs: Sequence[Address] = (),
    ) -> None:
        self.sim = sim
        self.clock = clock
        self.selector = selectors.DefaultSelector()
        self.sockets: list[socket.socket] = []
        self.counters: Counter[str] = Counter()
        self._running = False
        self._warned_dt = False
        try:
            for k, ep in enumerate(sim.endpoints):
                # base_port 0: every vehicle gets a free port of its own.
                port = base_port + port_step * k if base_port else 0
                sock = bind_udp(bind_host, port, what=f"vehicle {ep.sysid}", flag="--base-port")
                self.sockets.append(sock)
                self.selector.register(sock, selectors.EVENT_READ, k)
                for addr in gcs:
                    ep.add_peer(addr, static=True)
        except BaseException:
            self.close()
            raise

    @property
    def ports(self) -> list[int]:
        return [s.getsockname()[1] for s in self.sockets]

    def close(self) -> None:
        for s in self.sockets:
            with contextlib.suppress(KeyError, ValueError):
                self.selector.unregister(s)
            s.close()
        self.sockets.clear()
        self.selector.close()

    def stop(self) -> None:
        self._running = False

    def _flush(self, k: int, now: float) -> None:
        sock = self.sockets[k]
        for data, peer in self.sim.endpoints[k].datagrams_to_send(now):
            try:
                sock.sendto(data, cast(Address, peer))
            except OSError as exc:
                # A GCS that went away (ICMP port unreachable) must not stop the vehicle.
                log.debug("send to %s failed: %s", peer, exc)

    def run(
        self, until: float | None = None, on_tick: Callable[[float], None] | None = None
    ) -> None:
        """Serve until simulated time ``until`` (None: until ``stop()``)."""
        self._running = True
        sim = self.sim
        while self._running:
            now = self.clock.now()
            if until is not None and now >= until:
                now = until
            limit = sim.time + _MAX_STEPS_PER_TURN * sim.fleet.dt
            if now > limit:
                self._behind(now, limit)
                now = limit
            sim.advance_to(now)
            t = sim.time
            for k in range(len(self.sockets)):
                self._flush(k, t)
            if on_tick is not None:
                on_tick(t)
            if until is not None and t + sim.fleet.dt > until + 1e-9:
                break
            delay = self.clock.wall_delay(sim.next_deadline())
            events = self.selector.select(timeout=delay if delay is not None else 0.1)
            for key, _ in events:
                k = key.data
                self._receive(k, 64)  # bounded: a flood cannot starve the other vehicles
                self._flush(k, sim.time)

    def _behind(self, now: float, limit: float) -> None:
        """The clock says ``now`` but this turn only steps to ``limit``; too far behind, the
        clock is set back to ``limit`` (where the simulation will be after the turn)."""
        clock = self.clock
        if not isinstance(clock, ScaledClock):
            return
        if (now - self.sim.time) / clock.speedup <= _MAX_LAG_WALL:
            return
        clock.slip_to(limit)
        self.counters["clock_slips"] += 1
        n = self.counters["clock_slips"]
        if n in (1, 10, 100, 1000) or n % 10_000 == 0:
            log.warning(
                "cannot keep up with speed-up %g: simulated time slips (%d times so far)",
                clock.speedup,
                n,
            )

    # --- lockstep --------------------------------------------------------------------------

    def run_lockstep(self, control: socket.socket, until: float | None = None) -> None:
        """Serve with simulated time moved only by ``STEP`` datagrams on ``control``.

        The clock must be a ``ManualClock``. Between control datagrams, ground stations are
        answered at the current simulated time and nothing else happens: no physics, no
        timers, no telemetry. ``STEP t`` applies every datagram waiting on the vehicle
        sockets, runs the simulation to ``t``, sends what is due and then answers
        ``DONE t`` to its sender; loopback UDP keeps order, so whoever gets telemetry from
        a vehicle has it queued before the launcher reads DONE. Returns on ``STOP``, on
        ``stop()``, or after the STEP that reaches ``until``.
        """
        if not isinstance(self.clock, ManualClock):
            raise TypeError("run_lockstep needs a ManualClock")
        control.setblocking(False)
        self.selector.register(control, selectors.EVENT_READ, _CONTROL)
        self._running = True
        sim = self.sim
        try:
            while self._running:
                # The timeout only bounds how long stop() (a signal) takes to be noticed.
                events = self.selector.select(timeout=0.1)
                control_ready = False
                for key, _ in events:
                    k = key.data
                    if k == _CONTROL:
                        control_ready = True
                        continue
                    self._receive(k, 64)
                    self._flush(k, sim.time)
                if control_ready:
                    self._serve_control(control, self.clock, until)
        finally:
            with contextlib.suppress(KeyError, ValueError):
                self.selector.unregister(control)

    def step_to(self, t: float) -> None:
        """One lockstep STEP: take in what is waiting, run to ``t``, send what is due."""
        clock = self.clock
        if not isinstance(clock, ManualClock):
            raise TypeError("step_to needs a ManualClock")
        for k in range(len(self.sockets)):
            self._receive(k, _DRAIN_LIMIT)
        clock.advance_to(t)
        sim = self.sim
        sim.advance_to(t)
        now = sim.time
        for k in range(len(self.sockets)):
            self._flush(k, now)
        self.counters["steps"] += 1

    def _receive(self, k: int, limit: int) -> int:
        sock = self.sockets[k]
        ep = self.sim.endpoints[k]
        n = 0
        while n < limit:
            try:
                data, peer = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return n
            except OSError as exc:
                log.debug("recv failed: %s", exc)
                return n
            ep.receive_datagram(data, peer, self.sim.time)
            n += 1
        if limit >= _DRAIN_LIMIT:
            log.warning("vehicle %d: more than %d datagrams in one step", ep.sysid, limit)
        return n

    def _serve_control(
        self, control: socket.socket, clock: ManualClock, until: float | None
    ) -> None:
        for _ in range(64):
            try:
                data, peer = control.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                log.debug("control recv failed: %s", exc)
                return
            reply = self._control(data, peer, clock, until)
            try:
                control.sendto(reply, peer)
            except OSError as exc:
                log.debug("control reply to %s failed: %s", peer, exc)
            if not self._running:
                return

    def _control(
        self, data: bytes, peer: Address, clock: ManualClock, until: float | None
    ) -> bytes:
        try:
            command = parse_control(data, clock.now())
        except ControlError as exc:
            self.counters["control_errors"] += 1
            log.warning("lockstep: refused a datagram from %s:%d: %s", peer[0], peer[1], exc)
            return error_reply(exc)
        if isinstance(command, Stop):
            log.info("lockstep: STOP at t=%g", clock.now())
            self._running = False
            return BYE
        dt = self.sim.fleet.dt
        if not self._warned_dt and abs(command.t / dt - round(command.t / dt)) > 1e-6:
            self._warned_dt = True
            log.warning(
                "lockstep: STEP %s is not a multiple of --dt %g; the physics runs whole steps"
                " and stops at the last one before it (warned once)",
                command.text,
                dt,
            )
        self.step_to(command.t)
        if until is not None and command.t + DUE_EPSILON >= until:
            log.info("lockstep: --duration %g reached", until)
            self._running = False
        return done_reply(command)
