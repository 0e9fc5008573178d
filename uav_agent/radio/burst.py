"""A data burst: a run of consecutive constant-bit-rate packets of one flow, moved as one.

The engine moves data in bursts for speed, yet every packet stays individually accounted
for: packet ``k`` of a burst (``0 <= k < count``) has sequence number ``first_seq + k``,
was generated at ``gen_time_s + k * interval_s`` and expires at that time plus ``ttl_s``.
Splitting a burst (:meth:`split`) never creates or loses a packet, so counts are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from uav_agent.values import unchecked_builder


@dataclass(frozen=True, slots=True)
class DataBurst:
    """``count`` packets of flow ``flow_id`` (the flow's source node id), generated every
    ``interval_s`` from ``gen_time_s`` on, each living ``ttl_s`` after its generation;
    ``hops`` counts the links this burst has crossed so far."""

    flow_id: int
    first_seq: int
    count: int
    gen_time_s: float
    interval_s: float
    ttl_s: float
    hops: int = 0

    def __post_init__(self) -> None:
        if self.count < 1 or self.interval_s < 0 or self.ttl_s <= 0:
            raise ValueError(f"DataBurst: need count >= 1, interval >= 0, ttl > 0: {self}")

    @property
    def first_deadline_s(self) -> float:
        """Expiry time of the burst's first (oldest, most urgent) packet."""
        return self.gen_time_s + self.ttl_s

    @property
    def last_gen_time_s(self) -> float:
        return self.gen_time_s + (self.count - 1) * self.interval_s

    def deadline_s(self, k: int) -> float:
        return self.gen_time_s + k * self.interval_s + self.ttl_s

    def expired_count(self, now: float) -> int:
        """How many leading packets are past their deadline at ``now`` (deadline < now)."""
        if self.first_deadline_s >= now:
            return 0
        if self.interval_s == 0:
            return self.count
        # Packets k with gen + k * interval + ttl < now.
        k = math.ceil((now - self.first_deadline_s) / self.interval_s)
        while k > 0 and self.deadline_s(k - 1) >= now:
            k -= 1
        while k < self.count and self.deadline_s(k) < now:
            k += 1
        return min(k, self.count)

    def split(self, k: int) -> tuple[DataBurst | None, DataBurst | None]:
        """The first ``k`` packets and the rest (None for an empty part)."""
        if k <= 0:
            return None, self
        if k >= self.count:
            return self, None
        # Both parts hold at least one packet of a valid burst: no check to repeat.
        head = _unchecked(
            self.flow_id, self.first_seq, k, self.gen_time_s, self.interval_s, self.ttl_s, self.hops
        )
        tail = _unchecked(
            self.flow_id,
            self.first_seq + k,
            self.count - k,
            self.gen_time_s + k * self.interval_s,
            self.interval_s,
            self.ttl_s,
            self.hops,
        )
        return head, tail

    def hopped(self) -> DataBurst:
        """The same packets one link further."""
        return _unchecked(
            self.flow_id,
            self.first_seq,
            self.count,
            self.gen_time_s,
            self.interval_s,
            self.ttl_s,
            self.hops + 1,
        )

    # --- additions: exact packet-level queries used by the queue and the ledger ----------

    def gen_time_at(self, k: int) -> float:
        """Generation time of packet ``k`` (the same formula as :meth:`deadline_s`)."""
        return self.gen_time_s + k * self.interval_s

    @property
    def last_seq(self) -> int:
        return self.first_seq + self.count - 1

    def count_deadline_at_most(self, t: float) -> int:
        """How many leading packets have a deadline ``<= t``."""
        if self.deadline_s(self.count - 1) <= t:
            return self.count
        # deadline <= t  <=>  deadline < nextafter(t, +inf), exactly, for finite t.
        return self.expired_count(math.nextafter(t, math.inf))

    def count_generated_before(self, t: float) -> int:
        """How many leading packets were generated before ``t`` (``gen_time_at(k) < t``).

        Exact against :meth:`gen_time_at`: the float estimate only seeds a search that
        compares the very values :meth:`gen_time_at` returns, so a packet generated at
        exactly ``t`` is never counted and one an ulp before always is.
        """
        if self.gen_time_s >= t:
            return 0
        if self.last_gen_time_s < t:
            return self.count
        # Here interval > 0 (else gen == last_gen) and 0 < k < count.
        k = min(max(math.ceil((t - self.gen_time_s) / self.interval_s), 1), self.count - 1)
        while k > 0 and self.gen_time_at(k - 1) >= t:
            k -= 1
        while k < self.count and self.gen_time_at(k) < t:
            k += 1
        return k

    def join(self, other: DataBurst) -> DataBurst | None:
        """``self`` and ``other`` as one burst when ``other`` continues ``self`` exactly
        (same flow, interval, TTL and hops, the next sequence number, and the generation
        time ``self`` predicts for it, bit for bit); None otherwise.

        Joining never changes a count; the joined burst's later packets are timed from
        ``self``'s first packet, which can move their float generation times by an ulp
        (the same rounding :meth:`split` has), never by more.
        """
        if (
            other.flow_id != self.flow_id
            or other.first_seq != self.first_seq + self.count
            or other.interval_s != self.interval_s
            or other.ttl_s != self.ttl_s
            or other.hops != self.hops
            or other.gen_time_s != self.gen_time_at(self.count)
        ):
            return None
        return _unchecked(
            self.flow_id,
            self.first_seq,
            self.count + other.count,
            self.gen_time_s,
            self.interval_s,
            self.ttl_s,
            self.hops,
        )


_unchecked = unchecked_builder(DataBurst)
"""A burst derived from a valid one (one hop further, a part of it, two joined), built
without ``__post_init__``'s check, which such values pass by construction: every data
burst forwarded makes one, and the frozen dataclass's own constructor was a twentieth of a
routing run."""
