"""The base station's role on the mesh: a static node, hop count 0, sending Hellos.

It keeps a pheromone map of its own (merged from what it hears, as every node does) so that
its Hellos carry the patch around it. The ground-station process runs this same object.
"""

from __future__ import annotations

import logging
from collections import Counter

import numpy as np

from uav_agent.core.frames import map_share, merge_heard, read_frame
from uav_agent.core.io import Frame
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello, patch_from_array
from uav_agent.mesh.neighbours import NeighbourTable, hello_interval
from uav_agent.mobility.pheromone import PheromoneMap

log = logging.getLogger(__name__)

BS_NODE_ID = 0


class BaseStation:
    """The BS: node 0 unless told otherwise, at ``params.bs_position``."""

    def __init__(
        self, params: AgentParams, rng: np.random.Generator, node_id: int = BS_NODE_ID
    ) -> None:
        self.node_id = node_id
        self.params = params
        self.rng = rng
        self.position = params.bs_position
        self.pheromone = PheromoneMap(params.grid, params.evaporation, params.diffusion)
        self.neighbours = NeighbourTable(node_id, is_bs=True, params=params.neighbours)
        self.counters: Counter[str] = Counter()
        start = params.start_time_s
        self._next_pheromone = start + params.pheromone_period_s
        self._next_hello = start + float(rng.uniform(0.0, params.neighbours.hello_period_s))
        self._frames: list[Frame] = []
        self.bs_seq = 0
        """Number of the last Hello sent (0 before the first): the BS sequence number that
        the swarm checks its routes against (see :mod:`uav_agent.mesh.neighbours`)."""

    def on_frame(self, now: float, data: bytes) -> None:
        packet = read_frame(data, self.counters, "BS")
        if packet is None or packet.node_id == self.node_id:
            return
        if isinstance(packet, Hello):
            self.counters["hellos_in"] += 1
            self.neighbours.on_hello(packet, now)
        merge_heard(self.pheromone, packet, self.params.whole_map_merge, self.counters)

    def get_timer(self) -> float:
        t = min(self._next_pheromone, self._next_hello)
        nb = self.neighbours.get_timer()
        return t if nb is None else min(t, nb)

    def handle_timer(self, now: float) -> None:
        while now + 1e-9 >= self._next_pheromone:
            self.pheromone.evaporate_and_diffuse(None)
            self._next_pheromone += self.params.pheromone_period_s
        self.neighbours.handle_timer(now)
        if now + 1e-9 >= self._next_hello:
            grid = self.params.grid
            centre = grid.clamp_cell(*grid.cell_of(*self.position))
            self.bs_seq += 1
            hello = Hello(
                node_id=self.node_id,
                send_time_s=now,
                position=self.position,
                velocity=(0.0, 0.0),
                patch_centre_cell=centre,
                patch=patch_from_array(self.pheromone.extract_patch(centre)),
                hop_count=0,
                energy_pct=100.0,
                il=0,
                bs_seq=self.bs_seq,
            )
            self._frames.append(Frame(hello.encode()))
            self.counters["hellos_out"] += 1
            if self.params.whole_map_merge:
                self._frames.append(Frame(map_share(self.node_id, now, self.pheromone)))
            self._next_hello = now + hello_interval(self.rng, self.params.neighbours)

    def frames_to_send(self) -> list[Frame]:
        out, self._frames = self._frames, []
        return out
