"""Constant-bit-rate traffic: a target UAV's data stream, as bursts.

Packet ``k`` of a flow is generated at ``start_s + k * interval_s`` with
``interval_s = packet_bytes * 8 / rate_bps``. :meth:`CbrSource.generate` finds the first
index not yet due by integer search on ``k`` against that formula, never by adding
intervals: the count at any time is exactly the number of ``k`` with a generation time
before it, however long the run (a clock advanced by ``+= interval_s`` carries the rounding
of every addition, ~1e-7 s after the 500 000 packets of 3000 s at 2 Mbit/s, enough to move
a packet across a tick and make counts depend on the tick pattern).
"""

from __future__ import annotations

import math

from uav_agent.radio.burst import DataBurst


class CbrSource:
    """The packets of flow ``flow_id``: ``rate_bps`` in ``packet_bytes`` packets from
    ``start_s`` on, each living ``ttl_s``. ``first_seq`` numbers the first packet (a flow
    that changes rate continues its numbering in a new source)."""

    def __init__(
        self,
        flow_id: int,
        rate_bps: float,
        packet_bytes: int,
        ttl_s: float,
        start_s: float,
        *,
        first_seq: int = 0,
    ) -> None:
        if not (rate_bps > 0 and packet_bytes >= 1 and ttl_s > 0 and math.isfinite(start_s)):
            raise ValueError(
                f"CbrSource: need rate > 0, packet_bytes >= 1, ttl > 0, finite start: "
                f"{rate_bps=}, {packet_bytes=}, {ttl_s=}, {start_s=}"
            )
        self.flow_id = flow_id
        self.rate_bps = rate_bps
        self.packet_bytes = packet_bytes
        self.ttl_s = ttl_s
        self.start_s = start_s
        self.first_seq = first_seq
        self.interval_s = packet_bytes * 8 / rate_bps
        self._next = 0  # index (from this source's start) of the first packet not yet out

    @property
    def generated(self) -> int:
        """Packets generated so far by this source."""
        return self._next

    @property
    def next_seq(self) -> int:
        """Sequence number of the next packet this source will generate."""
        return self.first_seq + self._next

    def gen_time_s(self, k: int) -> float:
        """Generation time of this source's packet ``k`` (counted from its start)."""
        return self.start_s + k * self.interval_s

    def due_before(self, now: float) -> int:
        """Number of packets generated before ``now`` (``gen_time_s(k) < now``)."""
        if now <= self.start_s:
            return 0
        k = max(math.ceil((now - self.start_s) / self.interval_s), 0)
        while k > 0 and self.gen_time_s(k - 1) >= now:
            k -= 1
        while self.gen_time_s(k) < now:
            k += 1
        return k

    def generate(self, now: float) -> DataBurst | None:
        """The packets generated in ``[previous now, now)`` (from ``start_s`` on the first
        call), or None if there are none; a ``now`` earlier than before yields None."""
        due = self.due_before(now)
        if due <= self._next:
            return None
        first = self._next
        self._next = due
        return DataBurst(
            self.flow_id,
            self.first_seq + first,
            due - first,
            self.gen_time_s(first),
            self.interval_s,
            self.ttl_s,
        )
