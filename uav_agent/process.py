"""One UAV's companion-computer loop: the agent core between its autopilot and the mesh.

``AgentProcess`` owns a :class:`~uav_agent.core.agent.UavAgent` (sans-IO) and drives it from
two adapters, on ONE thread: a :class:`~uav_agent.adapters.mavlink_link.MavlinkLink` to its
own autopilot (telemetry in, GoTo / Loiter out) and a
:class:`~uav_agent.adapters.zenoh_mesh.ZenohMesh`, the emulated radio (control frames in and
out: Hellos, pheromone shares, routing packets). ``step()`` is one pass; ``run()`` loops it.

Time: ``clock()`` is the run's simulated time in seconds (``time.monotonic()`` scaled by the
run's speed-up from a start instant, :class:`fw_sim.clock.ScaledClock`). The link must be
built with the same clock (``MavlinkLink(..., clock=clock)``): its deadlines are on it. The
clock is a parameter so that a lockstep driver can replace it later.

Not carried yet (later work):

- **The data plane.** The radio emulation over the mesh (TDMA slots, bursts, next-hop
  acknowledgements) comes later. This loop never calls ``data_tick`` / ``data_serve``: a
  source's CBR packets are generated and expire in the radio layer's ledger only once a
  channel drives them, so today a UAV's data is not carried at all, and ``has_data_work``
  is harmless (nothing reads it).
- **Unicast failures.** Zenoh gives no link-layer acknowledgement, so
  ``on_unicast_failed`` is never called; routing learns of breaks from its own timers.
- **The target sensor.** ``on_target_seen`` needs the ground truth of the targets; nothing
  calls it here, so an agent only covers the map.

Ownership: the caller builds, connects and closes the adapters; ``run()`` closes nothing.
:meth:`AgentProcess.close` closes both, for the command-line path (``uav_agent.cli``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from uav_agent.adapters.mavlink_link import MavlinkLink
from uav_agent.adapters.mesh_envelope import EnvelopeError
from uav_agent.adapters.zenoh_mesh import ZenohMesh
from uav_agent.config import Scenario
from uav_agent.core.agent import UavAgent
from uav_agent.core.io import Record
from uav_agent.core.params import agent_params_from_scenario

log = logging.getLogger(__name__)

MESH_POLL_PERIOD_S = 0.05
"""Simulated seconds between two mesh polls at most (the mesh FIFOs must be drained)."""
MAX_SLEEP_S = 0.05
"""Wall seconds ``run()`` sleeps at most before looking at the clock again."""


def agent_rng(seed: int, node_id: int, uavs: int) -> np.random.Generator:
    """Node ``node_id``'s generator, drawn as the in-process engine draws it for ``seed``.

    The engine spawns ``uavs + 2`` children of ``SeedSequence(seed)``: the world, the BS,
    then UAV 1..n. A node id beyond ``uavs`` gets a child keyed by its id instead.
    """
    seq = np.random.SeedSequence(seed)
    if 1 <= node_id <= uavs:
        return np.random.default_rng(seq.spawn(uavs + 2)[node_id + 1])
    return np.random.default_rng(np.random.SeedSequence([seed, node_id]))


class AgentProcess:
    """One UAV's agent core driven by its MAVLink link and its Zenoh mesh, on one thread.

    ``on_record``, if given, receives every record the core emits; otherwise they are kept
    in ``records``. ``speedup`` (simulated seconds per wall second) only sizes ``run()``'s
    sleeps. Not thread-safe: ``step()``, ``run()`` and ``close()`` from one thread.
    """

    def __init__(
        self,
        node_id: int,
        scenario: Scenario,
        link: MavlinkLink,
        mesh: ZenohMesh,
        *,
        seed: int,
        clock: Callable[[], float],
        speedup: float = 1.0,
        on_record: Callable[[Record], None] | None = None,
    ) -> None:
        if not (math.isfinite(speedup) and speedup > 0):
            raise ValueError(f"speedup must be a positive number, got {speedup}")
        self.node_id = node_id
        self.scenario = scenario
        self.link = link
        self.mesh = mesh
        self.clock = clock
        self.speedup = float(speedup)
        self.params = agent_params_from_scenario(scenario)
        self.agent = UavAgent(node_id, self.params, agent_rng(seed, node_id, scenario.swarm.uavs))
        self.records: list[Record] = []
        self._on_record = on_record if on_record is not None else self.records.append
        self.counters: Counter[str] = Counter()

    # --- the loop ---------------------------------------------------------------------------

    def step(self) -> float:
        """One pass over both adapters and the core; the next deadline (simulated time)."""
        agent = self.agent
        now = self.clock()
        telemetry = self.link.poll(now)
        if telemetry is not None:
            self.counters["telemetry"] += 1
            agent.on_telemetry(now, telemetry)
        position = agent.telemetry.position if agent.telemetry is not None else None
        if position is not None:
            # Before the first position the mesh has no cell to listen on: nothing to hear.
            for sender, data in self.mesh.poll(now, position):
                self.counters["frames_in"] += 1
                agent.on_frame(now, data, sender)
        if now + 1e-9 >= agent.get_timer():
            agent.handle_timer(now)
        frames = agent.frames_to_send()
        if frames and position is not None:
            for frame in frames:
                try:
                    self.mesh.send(now, position, frame)
                except EnvelopeError as err:
                    self.counters["frames_dropped"] += 1
                    log.warning("node %d: frame not sent: %s", self.node_id, err)
                else:
                    self.counters["frames_out"] += 1
        elif frames:
            self.counters["frames_dropped"] += len(frames)  # no position yet: cannot gate
        for command in agent.commands():
            self.link.send(command)
            self.counters["commands_sent"] += 1
            log.debug("node %d: %s", self.node_id, command)
        for record in agent.records():
            self.counters["records"] += 1
            self._on_record(record)
        return min(agent.get_timer(), self.link.get_timer(), now + MESH_POLL_PERIOD_S)

    def run(self, until_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Step until simulated time ``until_s`` or ``stop`` is set (None: no such bound).

        Between steps it waits on the MAVLink socket until the next deadline (at most
        ``MAX_SLEEP_S`` wall seconds). It closes nothing: the caller owns the adapters.
        """
        while True:
            if stop is not None and stop.is_set():
                return
            deadline = self.step()
            now = self.clock()
            if until_s is not None:
                if now >= until_s:
                    return
                deadline = min(deadline, until_s)
            wall = min(MAX_SLEEP_S, max(0.0, (deadline - now) / self.speedup))
            if wall > 0.0:
                self.link.wait(wall)  # returns early when MAVLink bytes arrive
            else:
                time.sleep(0)  # let the adapters' threads run

    def close(self) -> None:
        """Close the mesh (its Zenoh session, if it opened it) and the link. Idempotent."""
        try:
            self.mesh.close()
        finally:
            self.link.close()
