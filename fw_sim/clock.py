"""Clocks that adapters read simulated time from.

The sans-IO cores never read a clock: they are handed ``now``. Adapters (the UDP host, later the
lockstep driver of a SITL run) own a clock and translate simulated deadlines into how long to
wait in real time.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """Simulated time in seconds since the start of the run."""

    def now(self) -> float: ...

    def wall_delay(self, deadline: float) -> float | None:
        """Real seconds to wait until simulated ``deadline`` (None: only an event can advance)."""
        ...


class ScaledClock:
    """Simulated time runs ``speedup`` times faster than the monotonic wall clock."""

    def __init__(self, speedup: float = 1.0, *, start: float = 0.0) -> None:
        if speedup <= 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.speedup = speedup
        self._start = start
        self._wall0 = time.monotonic()

    def now(self) -> float:
        return self._start + (time.monotonic() - self._wall0) * self.speedup

    def wall_delay(self, deadline: float) -> float | None:
        return max(0.0, (deadline - self.now()) / self.speedup)

    def slip_to(self, t: float) -> None:
        """Make simulated time ``t`` now: a process that cannot keep up lets time slip rather
        than fall ever further behind (and spend ever longer catching up)."""
        self._start = t
        self._wall0 = time.monotonic()

    def set_speedup(self, speedup: float) -> None:
        """Change the rate without a jump in simulated time (SIM_SPEEDUP may be set live)."""
        if speedup <= 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        t = self.now()
        self._start = t
        self._wall0 = time.monotonic()
        self.speedup = speedup


class ManualClock:
    """A clock advanced by hand: tests, and the lockstep driver of a SITL run."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = start

    def now(self) -> float:
        return self._t

    def advance_to(self, t: float) -> None:
        if t < self._t:
            raise ValueError(f"time cannot go back: {t} < {self._t}")
        self._t = t

    def wall_delay(self, deadline: float) -> float | None:
        return 0.0 if deadline <= self._t else None
