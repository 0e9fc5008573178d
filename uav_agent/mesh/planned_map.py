"""What a node knows of every UAV's next waypoint, from Hellos and planned-points shares.

The gossip BS-connectivity rule of BS-CAP (``mobility.connectivity: gossip``) asks the
published question, "is this candidate in the BS's component of the graph of next
waypoints?", of this map instead of ground truth. A Hello is a report of its sender's next
waypoint made now; a share (:mod:`uav_agent.mesh.planned_points`) relays reports with their
ages. The youngest report per node wins, and a report older than ``max_age_s`` is forgotten:
a UAV that left, died or has not been heard of lately drops out of the picture instead of
anchoring a connection that no longer exists.

Sans-IO: fed ``(now, packet)``, read at ``now``; the receiver's clock only (ages travel, not
times, so no clock is shared).
"""

from __future__ import annotations

from uav_agent.mesh.hello import Hello
from uav_agent.mesh.planned_points import (
    AGE_STEP_S,
    MAX_AGE_CODE,
    MAX_ENTRIES,
    PlannedPoint,
    PlannedPointsShare,
    age_code,
)
from uav_agent.mobility.grid import Cell

__all__ = ["PlannedMap"]


class PlannedMap:
    """The youngest report of each other node's next-waypoint cell, by node id."""

    __slots__ = ("_born", "_cells", "_max_age_s", "_own_id")

    def __init__(self, own_id: int, max_age_s: float) -> None:
        if not 0.0 < max_age_s <= MAX_AGE_CODE * AGE_STEP_S:
            raise ValueError(f"PlannedMap: max_age_s {max_age_s} out of (0, 25.5] s")
        self._own_id = own_id
        self._max_age_s = max_age_s
        self._cells: dict[int, Cell] = {}
        self._born: dict[int, float] = {}

    @property
    def max_age_s(self) -> float:
        return self._max_age_s

    def _report(self, node: int, cell: Cell, born: float) -> bool:
        """Take the report if it is the youngest; whether it told something new (a node
        not held, or a changed cell): news worth passing on before the next period."""
        if node == self._own_id:
            return False  # a node knows its own plan better than any report of it
        if born > self._born.get(node, -float("inf")):
            news = self._cells.get(node) != cell
            self._cells[node] = cell
            self._born[node] = born
            return news
        return False

    def on_hello(self, now: float, hello: Hello) -> bool:
        """Its sender's next waypoint, reported now (a Hello without one says nothing);
        whether that was news."""
        if hello.next_waypoint_cell is None:
            return False
        return self._report(hello.node_id, hello.next_waypoint_cell, now)

    def on_share(self, now: float, share: PlannedPointsShare) -> bool:
        """Every report a share relays, each as old as it says; whether any was news."""
        news = False
        for e in share.entries:
            news |= self._report(e.node_id, e.cell, now - e.age_s)
        return news

    def _prune(self, now: float) -> None:
        oldest = now - self._max_age_s
        stale = [n for n, born in self._born.items() if born < oldest]
        for n in stale:
            del self._cells[n], self._born[n]

    def cells(self, now: float) -> dict[int, Cell]:
        """The next-waypoint cell of every node reported within ``max_age_s``, by node id."""
        self._prune(now)
        return dict(self._cells)

    def share(self, now: float, own_cell: Cell | None) -> PlannedPointsShare:
        """The share this node sends now: its own cell (age 0) and every live report, the
        youngest first when more than a share holds, in increasing node id."""
        self._prune(now)
        entries = [
            PlannedPoint(n, self._cells[n], age_code(max(0.0, now - born)))
            for n, born in self._born.items()
        ]
        if own_cell is not None:
            entries.append(PlannedPoint(self._own_id, own_cell, 0))
        if len(entries) > MAX_ENTRIES:
            entries.sort(key=lambda e: (e.age_code, e.node_id))
            del entries[MAX_ENTRIES:]
        entries.sort(key=lambda e: e.node_id)
        return PlannedPointsShare(self._own_id, tuple(entries))

    def __len__(self) -> int:
        return len(self._cells)
