"""The engine's stand-in for the radio: a frame reaches exactly the live nodes within R.

Ground truth lives here, and only here (with the metrics): the true positions at the time of
sending gate delivery. Receivers come from Verlet neighbour lists (the molecular-dynamics
device): every node's candidates within ``R + skin``, found with the spatial hash
(``gcs.spatial.pairs_within``), are kept until some live node has moved more than half the
skin since they were drawn up; until then no pair can have come within R without being a
candidate. Each frame's receivers are its sender's candidates within R at the positions of
this instant, by the same squared-distance test as the hash's, in node order so a run is
reproducible.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from gcs.spatial import pairs_within

SKIN_FRACTION = 0.2
"""Skin of the neighbour lists as a fraction of R. A thicker skin means fewer rebuilds but
more candidates per query; at 20-40 m/s and R = 1 km, 0.2 R rebuilds every 2.5-5 s."""


class RangeGate:
    """Who hears a frame sent now, for an engine whose node positions move in place.

    ``positions`` and ``alive`` are the engine's arrays, read at each query (never copied
    except to remember where the lists were drawn up). Call :meth:`new_instant` whenever
    they change; the receivers of a sender are then worked out once per instant however
    many frames it sends.
    """

    __slots__ = (
        "_alive",
        "_built_at",
        "_candidates",
        "_checked",
        "_half_skin2",
        "_list_radius",
        "_positions",
        "_r2",
        "_receivers",
        "_scratch",
        "rebuilds",
    )

    def __init__(
        self,
        positions: npt.NDArray[np.float64],
        alive: npt.NDArray[np.bool_],
        radius: float,
        skin: float | None = None,
    ) -> None:
        r = float(radius)
        s = SKIN_FRACTION * r if skin is None else float(skin)
        if not (np.isfinite(r) and r > 0.0 and np.isfinite(s) and s >= 0.0):
            raise ValueError(f"RangeGate: radius {radius!r} and skin {skin!r} must be > 0, >= 0")
        self._positions = positions
        self._alive = alive
        self._r2 = r * r
        self._list_radius = r + s
        self._half_skin2 = (0.5 * s) ** 2
        self._built_at: npt.NDArray[np.float64] | None = None
        self._scratch = np.empty(0)
        self._candidates: list[npt.NDArray[np.intp]] = []
        self._receivers: dict[int, list[int]] = {}
        self._checked = False
        self.rebuilds = 0
        """How many times the lists were drawn up (for tests and benchmarks)."""

    def new_instant(self) -> None:
        """Positions or liveness have changed: forget this instant's answers."""
        self._receivers.clear()
        self._checked = False

    def receivers(self, sender: int) -> list[int]:
        """The live nodes other than ``sender`` within R of it, ascending."""
        got = self._receivers.get(sender)
        if got is None:
            self.prepare((sender,))
            got = self._receivers[sender]
        return got

    def prepare(self, senders: Iterable[int]) -> None:
        """Work out the receivers of all ``senders`` at once."""
        todo = sorted({k for k in senders if k not in self._receivers})
        if not todo:
            return
        if not self._checked:
            self._check_lists()
        pos = self._positions
        alive = self._alive
        lists = [self._candidates[k] for k in todo]
        counts = [len(c) for c in lists]
        cand = np.concatenate(lists)
        # Row k of ``origin`` is the position of the sender whose candidate cand[k] is.
        origin = np.repeat(pos[todo], counts, axis=0)
        d = pos[cand] - origin
        close = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= self._r2
        close &= alive[cand]
        found = cand.tolist()
        flags = close.tolist()
        at = 0
        for sender, n in zip(todo, counts, strict=True):
            self._receivers[sender] = [found[m] for m in range(at, at + n) if flags[m]]
            at += n

    def _check_lists(self) -> None:
        """Draw the lists up again if some live node has moved more than half the skin."""
        self._checked = True
        built = self._built_at
        if built is not None and built.shape == self._positions.shape:
            # The largest squared step along an axis bounds the distance moved (squared) to
            # within a factor 2: a cheap test, that at worst rebuilds a little early. Dead
            # nodes stay put, so they trigger at most one rebuild.
            moved = self._scratch
            np.subtract(self._positions, built, out=moved)
            np.multiply(moved, moved, out=moved)
            if 2.0 * float(moved.max()) <= self._half_skin2:
                return
        self._build()

    def _build(self) -> None:
        n = len(self._positions)
        i, j = pairs_within(self._positions, self._list_radius, self._alive)
        # Both directions, sorted by (node, candidate): each node's candidates ascending.
        src = np.concatenate([i, j])
        dst = np.concatenate([j, i])
        order = np.lexsort((dst, src))
        src, dst = src[order], dst[order]
        bounds = np.searchsorted(src, np.arange(n + 1)).tolist()
        self._candidates = [dst[bounds[k] : bounds[k + 1]] for k in range(n)]
        self._built_at = self._positions.copy()
        self._scratch = np.empty_like(self._built_at)
        self.rebuilds += 1
