"""The base station's role on the mesh: a static node, hop count 0, sending Hellos.

It keeps a pheromone map of its own (merged from what it hears, as every node does) so that
its Hellos carry the patch around it. The ground-station process runs this same object.
"""

from __future__ import annotations

import numpy as np

from uav_agent.core.mesh_node import MeshNode
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello, patch_from_array
from uav_agent.routing.base import OwnState

BS_NODE_ID = 0


class BaseStation(MeshNode):
    """The BS: node 0 unless told otherwise, at ``params.bs_position``."""

    def __init__(
        self, params: AgentParams, rng: np.random.Generator, node_id: int = BS_NODE_ID
    ) -> None:
        super().__init__(node_id, params, rng, is_bs=True, who="BS")
        self.position = params.bs_position
        self.bs_seq = 0
        """Number of the last Hello sent (0 before the first): the BS sequence number that
        the swarm checks its routes against (see :mod:`uav_agent.mesh.neighbours`)."""

    def own_state(self) -> OwnState:
        return OwnState(self.position, (0.0, 0.0), 100.0)

    def _make_hello(self, now: float) -> Hello:
        grid = self.params.grid
        centre = grid.clamp_cell(*grid.cell_of(*self.position))
        self.bs_seq += 1
        return Hello(
            node_id=self.node_id,
            send_time_s=now,
            position=self.position,
            velocity=(0.0, 0.0),
            patch_centre_cell=centre,
            patch=patch_from_array(self.pheromone.extract_patch(centre)),
            hop_count=0,
            energy_pct=100.0,
            il=self.routing.interfering_links(now),
            neighbours=tuple(self.routing.neighbour_list(now)),
            bs_seq=self.bs_seq,
            planned_hop_count=0,  # the BS plans to stay where it is: the root of every plan
            planned_seq=self.bs_seq,
        )
