"""What every node of the mesh does, the BS and the UAVs alike.

A mesh node keeps its own repel-pheromone map (evaporating and diffusing every
``pheromone_period_s``), a neighbour table fed by the Hellos it hears, and sends a Hello
every jittered Hello period (plus its whole map with the whole-map merge option). Subclasses
say what their Hello carries (``_make_hello``) and which cell they stand in (``_own_cell``).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from uav_agent.core.frames import map_share, merge_heard, read_frame
from uav_agent.core.io import Frame
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.neighbours import NeighbourTable, hello_interval
from uav_agent.mobility.grid import Cell
from uav_agent.mobility.pheromone import PheromoneMap


class MeshNode:
    """Pheromone map, neighbour table, Hello timer and frame queue of one node."""

    def __init__(
        self,
        node_id: int,
        params: AgentParams,
        rng: np.random.Generator,
        *,
        is_bs: bool,
        who: str,
    ) -> None:
        self.node_id = node_id
        self.params = params
        self.rng = rng
        self.pheromone = PheromoneMap(params.grid, params.evaporation, params.diffusion)
        self.neighbours = NeighbourTable(node_id, is_bs=is_bs, params=params.neighbours)
        self.counters: Counter[str] = Counter()
        self._who = who
        start = params.start_time_s
        self._next_pheromone = start + params.pheromone_period_s
        # A random first Hello spreads the swarm's Hellos over the period.
        self._next_hello = start + float(rng.uniform(0.0, params.neighbours.hello_period_s))
        self._frames: list[Frame] = []

    def on_frame(self, now: float, data: bytes) -> None:
        """A frame heard on the mesh; malformed frames are counted and dropped."""
        packet = read_frame(data, self.counters, self._who)
        if packet is None or packet.node_id == self.node_id:
            return
        if isinstance(packet, Hello):
            self.counters["hellos_in"] += 1
            self.neighbours.on_hello(packet, now)
        merge_heard(self.pheromone, packet, self.params.whole_map_merge, self.counters)

    def _mesh_deadline(self) -> float:
        t = min(self._next_pheromone, self._next_hello)
        nb = self.neighbours.get_timer()
        return t if nb is None else min(t, nb)

    def get_timer(self) -> float:
        return self._mesh_deadline()

    def _mesh_timers(self, now: float) -> None:
        """Pheromone steps, neighbour expiry and the Hello, in that order."""
        p = self.params
        while now + 1e-9 >= self._next_pheromone:
            self.pheromone.evaporate_and_diffuse(self._own_cell())
            self._next_pheromone += p.pheromone_period_s
        self.neighbours.handle_timer(now)
        if now + 1e-9 >= self._next_hello:
            hello = self._make_hello(now)
            if hello is not None:
                self._frames.append(Frame(hello.encode()))
                self.counters["hellos_out"] += 1
                if p.whole_map_merge:
                    self._frames.append(Frame(map_share(self.node_id, now, self.pheromone)))
            self._next_hello = now + hello_interval(self.rng, p.neighbours)

    def handle_timer(self, now: float) -> None:
        self._mesh_timers(now)

    def _own_cell(self) -> Cell | None:
        """The cell set back to 1.0 after each pheromone step (None: deposits nothing)."""
        return None

    def _make_hello(self, now: float) -> Hello | None:
        """This node's Hello now, or None when it has nothing to say yet."""
        raise NotImplementedError

    def frames_to_send(self) -> list[Frame]:
        out, self._frames = self._frames, []
        return out
