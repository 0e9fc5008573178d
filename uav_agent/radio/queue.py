"""The MAC transmit queue: earliest deadline first over bursts (or exactly per packet).

The queue stores :class:`~uav_agent.radio.burst.DataBurst` runs. By default it serves them
by the deadline of their head packet, each burst whole (split only where the slots run
out): burst-granular EDF. With ``packet_exact=True`` it serves packets in the exact order a
per-packet queue would: by ``(deadline, flow_id, seq)``.

Why burst-granular is the default: flows that share a relay arrive interleaved, and exact
EDF would cut their bursts into single packets, so a shared route would cost the engine one
object per packet (hundreds a second per flow). Serving a burst whole moves a packet by at
most the span of the bursts ahead of it (one MAC frame of generation, 100 ms by default),
against a 3 s TTL; the counts stay exact either way.

Exact mode: Every flow has its
own heap keyed by the head packet's key; a pop takes the best head, and from its burst the
packets whose keys precede the next-best head (at least one), splitting the burst there. The
tail goes back to its heap. Since the packets of one burst have non-decreasing deadlines and
increasing sequence numbers, those packets are a prefix of the burst, so one split suffices.

Per-flow heaps (rather than one heap) let a pop skip the flows without a next hop at the
cost of one ``eligible`` call per flow, however many of their bursts are queued: a relay
holds up to a TTL's worth of a route-less flow while it serves the others.

Capacity is counted in packets. A push that would overflow it keeps the burst's oldest
packets and refuses the newest ones (tail drop).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable

from uav_agent.radio.burst import DataBurst

# (head deadline, flow_id, head seq, insertion number, arrival time, burst): the first
# three are the EDF key of the burst's head packet; the insertion number keeps the order
# total and deterministic without ever comparing bursts (or arrival times).
_Entry = tuple[float, int, int, int, float, DataBurst]


class TxQueue:
    """A node's MAC queue of data packets, served earliest deadline first."""

    def __init__(self, limit_packets: int, *, packet_exact: bool = False) -> None:
        if limit_packets < 0:
            raise ValueError(f"TxQueue: limit_packets must be >= 0, got {limit_packets}")
        self.limit_packets = limit_packets
        self.packet_exact = packet_exact
        self._heaps: dict[int, list[_Entry]] = {}
        self._packets: dict[int, int] = {}
        self._len = 0
        self._bursts = 0
        self._order = itertools.count()

    # --- queries ----------------------------------------------------------------------

    def __len__(self) -> int:
        return self._len

    def bursts(self) -> int:
        return self._bursts

    def packets_of(self, flow_id: int) -> int:
        return self._packets.get(flow_id, 0)

    def flows(self) -> list[int]:
        """Flows with packets queued, sorted."""
        return sorted(self._heaps)

    def next_deadline(self) -> float | None:
        """Deadline of the most urgent queued packet (None when empty): the time after
        which :meth:`expire` has work to do."""
        return min((h[0][0] for h in self._heaps.values()), default=None)

    def due_split(self, class_s: float) -> list[tuple[int, int]]:
        """The queued packets by deadline class: ``(c, n)`` pairs, ``c`` ascending, ``n``
        packets with ``floor(deadline / class_s) == c``. What a node announces with its
        demand, so that a frame's shares can go earliest deadline first across nodes."""
        if not class_s > 0:
            raise ValueError(f"TxQueue.due_split: class_s must be > 0, got {class_s}")
        counts: dict[int, int] = {}
        for heap in self._heaps.values():
            for entry in heap:
                _count_classes(entry[5], class_s, counts)
        return sorted(counts.items())

    # --- updates ----------------------------------------------------------------------

    def push(self, burst: DataBurst, now: float = 0.0) -> DataBurst | None:
        """Enqueue ``burst``, arrived at ``now``; return the newest packets that do not fit
        (None if all fit)."""
        room = self.limit_packets - self._len
        if room <= 0:
            return burst
        kept, refused = burst.split(room)
        if kept is not None:
            self._insert(kept, now)
        return refused

    def expire(self, now: float) -> list[DataBurst]:
        """Remove and return every packet whose deadline is ``< now``."""
        out: list[DataBurst] = []
        for flow_id in sorted(self._heaps):
            # Heads are the earliest deadline of their burst, so once the best head is
            # alive, every packet of the flow is. (The heap is looked up each time: taking
            # its last burst deletes it and re-inserting the live part makes a new one.)
            while (heap := self._heaps.get(flow_id)) and heap[0][0] < now:
                burst, arrived = self._take_root(flow_id)
                dead, alive = burst.split(burst.expired_count(now))
                if alive is not None:
                    self._insert(alive, arrived)
                if dead is not None:
                    out.append(dead)
        return out

    def drop_held(self, now: float, max_hold_s: float) -> list[DataBurst]:
        """Remove and return the bursts at the head of their flow that arrived before
        ``now - max_hold_s`` (head drop: the overload remedy of ``docs/radio.md``).

        Only heads are checked: a flow's packets reach a node in deadline order along its
        route, so its head is its oldest arrival (after a route change, a later arrival
        can sit ahead of an older one for a moment and shield it until it leaves).
        """
        out: list[DataBurst] = []
        horizon = now - max_hold_s
        for flow_id in sorted(self._heaps):
            while (heap := self._heaps.get(flow_id)) and heap[0][4] < horizon:
                out.append(self._take_root(flow_id)[0])
        return out

    def pop(self, n: int, eligible: Callable[[int], bool]) -> list[DataBurst]:
        """Remove and return up to ``n`` packets, in EDF order, from the flows for which
        ``eligible(flow_id)`` is true (called once per queued flow); other flows' bursts
        stay queued untouched."""
        if n <= 0:
            return []
        flows = [f for f in sorted(self._heaps) if eligible(f)]
        # When the slots cannot take every eligible packet, which ones leave matters: serve
        # them in exact EDF order. Whole bursts would hand every deadline tie to the lower
        # flow id, burst after burst, and with the hold limit the other flow's tail is
        # then dropped frame after frame (two flows merging at a relay: 90 % / 10 %).
        exact = self.packet_exact or sum(self._packets[f] for f in flows) > n
        out: list[DataBurst] = []
        while n > 0 and flows:
            best = min(flows, key=lambda f: self._heaps[f][0][:3])
            burst, arrived = self._take_root(best)
            rival = self._best_head(flows) if exact else None
            take = burst.count if rival is None else self._count_before(burst, rival)
            head, tail = burst.split(min(take, n))
            if tail is not None:
                self._insert(tail, arrived)
            if best not in self._heaps:
                flows.remove(best)
            assert head is not None  # take >= 1 and n >= 1
            out.append(head)
            n -= head.count
        return out

    def peek(self) -> list[DataBurst]:
        """Everything queued, in EDF order of the bursts' heads, left in place."""
        return [e[5] for e in sorted(e for heap in self._heaps.values() for e in heap)]

    def drain(self) -> list[DataBurst]:
        """Remove and return everything, in EDF order of the bursts' heads."""
        entries = sorted(e for heap in self._heaps.values() for e in heap)
        self._heaps.clear()
        self._packets.clear()
        self._len = 0
        self._bursts = 0
        return [e[5] for e in entries]

    # --- internals --------------------------------------------------------------------

    def _insert(self, burst: DataBurst, arrived: float) -> None:
        entry = (
            burst.first_deadline_s,
            burst.flow_id,
            burst.first_seq,
            next(self._order),
            arrived,
            burst,
        )
        heapq.heappush(self._heaps.setdefault(burst.flow_id, []), entry)
        self._packets[burst.flow_id] = self._packets.get(burst.flow_id, 0) + burst.count
        self._len += burst.count
        self._bursts += 1

    def _take_root(self, flow_id: int) -> tuple[DataBurst, float]:
        """Pop the head burst of ``flow_id`` and its arrival time."""
        heap = self._heaps[flow_id]
        entry = heapq.heappop(heap)
        burst, arrived = entry[5], entry[4]
        if not heap:
            del self._heaps[flow_id]
        left = self._packets[flow_id] - burst.count
        if left:
            self._packets[flow_id] = left
        else:
            del self._packets[flow_id]
        self._len -= burst.count
        self._bursts -= 1
        return burst, arrived

    def _best_head(self, flows: list[int]) -> tuple[float, int, int] | None:
        heads = [self._heaps[f][0][:3] for f in flows if f in self._heaps]
        return min(heads, default=None)

    @staticmethod
    def _count_before(burst: DataBurst, rival: tuple[float, int, int]) -> int:
        """How many leading packets of ``burst`` have an EDF key below ``rival`` (>= 1:
        the burst's head was the best)."""
        deadline, flow_id, seq = rival
        below = burst.expired_count(deadline)  # deadline < rival's
        at_most = burst.count_deadline_at_most(deadline)
        if at_most > below:  # packets [below, at_most) tie on the deadline
            if burst.flow_id < flow_id:
                below = at_most
            elif burst.flow_id == flow_id:
                below = min(max(seq - burst.first_seq, below), at_most)
        return max(below, 1)


def _count_classes(burst: DataBurst, class_s: float, counts: dict[int, int]) -> None:
    """Add ``burst``'s packets to ``counts`` by ``floor(deadline / class_s)``; a burst's
    deadlines rise by ``interval_s`` a packet, so each class is one run of ``k``."""
    d0 = burst.first_deadline_s
    c = math.floor(d0 / class_s)
    if burst.interval_s == 0 or burst.count == 1:
        counts[c] = counts.get(c, 0) + burst.count
        return
    k = 0
    while k < burst.count:
        # Packets k.. with deadline below the next class's start; at least one (k's own).
        end = math.ceil(((c + 1) * class_s - d0) / burst.interval_s)
        end = min(burst.count, max(k + 1, end))
        while end > k + 1 and math.floor(burst.deadline_s(end - 1) / class_s) > c:
            end -= 1
        while end < burst.count and math.floor(burst.deadline_s(end) / class_s) <= c:
            end += 1
        counts[c] = counts.get(c, 0) + (end - k)
        k = end
        if k < burst.count:
            c = math.floor(burst.deadline_s(k) / class_s)
