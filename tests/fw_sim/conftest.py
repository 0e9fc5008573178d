"""Fixtures: a real fw_sim host on loopback UDP, served from a thread, and clients for it."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import pytest

from fw_sim.clock import ScaledClock
from fw_sim.gcs_client import GcsClient
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import UdpHost


@dataclasses.dataclass
class RunningSim:
    sim: Simulation
    host: UdpHost
    thread: threading.Thread

    def url(self, k: int = 0) -> str:
        return f"udpout:127.0.0.1:{self.host.ports[k]}"

    def client(self, k: int = 0, **kwargs: Any) -> GcsClient:
        return GcsClient(self.url(k), **kwargs)


@contextmanager
def running_sim(config: SimConfig) -> Iterator[RunningSim]:
    clock = ScaledClock(config.speedup)
    sim = Simulation(config, unix_time_at_start=time.time())
    host = UdpHost(sim, clock, base_port=0)
    thread = threading.Thread(target=host.run, daemon=True)
    thread.start()
    try:
        yield RunningSim(sim, host, thread)
    finally:
        host.stop()
        thread.join(timeout=10)
        host.close()


SimFactory = Callable[..., RunningSim]


@pytest.fixture
def sim_factory() -> Iterator[SimFactory]:
    """Start hosts from SimConfig keyword arguments; all are stopped after the test."""
    with ExitStack() as stack:

        def make(**kwargs: Any) -> RunningSim:
            return stack.enter_context(running_sim(SimConfig(**kwargs)))

        yield make
