"""An in-memory lockstep network of NodeDrivers: the ground station's phases without Zenoh.

The BS (node 0) and UAVs at scripted positions, driven through the same phases as a
``gcs run`` (DATA/SERVE per MAC frame, STEP, DELIVER rounds), with frames of phase ``s``
delivered in phase ``s + 1`` to the nodes within R (broadcast) or to their destination
only (unicast), in sender order. The TDMA shares come from the engine's channel rule.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gcs.engine.channel import shares_by_node
from uav_agent.config import load_scenario
from uav_agent.core.agent import UavAgent
from uav_agent.core.base_station import BaseStation
from uav_agent.core.io import Frame, Telemetry
from uav_agent.core.params import AgentParams, agent_params_from_scenario
from uav_agent.sitl.node_driver import NodeDriver, PhaseResult
from uav_agent.sitl.protocol import Phase, PhaseKind

Position = Callable[[float], tuple[float, float]]


def smoke_params(**routing: object) -> AgentParams:
    overrides = [f"routing.{k}={v}" for k, v in routing.items()]
    return agent_params_from_scenario(load_scenario("scenarios/smoke.yaml", overrides))


class LockstepNet:
    def __init__(self, params: AgentParams, positions: dict[int, Position], seed: int = 1):
        self.params = params
        self.positions = positions
        rng = np.random.default_rng(seed)
        self.bs = BaseStation(params, np.random.default_rng(rng.integers(1 << 30)))
        self.drivers: dict[int, NodeDriver] = {0: NodeDriver(self.bs)}
        for node in sorted(positions):
            agent = UavAgent(node, params, np.random.default_rng(rng.integers(1 << 30)))
            self.drivers[node] = NodeDriver(agent)
        self.alive = dict.fromkeys(self.drivers, True)
        self.inbox: dict[int, list[tuple[int, bytes]]] = {k: [] for k in self.drivers}
        self.seq = 0
        self.t = 0.0
        self.busy: set[int] = set()

    def where(self, node: int, t: float) -> tuple[float, float]:
        return self.params.bs_position if node == 0 else self.positions[node](t)

    def _deliver(self, sender: int, frames: list[Frame], t: float) -> None:
        r = self.params.radio_range_m
        sx, sy = self.where(sender, t)
        for frame in frames:
            targets = [frame.dest] if frame.dest is not None else list(self.drivers)
            for k in targets:
                if k == sender or k not in self.drivers or not self.alive[k]:
                    continue
                x, y = self.where(k, t)
                if math.hypot(x - sx, y - sy) <= r:
                    self.inbox[k].append((sender, frame.data))

    def phase(
        self, kind: PhaseKind, t: float, shares: dict[int, float] | None = None
    ) -> dict[int, PhaseResult]:
        self.seq += 1
        phase = Phase(self.seq, t, kind, shares or {})
        results: dict[int, PhaseResult] = {}
        out: list[tuple[int, list[Frame]]] = []
        for k, d in self.drivers.items():
            if not self.alive[k]:
                continue
            frames, self.inbox[k] = self.inbox[k], []
            if kind is PhaseKind.STEP and k > 0:
                d.on_telemetry(t, Telemetry(self.where(k, t), (0.0, 0.0), 100.0, 90.0))
            d.on_frames(t, frames)
            res = d.run_phase(phase)
            d.commands()
            results[k] = res
            out.append((k, res.frames))
            if res.busy or res.backlog:
                self.busy.add(k)
            else:
                self.busy.discard(k)
            self.busy.update(res.bursts_to)
        for k, sent in out:
            self._deliver(k, sent, t)
        return results

    def rounds(self, kind: PhaseKind, t: float, shares: dict[int, float] | None = None) -> None:
        res = self.phase(kind, t, shares)
        for _ in range(100):
            if not any(r.control for r in res.values()):
                return
            res = self.phase(PhaseKind.DELIVER, t)

    def tick(self, t: float) -> None:
        mac = self.params.radio.mac_frame_s
        dt = 0.2
        frames = [round(t - dt + (j + 1) * mac, 6) for j in range(round(dt / mac))]
        for tf in frames:
            if not self.busy:
                continue
            res = self.phase(PhaseKind.DATA, tf)
            backlog = {k: r.backlog for k, r in res.items() if r.backlog > 0}
            live = [k for k in self.drivers if self.alive[k]]
            pos = np.asarray([self.where(k, tf) for k in range(max(self.drivers) + 1)])
            due = {k: r.due for k, r in res.items() if r.due is not None}
            data_to = {k: r.data_to for k, r in res.items() if r.backlog > 0}
            shares = shares_by_node(
                backlog, due, data_to, pos, live, self.params.radio_range_m, self.params.radio
            )
            self.rounds(PhaseKind.SERVE, tf, shares)
        self.rounds(PhaseKind.STEP, t)

    def run_until(self, t_end: float) -> None:
        k = round(self.t / 0.2)
        while self.t < t_end - 1e-9:
            k += 1
            self.t = k * 0.2
            self.tick(self.t)

    def finish(self) -> None:
        """The ground station's ending: one last DELIVER, then each node drains its inbox."""
        self.phase(PhaseKind.DELIVER, self.t)
        for k, d in self.drivers.items():
            frames, self.inbox[k] = self.inbox[k], []
            d.on_frames(self.t, frames)
