"""Replay protection and the accounting of rejected messages.

:class:`ReplayWindow` is the sliding window of IPsec (RFC 4303, section 3.4.3) and DTLS:
the highest counter accepted so far and a bitmap of the ``size`` counters below it, so
frames that arrive reordered within the window are still taken, each at most once.
:class:`StrictCounter` is for an ordered channel (the ground station's run control): only a
counter above the last one accepted is taken. Both are updated only for messages whose tag
verified: a forger cannot move them. Sans-IO, no clock.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping

REJECT_REASONS = ("truncated", "malformed", "bad_mac", "unknown_sender", "replay", "late")
"""Why an authenticated message is dropped; counted as ``auth_<reason>``. ``late``: a mesh
frame of a lockstep run that turns up after the phase it belongs to
(:mod:`uav_agent.sitl.holdback`)."""


class ReplayWindow:
    """One sender's sliding replay window of ``size`` counters."""

    __slots__ = ("_bits", "_mask", "highest", "size")

    def __init__(self, size: int = 1024) -> None:
        if size < 1:
            raise ValueError(f"replay window size {size} must be at least 1")
        self.size = size
        self.highest = -1
        """The highest counter accepted (-1: none yet)."""
        self._bits = 0
        """Bit ``i`` set: counter ``highest - i`` was accepted."""
        self._mask = (1 << size) - 1

    def fresh(self, counter: int) -> bool:
        """Whether ``counter`` would be accepted (not seen, not older than the window)."""
        if counter > self.highest:
            return True
        age = self.highest - counter
        return age < self.size and not (self._bits >> age) & 1

    def accept(self, counter: int) -> bool:
        """Take ``counter`` if it is fresh; False (and nothing changes) if it is a replay."""
        if counter > self.highest:
            shift = counter - self.highest
            self._bits = ((self._bits << shift) | 1) & self._mask if shift < self.size else 1
            self.highest = counter
            return True
        age = self.highest - counter
        if age >= self.size or (self._bits >> age) & 1:
            return False
        self._bits |= 1 << age
        return True


class StrictCounter:
    """An ordered channel's replay guard: each counter must exceed the last accepted."""

    __slots__ = ("last",)

    def __init__(self) -> None:
        self.last = -1

    def fresh(self, counter: int) -> bool:
        return counter > self.last

    def accept(self, counter: int) -> bool:
        if counter <= self.last:
            return False
        self.last = counter
        return True


class Rejections:
    """Counts rejected messages as ``auth_<reason>`` in ``counters`` and logs a line at
    the 1st, 10th, 100th... of each reason: an outsider flooding the mesh cannot flood the
    log, and the count needs no clock."""

    def __init__(self, counters: Counter[str], logger: logging.Logger, who: str) -> None:
        self.counters = counters
        self._log = logger
        self._who = who
        self._next: dict[str, int] = {}

    def reject(self, reason: str, detail: str) -> None:
        key = f"auth_{reason}"
        self.counters[key] += 1
        n = self.counters[key]
        if n >= self._next.get(reason, 1):
            self._next[reason] = 10 * n
            self._log.warning(
                "%s: dropped an unauthenticated message (%s, %d so far): %s",
                self._who,
                reason.replace("_", " "),
                n,
                detail,
            )


def auth_rejected(counters: Mapping[str, int]) -> int:
    """Messages dropped for authentication or replay in ``counters``: every key ending in
    ``auth_<reason>``, whatever prefix names the receiver (``mesh_``, ``sync_``...)."""
    suffixes = tuple(f"auth_{r}" for r in REJECT_REASONS)
    return sum(int(v) for k, v in counters.items() if k.endswith(suffixes))
