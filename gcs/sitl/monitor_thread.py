"""The telemetry monitor on a thread of its own, so its parsing overlaps the phases.

The ground station spends most of a phase waiting for the agents' answers; parsing every
vehicle's MAVLink stream (and writing the tlogs) in that idle time takes it off the run's
critical path. Whoever needs the ground truth of a tick calls :meth:`positions_at`, which
first reads whatever is still waiting on the socket (fw-sim sent a tick's telemetry before it
answered DONE, so after that read the monitor holds the tick: nothing depends on how far the
thread had got).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.sitl.telemetry import TelemetryMonitor


class BackgroundMonitor:
    def __init__(self, monitor: TelemetryMonitor) -> None:
        self.monitor = monitor
        self._lock = threading.Lock()
        self._now = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="telemetry-monitor", daemon=True)
        self._thread.start()

    @property
    def address(self) -> tuple[str, int]:
        return self.monitor.address

    @property
    def counters(self) -> Any:
        return self.monitor.counters

    def set_now(self, t: float) -> None:
        """The run time the thread stamps what it reads with (tlog timestamps)."""
        self._now = t

    def _run(self) -> None:
        monitor = self.monitor
        while not self._stop.is_set():
            if monitor.closed:
                return
            if monitor.wait(0.05):
                with self._lock:
                    if not monitor.closed:
                        monitor.poll(self._now)

    def poll(self, t: float) -> None:
        with self._lock:
            self._now = t
            self.monitor.poll(t)

    def positions_at(self, t: float, sysids: Sequence[int]) -> npt.NDArray[np.float64]:
        with self._lock:
            self._now = t
            self.monitor.poll(t)
            return self.monitor.positions(sysids)

    def set_param(self, sysid: int, name: str, value: float) -> bool:
        with self._lock:
            return self.monitor.set_param(sysid, name, value)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            self.monitor.close()
