"""Hold back mesh frames until the phase they belong to: what makes lockstep repeatable.

Nodes run a phase at the same time, so a fast node's frames of phase ``s`` may reach a slow
node before that node has drained its mesh for phase ``s``. The ground station's watermarks
(:attr:`uav_agent.sitl.protocol.Phase.marks`) say how many frames each node had sent when
the phases before ended: a frame is released once its envelope seq is below its sender's
mark. Senders the run does not know (no mark ever) are released at once.

The same marks bound a frame's lateness. A frame below its sender's mark was sent before the
ground station published the phase, so on the one ordered link from the router it arrived
ahead of that phase's command: it was in by the drain of that phase. A frame that turns up
at a later drain with a seq below the marks of the previous drain was therefore not sent
then: it is a recorded frame played back late (to a receiver that had not heard the
original, which the replay window alone cannot tell), and it is dropped and counted.
"""

from __future__ import annotations

from collections.abc import Mapping

from uav_agent.adapters.mesh_envelope import Envelope


class Holdback:
    def __init__(self) -> None:
        self._marks: dict[int, int] = {}
        self._floor: dict[int, int] = {}
        """The marks in force at the last drain: every frame below them had arrived."""
        self._held: list[Envelope] = []
        self.late = 0
        """Frames dropped as played back late (see the module's docstring)."""

    def note(self, marks: Mapping[int, int]) -> None:
        """Take a phase's watermarks without releasing anything (a phase this node skips)."""
        self._marks.update(marks)

    def release(self, marks: Mapping[int, int], arrived: list[Envelope]) -> list[Envelope]:
        """Take the phase's watermarks and the frames that arrived since the last drain; the
        frames due now, in arrival order (what stays held waits for a later phase)."""
        floor = self._floor
        if floor:
            fresh = [e for e in arrived if e.seq >= floor.get(e.sender, 0)]
            self.late += len(arrived) - len(fresh)
            arrived = fresh
        self._marks.update(marks)
        pool = self._held + arrived if self._held else arrived
        out: list[Envelope] = []
        held: list[Envelope] = []
        for e in pool:
            mark = self._marks.get(e.sender)
            (out if mark is None or e.seq < mark else held).append(e)
        self._held = held
        self._floor = dict(self._marks)
        return out

    @property
    def held(self) -> int:
        return len(self._held)
