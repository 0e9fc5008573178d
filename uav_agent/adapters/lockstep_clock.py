"""The run clock of a lockstep agent: wall time while it connects, then the phases' time."""

from __future__ import annotations

import time


class LockstepClock:
    """Before :meth:`set` is first called, time runs with the wall clock from
    ``-connect_budget_s`` and stops at 0 (so the connection's deadlines all lie before the
    run); afterwards it is the time of the latest phase and never goes back."""

    def __init__(self, connect_budget_s: float) -> None:
        self._budget = float(connect_budget_s)
        self._wall0 = time.monotonic()
        self._t: float | None = None

    def now(self) -> float:
        if self._t is None:
            return min(0.0, -self._budget + (time.monotonic() - self._wall0))
        return self._t

    def set(self, t: float) -> None:
        if self._t is None or t > self._t:
            self._t = t

    @property
    def started(self) -> bool:
        return self._t is not None
