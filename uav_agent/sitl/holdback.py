"""Hold back mesh frames until the phase they belong to: what makes lockstep repeatable.

Nodes run a phase at the same time, so a fast node's frames of phase ``s`` may reach a slow
node before that node has drained its mesh for phase ``s``. The ground station's watermarks
(:attr:`uav_agent.sitl.protocol.Phase.marks`) say how many frames each node had sent when
the phases before ended: a frame is released once its envelope seq is below its sender's
mark. Senders the run does not know (no mark ever) are released at once.
"""

from __future__ import annotations

from collections.abc import Mapping

from uav_agent.adapters.mesh_envelope import Envelope


class Holdback:
    def __init__(self) -> None:
        self._marks: dict[int, int] = {}
        self._held: list[Envelope] = []

    def note(self, marks: Mapping[int, int]) -> None:
        """Take a phase's watermarks without releasing anything (a phase this node skips)."""
        self._marks.update(marks)

    def release(self, marks: Mapping[int, int], arrived: list[Envelope]) -> list[Envelope]:
        """Take the phase's watermarks and the newly arrived frames; the frames due now,
        in arrival order (what stays held waits for a later phase)."""
        self._marks.update(marks)
        pool = self._held + arrived if self._held else arrived
        out: list[Envelope] = []
        held: list[Envelope] = []
        for e in pool:
            mark = self._marks.get(e.sender)
            (out if mark is None or e.seq < mark else held).append(e)
        self._held = held
        return out

    @property
    def held(self) -> int:
        return len(self._held)
