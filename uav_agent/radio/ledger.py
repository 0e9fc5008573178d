"""The packet ledger: the fate of every data packet, by flow.

Each packet is counted once when generated (:meth:`PacketLedger.generated`) and once when
its fate is settled (:meth:`PacketLedger.settle`): delivered, dropped past its TTL with or
without a route, refused by a full queue, lost on a failed link, or still in flight at the
end of the run. Every count exists twice: over all packets, and over the packets generated
in the metrics window ``[start, end)`` (the paper's PDR counts those). Window membership is
decided per packet from its burst's generation-time formula
(:meth:`~uav_agent.radio.burst.DataBurst.count_generated_before`), in integer counts, so a
packet generated at exactly ``start`` is in and one at exactly ``end`` is out. A time
within :data:`EDGE_EPS_S` (1 ns) below an edge counts as on it, so that float rounding in
generation times never puts one packet on both sides.

Delivered in-window packets also feed the delay statistics: the exact sum (for the mean)
and a histogram of ``delay_bin_s`` bins up to ``max_delay_s`` (for quantiles; longer delays
land in the last bin), and a histogram of hop counts.

Ledgers of several nodes add up with :meth:`PacketLedger.merge`; :meth:`to_dict` /
:meth:`from_dict` carry one across a process boundary as plain JSON values.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_agent.radio.burst import DataBurst

DELIVERED = "delivered"
TTL = "ttl"  # dropped past its TTL while the flow had a route at that node
NO_ROUTE = "no_route"  # dropped past its TTL while the flow had no route there
QUEUE = "queue"  # refused by a full queue (tail drop)
LINK = "link"  # lost in a transmission that was never acknowledged
IN_FLIGHT = "in_flight"  # still queued when the run ended
FATES: tuple[str, ...] = (DELIVERED, TTL, NO_ROUTE, QUEUE, LINK, IN_FLIGHT)
GENERATED = "generated"
_KEYS: tuple[str, ...] = (GENERATED, *FATES)

#: A time less than this far below an edge (window start or end, delay bin edge) counts as
#: on the edge. Float generation times carry rounding: a split re-bases a burst on its
#: tail's first packet, one rounding (~2e-13 s at 3000 s) per split, so two bursts holding
#: the same packet can disagree in the last bits. Times on a round lattice (frame-aligned
#: starts, 6 ms intervals, window edge 1000 s) land exactly on edges in real arithmetic, so
#: without the slack the same packet could be in the window when generated and out when
#: settled. 1 ns is far above the rounding and far below any packet interval or delay bin.
EDGE_EPS_S = 1e-9

#: Delivered bursts up to this many packets are binned in a Python loop, larger ones in numpy.
SMALL_BURST = 16


def _zero_counts() -> dict[str, int]:
    return dict.fromkeys(_KEYS, 0)


@dataclass(slots=True)
class _FlowTally:
    """Mutable per-flow accumulator (private: the ledger is the only writer)."""

    bins: int
    window: dict[str, int] = field(default_factory=_zero_counts)
    total: dict[str, int] = field(default_factory=_zero_counts)
    delay_sum_s: float = 0.0
    delay_hist: NDArray[np.int64] = field(init=False)
    hops: Counter[int] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.delay_hist = np.zeros(self.bins, dtype=np.int64)


class PacketLedger:
    """Per-flow packet accounting over a metrics ``window`` ``[start, end)`` seconds."""

    def __init__(
        self, window: tuple[float, float], delay_bin_s: float = 0.001, max_delay_s: float = 10.0
    ) -> None:
        start, end = float(window[0]), float(window[1])
        if not (start <= end and delay_bin_s > 0 and max_delay_s >= delay_bin_s):
            raise ValueError(
                f"PacketLedger: need start <= end and 0 < delay_bin_s <= max_delay_s: "
                f"{window=}, {delay_bin_s=}, {max_delay_s=}"
            )
        self.window = (start, end)
        self.delay_bin_s = float(delay_bin_s)
        self.max_delay_s = float(max_delay_s)
        # max/bin is an integer in intent (10 / 0.001); the slack absorbs its rounding.
        self.bins = max(1, math.ceil(self.max_delay_s / self.delay_bin_s - 1e-9))
        self._flows: dict[int, _FlowTally] = {}

    # --- recording --------------------------------------------------------------------

    def generated(self, burst: DataBurst) -> None:
        """Count the packets of ``burst`` as generated (once, at their source)."""
        tally = self._tally(burst.flow_id)
        lo, hi = self._window_range(burst)
        tally.total[GENERATED] += burst.count
        tally.window[GENERATED] += hi - lo

    def settle(self, fate: str, burst: DataBurst, now: float) -> None:
        """Record ``fate`` for every packet of ``burst`` at time ``now``. For
        :data:`DELIVERED`, ``burst.hops`` must be the links crossed to the destination."""
        if fate not in FATES:
            raise ValueError(f"PacketLedger: unknown fate {fate!r}; expected one of {FATES}")
        tally = self._tally(burst.flow_id)
        lo, hi = self._window_range(burst)
        tally.total[fate] += burst.count
        tally.window[fate] += hi - lo
        if fate == DELIVERED and hi > lo:
            self._record_delays(tally, burst, lo, hi, now)
            tally.hops[burst.hops] += hi - lo

    def merge(self, other: PacketLedger) -> None:
        """Add ``other``'s counts (another node's ledger of the same run) into this one."""
        if (other.window, other.delay_bin_s, other.bins) != (
            self.window,
            self.delay_bin_s,
            self.bins,
        ):
            raise ValueError(
                f"PacketLedger.merge: window/bins differ: {other.window} {other.delay_bin_s} "
                f"{other.bins} vs {self.window} {self.delay_bin_s} {self.bins}"
            )
        for flow_id, theirs in other._flows.items():
            mine = self._tally(flow_id)
            for key in _KEYS:
                mine.window[key] += theirs.window[key]
                mine.total[key] += theirs.total[key]
            mine.delay_sum_s += theirs.delay_sum_s
            mine.delay_hist += theirs.delay_hist
            mine.hops.update(theirs.hops)

    # --- queries ----------------------------------------------------------------------

    def flows(self) -> list[int]:
        return sorted(self._flows)

    def counts(self, flow_id: int, window: bool = True) -> dict[str, int]:
        """``{"generated": n, fate: n, ...}`` for one flow, every key present; in-window
        packets only unless ``window`` is False."""
        tally = self._flows.get(flow_id)
        if tally is None:
            return _zero_counts()
        return dict(tally.window if window else tally.total)

    def totals(self, window: bool = True) -> dict[str, int]:
        """:meth:`counts` summed over all flows."""
        out = _zero_counts()
        for tally in self._flows.values():
            for key, n in (tally.window if window else tally.total).items():
                out[key] += n
        return out

    def pdr(self, flow_id: int | None = None) -> float:
        """In-window delivered / generated (NaN when nothing was generated)."""
        c = self.totals() if flow_id is None else self.counts(flow_id)
        return c[DELIVERED] / c[GENERATED] if c[GENERATED] else math.nan

    def delay_mean_s(self, flow_id: int | None = None) -> float:
        """Mean end-to-end delay of delivered in-window packets (exact, not binned)."""
        tallies = self._select(flow_id)
        n = sum(t.window[DELIVERED] for t in tallies)
        return sum(t.delay_sum_s for t in tallies) / n if n else math.nan

    def delay_quantile_s(self, q: float, flow_id: int | None = None) -> float:
        """Upper edge of the histogram bin holding the ``q``-quantile delay (nearest rank:
        the first bin whose cumulative count reaches ``q`` x delivered, and at least one
        packet); NaN when nothing was delivered."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"delay_quantile_s: q must be in [0, 1], got {q}")
        hist = np.zeros(self.bins, dtype=np.int64)
        for t in self._select(flow_id):
            hist += t.delay_hist
        cum = np.cumsum(hist)
        n = int(cum[-1])
        if n == 0:
            return math.nan
        # The relative slack keeps q * n = 94.99999999999999 (q = 0.95, n = 100) at rank 95.
        rank = max(1.0, q * n * (1.0 - 1e-12))
        i = int(np.searchsorted(cum, rank, side="left"))
        return (i + 1) * self.delay_bin_s

    def hops_mean(self, flow_id: int | None = None) -> float:
        """Mean hop count of delivered in-window packets (NaN when none)."""
        hops: Counter[int] = Counter()
        for t in self._select(flow_id):
            hops.update(t.hops)
        n = sum(hops.values())
        return sum(h * c for h, c in hops.items()) / n if n else math.nan

    def hops_histogram(self, flow_id: int | None = None) -> dict[int, int]:
        """Delivered in-window packets by hop count."""
        hops: Counter[int] = Counter()
        for t in self._select(flow_id):
            hops.update(t.hops)
        return dict(sorted(hops.items()))

    # --- serialisation ----------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values: the histogram is sparse ``[[bin, count], ...]``."""
        flows = []
        for flow_id in self.flows():
            t = self._flows[flow_id]
            nz = np.flatnonzero(t.delay_hist)
            flows.append(
                {
                    "flow_id": flow_id,
                    "window": dict(t.window),
                    "total": dict(t.total),
                    "delay_sum_s": t.delay_sum_s,
                    "delay_hist": [[int(i), int(t.delay_hist[i])] for i in nz],
                    "hops": [[h, n] for h, n in sorted(t.hops.items())],
                }
            )
        return {
            "window": [self.window[0], self.window[1]],
            "delay_bin_s": self.delay_bin_s,
            "max_delay_s": self.max_delay_s,
            "flows": flows,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PacketLedger:
        start, end = d["window"]
        ledger = cls((float(start), float(end)), float(d["delay_bin_s"]), float(d["max_delay_s"]))
        for f in d["flows"]:
            t = ledger._tally(int(f["flow_id"]))
            for key in _KEYS:
                t.window[key] = int(f["window"].get(key, 0))
                t.total[key] = int(f["total"].get(key, 0))
            t.delay_sum_s = float(f["delay_sum_s"])
            for i, n in f["delay_hist"]:
                t.delay_hist[int(i)] = int(n)
            t.hops.update({int(h): int(n) for h, n in f["hops"]})
        return ledger

    # --- internals --------------------------------------------------------------------

    def _tally(self, flow_id: int) -> _FlowTally:
        tally = self._flows.get(flow_id)
        if tally is None:
            tally = self._flows[flow_id] = _FlowTally(self.bins)
        return tally

    def _select(self, flow_id: int | None) -> list[_FlowTally]:
        if flow_id is None:
            return list(self._flows.values())
        tally = self._flows.get(flow_id)
        return [] if tally is None else [tally]

    def _record_delays(
        self, tally: _FlowTally, burst: DataBurst, lo: int, hi: int, now: float
    ) -> None:
        """Add the delays of packets ``[lo, hi)`` of ``burst``, delivered at ``now``; each
        from the same formula as the packet's generation time."""
        last = self.bins - 1
        if hi - lo <= SMALL_BURST:
            # Exact EDF interleaves flows, so most delivered bursts are a packet or a few,
            # where numpy's per-call overhead costs more than the loop.
            hist = tally.delay_hist
            for k in range(lo, hi):
                delay = now - (burst.gen_time_s + k * burst.interval_s)
                tally.delay_sum_s += delay
                hist[min(max(math.floor((delay + EDGE_EPS_S) / self.delay_bin_s), 0), last)] += 1
            return
        gen = burst.gen_time_s + np.arange(lo, hi, dtype=np.float64) * burst.interval_s
        delays = now - gen
        tally.delay_sum_s += float(delays.sum())
        bins = np.floor((delays + EDGE_EPS_S) / self.delay_bin_s)
        idx = np.clip(bins, 0, last).astype(np.int64)
        np.add.at(tally.delay_hist, idx, 1)

    def _window_range(self, burst: DataBurst) -> tuple[int, int]:
        """Indices ``[lo, hi)`` of the burst's packets generated in the window (edges
        moved :data:`EDGE_EPS_S` early: see there)."""
        lo = burst.count_generated_before(self.window[0] - EDGE_EPS_S)
        hi = burst.count_generated_before(self.window[1] - EDGE_EPS_S)
        return lo, max(lo, hi)
