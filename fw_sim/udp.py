"""The UDP adapter: one socket per vehicle, a selector, and a clock. All I/O lives here.

Vehicle i listens on ``base_port + 10 * i`` (ArduPilot's SITL layout) and answers whoever
talks to it, as an ArduPilot UDP server port does; ``--gcs`` addresses get the stream pushed
without asking (QGroundControl listens on 14550). Simulated time comes from a ``Clock``.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import selectors
import socket
from collections.abc import Callable, Sequence
from typing import cast

from fw_sim.clock import Clock
from fw_sim.simulation import Simulation

log = logging.getLogger(__name__)

Address = tuple[str, int]


class PortInUseError(OSError):
    pass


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
        self._running = False
        try:
            for k, ep in enumerate(sim.endpoints):
                port = base_port + port_step * k
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    sock.bind((bind_host, port))
                except OSError as exc:
                    sock.close()
                    if exc.errno == errno.EADDRINUSE:
                        raise PortInUseError(
                            exc.errno,
                            f"UDP port {bind_host}:{port} (vehicle {ep.sysid}) is "
                            "already in use; choose another --base-port",
                        ) from None
                    raise
                sock.setblocking(False)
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
                sock = self.sockets[k]
                ep = sim.endpoints[k]
                for _ in range(64):  # bounded: a flood cannot starve the other vehicles
                    try:
                        data, peer = sock.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError as exc:
                        log.debug("recv failed: %s", exc)
                        break
                    ep.receive_datagram(data, peer, sim.time)
                self._flush(k, sim.time)
