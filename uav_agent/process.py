"""One UAV's companion-computer loop: the agent core between its autopilot and the mesh.

``AgentProcess`` owns a :class:`~uav_agent.core.agent.UavAgent` (sans-IO) and drives it from
two adapters, on ONE thread: a :class:`~uav_agent.adapters.mavlink_link.MavlinkLink` to its
own autopilot (telemetry in, GoTo / Loiter out) and a
:class:`~uav_agent.adapters.zenoh_mesh.ZenohMesh`, the emulated radio (control frames in and
out: Hellos, pheromone shares, routing packets). ``step()`` is one pass; ``run()`` loops it.

Two ways to run:

- **Lockstep** (:meth:`AgentProcess.run_lockstep`, how ``gcs run`` starts agents): the
  ground station's phases drive everything (:mod:`uav_agent.sitl.protocol`); each phase is
  handed to the :class:`~uav_agent.sitl.node_driver.NodeDriver`, which carries the data plane
  too (bursts to next hops, link acknowledgements, link failures), with the TDMA share the
  ground station's channel emulator grants. Same scenario and seed, same run.
- **Free-running** (:meth:`AgentProcess.run`): ``clock()`` is the run's simulated time
  (``time.monotonic()`` scaled by the run's speed-up, :class:`fw_sim.clock.ScaledClock`), for
  an agent beside an autopilot that cannot be stepped (a real aircraft). Only the control
  plane runs then: no channel emulator grants slots, so no data is carried.

The link must be built with the same clock as the process (``MavlinkLink(..., clock=...)``):
its deadlines are on it. In both modes the target sensor (:mod:`uav_agent.core.sensor`) looks
at each position the autopilot reports. Control unicasts get no link-layer acknowledgement
over Zenoh, so ``on_unicast_failed`` is never called; routing learns of those breaks from its
own timers (data bursts are acknowledged, and their losses are link breaks).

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
from typing import Any

import numpy as np

from uav_agent.adapters.mavlink_link import MavlinkLink
from uav_agent.adapters.mesh_envelope import EnvelopeError
from uav_agent.adapters.zenoh_mesh import ZenohMesh
from uav_agent.adapters.zenoh_sync import SyncClient
from uav_agent.config import Scenario
from uav_agent.core.agent import UavAgent
from uav_agent.core.io import Frame, Record, Telemetry
from uav_agent.core.params import agent_params_from_scenario
from uav_agent.core.seeds import node_seeds
from uav_agent.core.sensor import TargetSensor
from uav_agent.mobility.records import OracleView
from uav_agent.sitl.holdback import Holdback
from uav_agent.sitl.node_driver import NodeDriver
from uav_agent.sitl.protocol import Ack, Phase, PhaseKind, Report

log = logging.getLogger(__name__)

MESH_POLL_PERIOD_S = 0.05
"""Simulated seconds between two mesh polls at most (the mesh FIFOs must be drained)."""
TELEMETRY_WAIT_S = 2.0
"""Lockstep: wall seconds to wait for the autopilot's position of the current tick."""
MAX_SLEEP_S = 0.05
"""Wall seconds ``run()`` sleeps at most before looking at the clock again."""


def agent_rng(seed: int, node_id: int, uavs: int) -> np.random.Generator:
    """Node ``node_id``'s generator, drawn as the in-process engine draws it for ``seed``
    (:func:`uav_agent.core.seeds.node_seeds`). A node id beyond ``uavs`` gets a child keyed
    by its id instead."""
    if 1 <= node_id <= uavs:
        return np.random.default_rng(node_seeds(seed, uavs)[2][node_id - 1])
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
        grid = self.params.grid
        cells = [grid.cell_of(float(e), float(n)) for e, n in scenario.target_positions]
        self.driver = NodeDriver(self.agent, sensor=TargetSensor(grid.cell_m, cells))
        self._last_seq = 0
        # The named oracle option: the ground station serves the global view (docs/sitl.md).
        self._oracle = self.params.oracle_connectivity
        self._fresh: Telemetry | None = None
        self._holdback = Holdback()
        self._dt = scenario.run.physics_dt_s
        start, end = self.params.metrics_window
        self._snap_at = 0.5 * (start + end)
        self._snapshot: dict[str, Any] | None = None
        self._stalled = False

    # --- the loop ---------------------------------------------------------------------------

    def step(self) -> float:
        """One pass over both adapters and the core; the next deadline (simulated time)."""
        agent = self.agent
        now = self.clock()
        telemetry = self.link.poll(now)
        if telemetry is not None:
            self.counters["telemetry"] += 1
            self.driver.on_telemetry(now, telemetry)  # the core, then the target sensor
        position = agent.telemetry.position if agent.telemetry is not None else None
        if position is not None:
            # Before the first position the mesh has no cell to listen on: nothing to hear.
            for sender, data in self.mesh.poll(now, position):
                self.counters["frames_in"] += 1
                agent.on_frame(now, data, sender)
        if now + 1e-9 >= agent.get_timer():
            agent.handle_timer(now)
        for frame in agent.frames_to_send():
            self._send(now, position, frame)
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

    # --- the lockstep loop -------------------------------------------------------------------

    def run_lockstep(
        self, sync: SyncClient, set_time: Callable[[float], None], *, phase_timeout_s: float
    ) -> bool:
        """Follow the ground station's phases until END; False if none came for
        ``phase_timeout_s`` wall seconds (the ground station is gone).

        ``set_time`` moves the clock the link reads to each phase's time.
        """
        sync.ack(Ack(self.node_id, 0))  # ready: connected and listening
        try:
            return self._follow(sync, set_time, phase_timeout_s)
        except KeyboardInterrupt:
            # Stopped (a failure injected by the ground station, or Ctrl-C): the radio dies
            # with the UAV, and the report still goes out, so that nothing is lost.
            now = self.clock()
            self.driver.stop(now)
            self._final(sync, now)
            raise

    def _follow(
        self, sync: SyncClient, set_time: Callable[[float], None], phase_timeout_s: float
    ) -> bool:
        while True:
            phase = sync.next_phase(phase_timeout_s)
            if phase is None:
                log.error("node %d: no phase for %.0f s: giving up", self.node_id, phase_timeout_s)
                self._final(sync, self.clock())
                return False
            if phase.seq <= self._last_seq and phase.kind is not PhaseKind.END:
                self.counters["phases_stale"] += 1
                continue
            set_time(phase.t)
            if phase.kind is PhaseKind.END:
                # The last DELIVER's acknowledgements are in: take them before the report.
                latest = self.link.telemetry
                self._hear(phase, latest.position if latest is not None else None)
                self._final(sync, phase.t)
                return True
            self._last_seq = phase.seq
            if not phase.takes_part(self.node_id):
                self._holdback.note(phase.marks)
                continue
            sync.ack(self.lockstep_phase(phase, sync))

    def lockstep_phase(self, phase: Phase, sync: SyncClient) -> Ack:
        """One phase: link, mesh in, the core, mesh out, commands, records."""
        now = phase.t
        driver = self.driver
        # fw-sim has stepped to the tick holding this phase: its telemetry of that tick is
        # on the way (sent before the ground station heard DONE). Wait for it, so that what
        # the phase sees never depends on how fast a datagram was.
        tick = math.ceil(now / self._dt - 1e-6) * self._dt
        if self._stalled:
            fresh = self.link.poll(now)
        else:
            if not self.link.await_position(tick, TELEMETRY_WAIT_S):
                self._stalled = True  # a dead autopilot: stop waiting until it speaks again
                self.counters["telemetry_late"] += 1
                log.warning("node %d: no position of t = %.1f s", self.node_id, tick)
            fresh = self.link.take_fresh()
        if fresh is not None:
            self._stalled = False
            self._fresh = fresh
        if phase.kind is PhaseKind.STEP and self._oracle:
            self._take_oracle(phase, sync)
        if phase.kind is PhaseKind.STEP and self._fresh is not None:
            # The core hears its autopilot in STEP phases only, as the engine's agents do.
            self.counters["telemetry"] += 1
            driver.on_telemetry(now, self._fresh)
            self._fresh = None
        latest = self.link.telemetry
        position = latest.position if latest is not None else None
        self._hear(phase, position)
        result = driver.run_phase(phase)
        if phase.kind is PhaseKind.STEP and self._snapshot is None and now >= self._snap_at:
            # The route map of the results: each node's part at the window's middle.
            self._snapshot = driver.snapshot(now)
        for frame in result.frames:
            self._send(now, position, frame)
        for command in driver.commands():
            self.link.send(command)
            self.counters["commands_sent"] += 1
        records = driver.records()
        if records:
            self.counters["records"] += len(records)
            sync.report(
                Report(self.node_id, [(r.time_s, r.node_id, r.kind, r.details) for r in records])
            )
            for record in records:
                self._on_record(record)
        generated = route = 0
        if phase.kind is PhaseKind.STEP and self.agent.target_id is not None:
            generated = self.agent.radio.ledger.totals(window=False)["generated"]
            route = self.agent.routing.active_route(self.node_id) is not None
        return Ack(
            self.node_id,
            phase.seq,
            result.control,
            result.backlog,
            result.busy,
            result.bursts_to,
            generated,
            bool(route),
            self.mesh.frames_sent,
            result.control_to,
            result.control_broadcast,
            self.agent.role,
            self.agent.waypoint if self._oracle else None,
            result.due,
            result.data_to,
        )

    def _take_oracle(self, phase: Phase, sync: SyncClient) -> None:
        """The global view for this STEP phase, as the engine's agents get it (its own
        entry included, as there). A missing view leaves the last one, counted."""
        frame = sync.oracle
        if frame is None or frame.seq != phase.seq:
            self.counters["oracle_missing"] += 1
            log.warning("node %d: no oracle view for phase %d", self.node_id, phase.seq)
            if self.agent.oracle is None:
                self.agent.oracle = OracleView({})
            return
        self.counters["oracle_views"] += 1
        self.agent.oracle = OracleView(dict(frame.waypoints))

    def _hear(self, phase: Phase, position: tuple[float, float] | None) -> None:
        """Feed the core what the phases before this one sent within range."""
        due = self._holdback.release(phase.marks, self.mesh.receive())
        if position is None:
            self.counters["frames_deaf"] += len(due)  # no position yet: cannot gate
            return
        frames = self.mesh.gate(due, position)
        self.mesh.update_position(position)
        self.counters["frames_in"] += len(frames)
        self.driver.on_frames(phase.t, frames)

    def _send(self, now: float, position: tuple[float, float] | None, frame: Frame) -> None:
        if position is None:
            self.counters["frames_dropped"] += 1  # no position yet: cannot gate
            return
        try:
            self.mesh.send(now, position, frame)
        except EnvelopeError as err:
            self.counters["frames_dropped"] += 1
            log.warning("node %d: frame not sent: %s", self.node_id, err)
        else:
            self.counters["frames_out"] += 1

    def _final(self, sync: SyncClient, now: float) -> None:
        if self._holdback.late:
            self.counters["auth_late"] = self._holdback.late
        final = self.driver.final_report(now)
        final["snapshot"] = (
            self._snapshot if self._snapshot is not None else self.driver.snapshot(now)
        )
        final["counters"] = {
            **final["counters"],
            **{f"process_{k}": v for k, v in self.counters.items()},
            **{f"mesh_{k}": v for k, v in self.mesh.counters.items()},
            **{f"mavlink_{k}": v for k, v in self.link.counters.items()},
            **{f"sync_{k}": v for k, v in sync.counters.items()},
        }
        sync.report(Report(self.node_id, final=final))

    def close(self) -> None:
        """Close the mesh (its Zenoh session, if it opened it) and the link. Idempotent."""
        try:
            self.mesh.close()
        finally:
            self.link.close()
