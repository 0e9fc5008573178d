"""The engine's data plane: the TDMA channel over the nodes' radio layers.

Once a MAC frame (``radio.mac_frame_s``) every node with data work (a CBR source, or
packets queued) generates its due packets and drops expired ones; the nodes with a backlog
get the frame's slots from the conflict-free, demand-weighted schedule of
:func:`uav_agent.radio.schedule.frame_shares` (no two nodes within
``radio.interference_hops`` hops of each other, over the nodes that send or receive data,
in the true unit-disk graph, share a slot); each node sends what its slots allow, EDF, to
the next hop its routing names. A transmission is acknowledged exactly when the next hop is
alive and within R (ground truth: this is the radio model); otherwise the sender's radio
layer drops it after its retries and its routing hears of a link break. Packets received
in a frame are forwarded in a later frame. The SITL channel emulator
(:mod:`gcs.sitl.run`) calls :func:`shares_by_node`, so both run the same schedule.

This is one of the two places the engine uses ground truth (the other is the metrics): the
nodes never see it, they only see acknowledgements and received bursts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from uav_agent.core.mesh_node import MeshNode
from uav_agent.radio import schedule
from uav_agent.radio.burst import DataBurst
from uav_agent.radio.layer import RadioParams

#: Node id of the base station: the destination of every flow, so a data listener.
BS_NODE = 0


def frame_shares(
    backlogged: npt.NDArray[np.float64],
    listeners: npt.NDArray[np.float64],
    backlog: Sequence[int],
    due: Sequence[Sequence[tuple[int, int]]],
    radius_m: float,
    radio: RadioParams,
) -> npt.NDArray[np.float64]:
    """A MAC frame's data slots for the backlogged nodes (true positions ``backlogged``),
    conflicting within ``radio.interference_hops`` hops over them and the ``listeners``
    (the live BS): :func:`uav_agent.radio.schedule.frame_shares` with the radio's
    constants."""
    return schedule.frame_shares(
        backlogged,
        listeners,
        np.asarray(backlog),
        radius_m,
        slots_per_frame=radio.slots_per_frame,
        control_slots=radio.min_control_slots,
        hops=radio.interference_hops,
        due=due,
    )


def listeners(
    backlogged: Sequence[int], next_hops: Sequence[Sequence[int]], alive: npt.ArrayLike
) -> list[int]:
    """The nodes a frame's data is for that send none themselves: the live BS (every flow's
    destination) and the live next hops of the ``backlogged`` nodes (``next_hops[i]`` those
    of ``backlogged[i]``), ascending. A relay whose queue ran dry this frame still receives:
    a collision there loses data, so it relays conflicts like any transmitter."""
    live = np.asarray(alive, dtype=bool)
    sending = set(backlogged)
    out = {BS_NODE} | {j for hops in next_hops for j in hops}
    return sorted(j for j in out if 0 <= j < len(live) and live[j] and j not in sending)


def shares_by_node(
    backlog: dict[int, int],
    due: Mapping[int, Sequence[tuple[int, int]]],
    next_hops: Mapping[int, Sequence[int]],
    positions: npt.NDArray[np.float64],
    alive: Sequence[int],
    radius_m: float,
    radio: RadioParams,
) -> dict[int, float]:
    """:func:`frame_shares` keyed by node: ``backlog`` of the nodes with traffic, its split by
    deadline class ``due`` (:meth:`~uav_agent.radio.layer.RadioLayer.due_split`) and the
    ``next_hops`` their data is for, ``positions`` indexed by node id, ``alive`` the live
    node ids; nodes with no slot are left out. A node without a split (a SITL agent from
    before the demand fields) counts its whole backlog as one class."""
    if not backlog:
        return {}
    nodes = sorted(backlog)
    live = np.zeros(len(positions), dtype=bool)
    live[[k for k in alive if 0 <= k < len(positions)]] = True
    sinks = listeners(nodes, [next_hops.get(k, ()) for k in nodes], live)
    got = frame_shares(
        positions[np.asarray(nodes)],
        positions[np.asarray(sinks, dtype=np.int64)],
        [backlog[k] for k in nodes],
        [due.get(k) or ((0, backlog[k]),) for k in nodes],
        radius_m,
        radio,
    )
    return {k: float(v) for k, v in zip(nodes, got.tolist(), strict=True) if v > 0}


class DataChannel:
    """TDMA frames for ``nodes`` (index = node id: 0 the BS, then the UAVs)."""

    def __init__(self, nodes: Sequence[MeshNode], radio: RadioParams, radius_m: float) -> None:
        self.nodes = nodes
        self.radio = radio
        self.radius_m = radius_m
        self.slots = radio.slots_per_frame
        self.busy: set[int] = set()
        """Nodes that may have data work: sources and nodes that received data."""
        self.frames = 0
        self.tx_bits = np.zeros(len(nodes))
        """Data bits each node has transmitted (for the transmit energy)."""

    def add_source(self, node: int) -> None:
        self.busy.add(node)

    def frame(
        self, t: float, positions: npt.NDArray[np.float64], alive: npt.NDArray[np.bool_]
    ) -> set[int]:
        """Run one MAC frame at ``t``; return the nodes whose state it touched."""
        if not self.busy:
            return set()
        self.frames += 1
        nodes = self.nodes
        active = sorted(k for k in self.busy if alive[k])
        for k in active:
            nodes[k].data_tick(t)
        backlogged = [k for k in active if nodes[k].radio.backlog() > 0]
        touched = set(active)
        if backlogged:
            sinks = listeners(backlogged, [nodes[k].data_next_hops(t) for k in backlogged], alive)
            shares = frame_shares(
                positions[np.asarray(backlogged)],
                positions[np.asarray(sinks, dtype=np.int64)],
                [nodes[k].radio.backlog() for k in backlogged],
                [nodes[k].radio.due_split() for k in backlogged],
                self.radius_m,
                self.radio,
            )
            arrivals: list[tuple[int, int, DataBurst]] = []
            r2 = self.radius_m * self.radius_m
            bits = self.radio.packet_bytes * 8
            n = len(nodes)
            # Python floats, not a numpy difference and dot per transmission (a fortieth of
            # a routing run); the same two products and one sum, so the same test bit for bit.
            east = positions[:, 0].tolist()
            north = positions[:, 1].tolist()
            for k, share in zip(backlogged, shares.tolist(), strict=True):
                sender = nodes[k]
                ek, nk = east[k], north[k]
                for tx in sender.data_serve(t, share):
                    j = tx.next_hop
                    if (
                        0 <= j < n
                        and alive[j]
                        and (
                            (ek - east[j]) * (ek - east[j]) + (nk - north[j]) * (nk - north[j])
                            <= r2
                        )
                    ):
                        sender.data_sent(t, tx)
                        self.tx_bits[k] += tx.burst.count * bits
                        arrivals.append((j, k, tx.burst))
                    else:
                        sender.data_link_failed(t, tx)
            for j, k, burst in arrivals:
                nodes[j].data_receive(t, k, burst)
                touched.add(j)
        self.busy = {k for k in self.busy | touched if alive[k] and nodes[k].has_data_work()}
        return touched
