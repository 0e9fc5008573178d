"""The in-process swarm engine.

One simulated clock drives the BS role, N agent cores (``uav_agent.core``, the same code a
``uav-agent`` process runs) and N planes of fw_sim's model with its ArduPlane-like autopilot
logic (``fw_sim.autopilot.SimVehicle``, the same code behind fw_sim's MAVLink endpoint). The
engine is the only place that sees ground truth, and it uses it for exactly two things: the
radio's range gate and the metrics. Agents learn about each other only from frames.

Time advances in fixed physics steps, each split into MAC frames (``radio.mac_frame_s``).
Every ``telemetry_period_s`` each agent gets its own plane's state (as a 4 Hz
GLOBAL_POSITION_INT stream would give it) and its sensor's view of targets, and then the
nodes whose deadline has come run their timers (timers resolve to the physics step). The
data channel (:mod:`gcs.engine.channel`) runs one TDMA frame every MAC frame. Control
frames are delivered at once to the live nodes within R of the sender, in rounds: what a
round's receivers send in answer (a forwarded RREQ, an RREP) goes out in the next round of
the same instant, so a flood reaches a node first along its fewest hops. A unicast whose
destination is out of range is reported to its sender as a link break. Commands go to the
autopilots; metrics sample every ``sample_period_s``. Same scenario and seed, same result.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.autopilot.vehicle import SimVehicle, Target
from fw_sim.geo import GeoFrame
from fw_sim.model.fleet import Fleet
from gcs.engine.channel import DataChannel
from gcs.engine.radio import RangeGate
from gcs.engine.world import airframe_params, battery_params, draw_world
from gcs.interrupt import StopRequest, ctrl_c_requests_stop
from gcs.metrics import SeedMetrics, SwarmMetricsRecorder
from gcs.metrics.routing import FlowRow, routing_metrics
from gcs.results.snapshot import assemble_snapshot
from uav_agent.config import Scenario
from uav_agent.core.agent import Role, UavAgent
from uav_agent.core.base_station import BaseStation
from uav_agent.core.io import Frame, GoTo, Loiter, Record, Telemetry
from uav_agent.core.mesh_node import MeshNode
from uav_agent.core.params import AgentParams, agent_params_from_scenario
from uav_agent.core.route_map import route_map_part
from uav_agent.core.seeds import node_seeds
from uav_agent.core.sensor import TargetSensor
from uav_agent.mesh.packet_types import HEADER_SIZE, PacketType
from uav_agent.mobility.records import OracleView
from uav_agent.radio.ledger import IN_FLIGHT, PacketLedger

log = logging.getLogger(__name__)

MAX_DELIVER_ROUNDS = 10_000
"""Rounds of control frames answered at one instant before the rest are cut (a loop)."""

Progress = Callable[[float], None]
Observer = Callable[["SwarmEngine", float], None]
"""Called at every metrics sample (and at t = 0) with the engine; it must only read."""
Script = Callable[[float], tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]


@dataclass(frozen=True, slots=True)
class EngineOptions:
    telemetry_period_s: float = 0.25
    """How often an agent hears its own autopilot (and looks with its sensor), seconds."""
    sample_period_s: float = 1.0
    """How often the metrics sample the ground truth, seconds."""
    script: Script | None = None
    """Scripted motion for protocol tests: ``script(t)`` gives every UAV's true position and
    velocity at ``t`` (arrays of shape (n, 2)), which replace the plane model's. The agents
    and their autopilots run as ever; only where the UAVs are is dictated."""


@dataclass(slots=True)
class EngineResult:
    seed: int
    metrics: SeedMetrics
    records: list[Record]
    counters: dict[str, int]
    partial: bool
    sim_time_s: float
    failures: dict[int, float] = field(default_factory=dict)
    flows: list[FlowRow] = field(default_factory=list)
    snapshot: dict[str, Any] | None = None
    """The map snapshot of the active routes, pipes and masks (see docs/results.md)."""
    ledger: PacketLedger | None = None
    replay: bytes | None = None
    """The replay file's bytes when the run was recorded (``gcs.live.replay``)."""
    echo_limit_first_s: float = math.nan
    """When control frames first hit the round limit (``counters["echo_limit_hits"]``)."""
    routing_counters: dict[str, int] = field(default_factory=dict)
    """The routing schemes' counters summed over the nodes (why RREQ copies were refused,
    stale RREPs, ...); kept apart from ``counters``, which the result fingerprints hash."""


class SwarmEngine:
    """A whole run of one scenario and seed; call ``run()`` once."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        *,
        options: EngineOptions | None = None,
        agent_params: AgentParams | None = None,
        observer: Observer | None = None,
    ) -> None:
        self.scenario = scenario
        self.observer = observer
        self.seed = seed
        self.options = options or EngineOptions()
        s = scenario
        n = s.swarm.uavs
        self.n = n
        world_seq, bs_seq, agent_seqs = node_seeds(seed, n)
        params = agent_params or agent_params_from_scenario(s)
        self.params = params
        self.fleet = Fleet(n, airframe_params(s), battery_params(s), dt=s.run.physics_dt_s)
        frame = GeoFrame(s.world.origin_lat_deg, s.world.origin_lon_deg, s.world.origin_alt_m)
        drawn = draw_world(s, np.random.default_rng(world_seq))
        launch = drawn.launch
        headings = drawn.headings_deg
        self.fleet.battery[:] = drawn.battery_pct
        self.failures: dict[int, float] = dict(drawn.failures)
        for node, t in self.failures.items():
            self.fleet.set_fail_time(node - 1, t)
        self.vehicles: list[SimVehicle] = []
        for i in range(n):
            v = SimVehicle(
                self.fleet,
                i,
                frame,
                sysid=i + 1,
                home=(float(launch[i, 0]), float(launch[i, 1])),
                heading_deg=float(headings[i]),
                loiter_radius=s.swarm.loiter_radius_m,
            )
            v.start_airborne(PlaneMode.GUIDED, 0.0)
            v.events.clear()
            self.vehicles.append(v)
        self.agents = [
            UavAgent(i + 1, params, np.random.default_rng(agent_seqs[i])) for i in range(n)
        ]
        self.bs = BaseStation(params, np.random.default_rng(bs_seq))
        # Node k: 0 the BS, i + 1 UAV i.
        self.nodes: list[MeshNode] = [self.bs, *self.agents]
        self.channel = DataChannel(self.nodes, params.radio, params.radio_range_m)
        self.window = (s.run.metrics_start_s, s.run.metrics_end_s)
        self.control_bytes: dict[str, int] = {}
        self.data_tx_drain_pct_per_bit = s.energy.tx_drain_pct_per_mbit / 1e6
        self.snapshot: dict[str, Any] | None = None
        self._type_names = {int(t): t.name.lower() for t in PacketType}
        self._script_velocity = np.zeros((n, 2))
        self._mac_done = 0
        self.recorder = SwarmMetricsRecorder.from_scenario(s, seed)
        grid = params.grid
        self.target_cells = [grid.cell_of(float(e), float(nn)) for e, nn in s.target_positions]
        self.sensor = TargetSensor(grid.cell_m, self.target_cells)
        self.records: list[Record] = []
        self.dead_reported: set[int] = set()
        # Node k's true position: row 0 the BS, row i + 1 UAV i.
        self.positions = np.zeros((n + 1, 2))
        self.positions[0] = params.bs_position
        self.alive = np.ones(n + 1, dtype=np.bool_)
        self.deadlines = np.zeros(n + 1)
        self.deadlines[0] = self.bs.get_timer()
        for i, a in enumerate(self.agents):
            self.deadlines[i + 1] = a.get_timer()
        self.oracle_mode = params.oracle_connectivity
        self.frames_delivered = 0
        self.frames_sent = 0
        self.echo_limit_hits = 0
        """Instants whose control frames were still answering each other after the round
        limit (a protocol loop): the rest of that instant's frames were dropped."""
        self.echo_limit_first_s = math.nan
        # Who hears whom: told whenever positions or liveness change.
        self._gate = RangeGate(self.positions, self.alive, self.params.radio_range_m)

    # --- the loop ---------------------------------------------------------------------------

    def run(
        self,
        until: float | None = None,
        progress: Progress | None = None,
        progress_every_s: float = 50.0,
    ) -> EngineResult:
        s = self.scenario
        fleet = self.fleet
        end = s.run.duration_s if until is None else min(until, s.run.duration_s)
        steps = round(end / fleet.dt)
        progress_every = max(1, round(progress_every_s / fleet.dt))
        try:
            with ctrl_c_requests_stop() as stop:
                if fleet.steps == 0:
                    self._start()
                partial = self._loop(steps, progress, progress_every, stop)
        except KeyboardInterrupt:
            partial = True
        if partial:
            log.warning("seed %d stopped at t = %.1f s: results are partial", self.seed, fleet.time)
        return self._result(partial)

    def _start(self) -> None:
        """Time 0: the scripted start, the first telemetry, the first sample and frame."""
        if self.options.script is not None:
            self._apply_script(0.0)
        self._sense_and_tell(0.0)
        self.recorder.on_sample(
            0.0, self._uav_positions(), self.alive[1:].copy(), self._searching()
        )
        self._mac_done = 0
        if self.observer is not None:
            self.observer(self, 0.0)

    def _loop(
        self, steps: int, progress: Progress | None, progress_every: int, stop: StopRequest
    ) -> bool:
        """Steps up to ``steps``; True when a Ctrl-C came (the steps stop at the next one)."""
        fleet = self.fleet
        dt = fleet.dt
        tel_every = max(1, round(self.options.telemetry_period_s / dt))
        sample_every = max(1, round(self.options.sample_period_s / dt))
        mac_s = self.params.radio.mac_frame_s
        # Resumable: run(until=a) then run(until=b) is the same as run(until=b).
        for k in range(fleet.steps + 1, steps + 1):
            if stop.requested:
                return True
            fleet.step()
            t = k * dt
            if self.options.script is not None:
                self._apply_script(t)
            self._sync_truth()
            # The TDMA frames of (t - dt, t]. The planes have moved to t already: within a
            # step the channel uses those positions. Timers run once a step, after the
            # agents have heard their autopilots (a timer never sees stale telemetry).
            last = math.floor(t / mac_s + 1e-9)
            for f in range(self._mac_done + 1, last + 1):
                self._mac_frame(f * mac_s)
            self._mac_done = last
            if k % tel_every == 0:
                # The autopilots fly GUIDED targets: nothing of theirs needs a check
                # between two telemetry instants (AUTO missions are fw_sim's business)
                # but a death, which only a plane the fleet no longer keeps alive has.
                for i in np.flatnonzero(~fleet.alive).tolist():
                    self.vehicles[i].update(t)
                self._sense_and_tell(t)
            self._run_timers(t)
            if k % sample_every == 0:
                self.recorder.on_sample(
                    t, self._uav_positions(), self.alive[1:].copy(), self._searching()
                )
                self._maybe_snapshot(t)
                if self.observer is not None:
                    self.observer(self, t)
            if progress is not None and k % progress_every == 0:
                progress(t)
        return stop.requested

    def _result(self, partial: bool) -> EngineResult:
        t = self.fleet.time
        counters: dict[str, int] = {
            "frames_sent": self.frames_sent,
            "frames_delivered": self.frames_delivered,
            "mac_frames": self.channel.frames,
            "echo_limit_hits": self.echo_limit_hits,
        }
        ledger = PacketLedger(self.window)
        routing_counters: Counter[str] = Counter()
        for node in self.nodes:
            for key, value in node.counters.items():
                counters[key] = counters.get(key, 0) + value
            for key, value in node.radio.counters.items():
                counters[key] = counters.get(key, 0) + value
            routing_counters.update(node.routing.counters)
            ledger.merge(node.radio.ledger)
            # What is still queued is neither delivered nor lost yet; counted in the merged
            # copy only, so that the run can resume.
            for burst in node.radio.queue.peek():
                ledger.settle(IN_FLIGHT, burst, t)
        if self.snapshot is None:
            self._take_snapshot(t)
        routing = routing_metrics(
            self.records,
            ledger,
            {k: v for k, v in sorted(self.control_bytes.items())},
            self.window,
            self.n + 1,
            t,
            failures=dict(self.failures),
        )
        return EngineResult(
            self.seed,
            self._swarm_metrics().with_scalars(routing.scalars),
            self.records,
            counters,
            partial,
            t,
            dict(self.failures),
            routing.flows,
            self.snapshot,
            ledger,
            echo_limit_first_s=self.echo_limit_first_s,
            routing_counters=dict(sorted(routing_counters.items())),
        )

    def _apply_script(self, t: float) -> None:
        script = self.options.script
        assert script is not None
        pos, vel = script(t)
        self.fleet.east[:] = pos[:, 0]
        self.fleet.north[:] = pos[:, 1]
        self._script_velocity = np.asarray(vel, dtype=np.float64)

    def _sync_truth(self) -> None:
        self.positions[1:, 0] = self.fleet.east
        self.positions[1:, 1] = self.fleet.north
        self.alive[1:] = self.fleet.alive
        self._gate.new_instant()

    def _mac_frame(self, t: float) -> None:
        touched = self.channel.frame(t, self.positions, self.alive)
        if not touched:
            return
        bits = self.channel.tx_bits
        if self.data_tx_drain_pct_per_bit > 0 and bits.any():
            # Transmit energy: the radio's share of the battery drain.
            self.fleet.battery -= bits[1:] * self.data_tx_drain_pct_per_bit
            bits[:] = 0.0
        self._flush(t, sorted(touched))

    def _uav_positions(self) -> npt.NDArray[np.float64]:
        return np.column_stack([self.fleet.east, self.fleet.north])

    def _searching(self) -> npt.NDArray[np.bool_]:
        """The UAVs in the search role: only they scan cells (a target UAV's or a relay's
        laps are not coverage)."""
        return np.fromiter((a.role is Role.SEARCH for a in self.agents), np.bool_, self.n)

    def _swarm_metrics(self) -> SeedMetrics:
        # The after-targets window starts at the last target_found record.
        self.recorder.take_records(self.records)
        return self.recorder.result()

    def _sense_and_tell(self, t: float) -> None:
        """Each live agent hears its own autopilot and looks with its own sensor."""
        fleet = self.fleet
        # One conversion to Python floats per array, not one per element.
        east = fleet.east.tolist()
        north = fleet.north.tolist()
        if self.options.script is not None:
            ve = self._script_velocity[:, 0].tolist()
            vn = self._script_velocity[:, 1].tolist()
        else:
            ve = (fleet.speed * np.sin(fleet.heading)).tolist()
            vn = (fleet.speed * np.cos(fleet.heading)).tolist()
        alt = fleet.alt.tolist()
        battery = fleet.battery.tolist()
        alive = fleet.alive.tolist()
        sensor = self.sensor
        for i, agent in enumerate(self.agents):
            if not alive[i]:
                self._mark_dead(i, t)
                continue
            agent.on_telemetry(
                t, Telemetry((east[i], north[i]), (ve[i], vn[i]), alt[i], battery[i])
            )
            if agent.role is Role.SEARCH and sensor.look(agent, t, (east[i], north[i])):
                self.channel.add_source(i + 1)
                self._flush(t, [i + 1])

    def _mark_dead(self, i: int, t: float) -> None:
        node = i + 1
        if node in self.dead_reported:
            return
        self.dead_reported.add(node)
        self.alive[node] = False
        self._gate.new_instant()
        self.deadlines[node] = math.inf
        # Its radio dies with it: what it still had queued is lost.
        self.agents[i].radio_off(t)
        reason = "battery" if self.fleet.battery[i] <= 0 else "failure"
        self.records.append(Record(t, node, "uav_failed", {"reason": reason}))

    def _run_timers(self, t: float) -> None:
        due = np.flatnonzero(self.deadlines <= t + 1e-9)
        if due.size == 0:
            return
        if self.oracle_mode:
            # The named oracle option: every agent sees everyone's next waypoint (ground truth).
            view = OracleView(
                {
                    a.node_id: a.waypoint
                    for a in self.agents
                    if a.waypoint is not None and self.alive[a.node_id]
                }
            )
            for a in self.agents:
                a.oracle = view
        ran: list[int] = []
        for node in due.tolist():
            if node > 0 and not self.fleet.alive[node - 1]:
                self._mark_dead(node - 1, t)
                continue
            self.nodes[node].handle_timer(t)
            ran.append(node)
        self._flush(t, ran)

    def _flush(self, t: float, nodes: list[int]) -> None:
        """Send what ``nodes`` have to send, round by round, then re-arm and drain them."""
        outgoing = [(k, f) for k in nodes for f in self.nodes[k].frames_to_send()]
        touched = set(nodes)
        if outgoing:
            touched |= self._deliver(t, outgoing)
        for k in sorted(touched):
            node = self.nodes[k]
            if k > 0 and not self.alive[k]:
                continue
            self.deadlines[k] = node.get_timer()
            if k == 0:
                self.records.extend(node.records())
            else:
                self._drain(k - 1)

    def _deliver(self, t: float, outgoing: list[tuple[int, Frame]]) -> set[int]:
        """Deliver frames in rounds; return the nodes that got control traffic."""
        gate = self._gate
        in_window = self.window[0] <= t < self.window[1]
        touched: set[int] = set()
        nodes = self.nodes
        for _round in range(MAX_DELIVER_ROUNDS):
            answered: set[int] = set()
            gate.prepare(sender for sender, _ in outgoing)
            for sender, frame in outgoing:
                self.frames_sent += 1
                data = frame.data
                kind = data[2] if len(data) > HEADER_SIZE else -1
                if in_window:
                    name = self._type_names.get(kind, "unknown")
                    self.control_bytes[name] = self.control_bytes.get(name, 0) + len(data)
                heard = gate.receivers(sender)
                if frame.dest is None:
                    targets = heard
                elif frame.dest in heard:
                    targets = [frame.dest]
                else:
                    nodes[sender].on_unicast_failed(t, frame.dest)
                    answered.add(sender)
                    continue
                control = kind != PacketType.HELLO
                for k in targets:
                    self.frames_delivered += 1
                    nodes[k].on_frame(t, data, sender)
                    if control:
                        answered.add(k)
            touched |= answered
            outgoing = [(k, f) for k in sorted(answered) for f in nodes[k].frames_to_send()]
            if not outgoing:
                return touched
        log.error(
            "seed %d: control frames still echoing after %d rounds at t = %.3f",
            self.seed,
            MAX_DELIVER_ROUNDS,
            t,
        )
        if not self.echo_limit_hits:
            self.echo_limit_first_s = t
        self.echo_limit_hits += 1
        return touched

    def _maybe_snapshot(self, t: float) -> None:
        """The map snapshot: the first sample past the window's middle with a route up."""
        if self.snapshot is not None or t < 0.5 * (self.window[0] + self.window[1]):
            return
        if any(a.routing.active_route(a.node_id) for a in self.agents if self.alive[a.node_id]):
            self._take_snapshot(t)

    def _take_snapshot(self, t: float) -> None:
        alive = [k for k in range(self.n + 1) if self.alive[k]]
        self.snapshot = assemble_snapshot(
            t,
            {k: route_map_part(self.nodes[k], t) for k in alive},
            {k: (float(self.positions[k, 0]), float(self.positions[k, 1])) for k in alive},
            self.scenario.target_positions,
            self.params.grid.cell_m,
        )

    def _drain(self, i: int) -> None:
        """Carry agent i's commands to its autopilot and keep its records."""
        agent = self.agents[i]
        v = self.vehicles[i]
        for cmd in agent.commands():
            if isinstance(cmd, GoTo):
                ok = v.guided_goto(Target(cmd.aim[0], cmd.aim[1], cmd.altitude_m), v.fleet.time)
            elif isinstance(cmd, Loiter):
                ok = v.guided_goto(
                    Target(cmd.centre[0], cmd.centre[1], cmd.altitude_m),
                    v.fleet.time,
                    radius=cmd.radius_m,
                    clockwise=cmd.clockwise,
                )
            else:  # pragma: no cover - the Command union is closed
                ok = False
            if not ok:
                log.warning("UAV %d: autopilot refused %s", i + 1, cmd)
        self.records.extend(agent.records())


def run_seed(
    scenario: Scenario, seed: int, progress: Progress | None = None, **kwargs: Any
) -> EngineResult:
    """Build and run one engine (the unit of work of ``gcs simulate``)."""
    return SwarmEngine(scenario, seed, **kwargs).run(progress=progress)
