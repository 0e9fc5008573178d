"""``gcs run``: one multiprocess SITL run, with the ground station as base station and clock.

Processes (all on loopback):

- this one: the Zenoh router (in-process), the BS role (the same core as the engine's BS, on
  the mesh like any node), the run clock, the channel emulator (the TDMA shares of the radio
  model, from the nodes' reported backlogs and the vehicles' true positions), the telemetry
  monitor (every vehicle's MAVLink stream: ground truth and one .tlog per UAV) and the
  metrics;
- one ``fw-sim`` with every vehicle, in lockstep (it steps only when told to);
- one ``uav-agent --lockstep`` per UAV, flying its vehicle over MAVLink and talking to the
  others over the range-gated Zenoh mesh.

A tick of ``run.physics_dt_s``: fw-sim steps to ``t``; for each MAC frame in the tick, a DATA
phase (the nodes report their backlog) and a SERVE phase (each sends its share); a STEP phase
(telemetry, sensor, timers); DELIVER rounds at ``t`` while control packets answer each other.
A phase ends when every live node has acknowledged it (:mod:`uav_agent.sitl.protocol`).

Failures: a UAV drawn to fail (the same draw as the engine's) dies in fw-sim at its time
(``fail_time_s`` in the layout) and its agent is stopped at the first tick at or after it; an
agent that crashes or stops answering counts as a failure, its vehicle is killed, and the run
goes on, its status ``degraded`` (metrics.json ``status`` and ``reasons``: see
:mod:`gcs.results.status`). Ctrl-C (or SIGTERM) ends the run at the current tick: the nodes
still send their reports and the results are written, marked partial. Every child is stopped
on every exit.

Authentication (``docs/security.md``): each run makes a fresh run key, writes it to a
mode-0600 file in a private directory (mode 0700, removed at the end) and gives the agents
its path, never the key, on their command line. The router admits only sessions with the
user and password derived from it; every mesh frame and run-control message carries its
tag. What the receivers dropped for authentication is ``SitlRun.auth_rejected`` and
``extra.sitl.auth_rejected`` in metrics.json.
"""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import math
import shutil
import socket
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fw_sim.geo import GeoFrame
from gcs.engine.channel import shares_by_node
from gcs.engine.swarm import EngineResult
from gcs.engine.world import World, airframe_params, battery_params, draw_world
from gcs.metrics import SwarmMetricsRecorder
from gcs.metrics.routing import routing_metrics
from gcs.results.atomic import atomic_write_text
from gcs.results.snapshot import assemble_snapshot
from gcs.results.status import Reason, describe_exit
from gcs.simulate import write_run
from gcs.sitl.children import Children
from gcs.sitl.monitor_thread import BackgroundMonitor
from gcs.sitl.telemetry import TelemetryMonitor
from uav_agent.adapters.zenoh_mesh import ZenohMesh, close_session, open_router
from uav_agent.adapters.zenoh_sync import SyncServer
from uav_agent.config import Scenario, dump_scenario_yaml
from uav_agent.config.schema import MAX_UAVS
from uav_agent.core.agent import Role
from uav_agent.core.base_station import BaseStation
from uav_agent.core.io import Record
from uav_agent.core.params import agent_params_from_scenario
from uav_agent.core.seeds import node_seeds
from uav_agent.radio.ledger import PacketLedger
from uav_agent.security.keys import (
    RunKey,
    write_key_file,
    write_signing_key_file,
    write_zenoh_dictionary,
)
from uav_agent.security.replay import auth_rejected
from uav_agent.sitl.holdback import Holdback
from uav_agent.sitl.node_driver import NodeDriver
from uav_agent.sitl.protocol import Ack, OracleFrame, Phase, PhaseKind, Report

log = logging.getLogger(__name__)

BS_ID = 0
CHILD_CHECK_TICKS = 5
"""Ticks between two looks at the children (a crash is also noticed by a missing answer)."""
SAMPLE_PERIOD_S = 1.0
"""How often the metrics sample the ground truth (the engine's default)."""
MAX_ROUNDS = 1000
"""DELIVER rounds at one instant before the run gives up on an echo (logged)."""


class SitlError(RuntimeError):
    """The run could not start (a child failed to come up) or lost its simulator.

    ``code`` is the reason code metrics.json gives it (:mod:`gcs.results.status`).
    """

    def __init__(self, message: str, code: str = "sim_error") -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True, slots=True)
class SitlOptions:
    out_dir: Path
    seed: int
    speedup: float | None = None
    """Run clock pace, simulated seconds per wall second; None: as fast as lockstep goes."""
    zenoh_endpoint: str | None = None
    """The router's listen endpoint; None: a free loopback port."""
    base_port: int | None = None
    """fw-sim's first vehicle UDP port (one per vehicle); None: a free block."""
    duration_s: float | None = None
    """Simulated seconds to run; None: the scenario's ``run.duration_s``."""
    connect_timeout_s: float = 120.0
    """Wall seconds for fw-sim and every agent to come up."""
    ack_timeout_s: float = 30.0
    """Wall seconds a live agent may take over one phase before it counts as hung."""
    signing_key: bytes | None = None
    agent_log_level: str = "WARNING"
    tlogs: bool = True
    full_telemetry: bool = False
    """Keep every stream of fw-sim's vehicles (ATTITUDE, VFR_HUD...: for a ground station
    watching live); by default the agents turn off what they do not read."""
    run_key: RunKey | None = None
    """The run key; None: a fresh one (``secrets``). Given only by tests that play an
    insider."""
    fork_agents: bool = True
    """Fork every agent from one zygote that imported the agent's code once
    (:mod:`gcs.sitl.zygote`: about 0.5 CPU s less per agent); False: one interpreter each
    (``python -m uav_agent.cli``). Same agents, same results either way."""
    observer: Callable[[Any, float], None] | None = None
    """Called with the runner at every metrics sample; it must only read (the map's frames:
    ``gcs.sitl.live_feed``)."""


@dataclass(slots=True)
class _Uav:
    node: int
    live: bool = True
    failed_at: float | None = None
    reason: str | None = None
    report: dict[str, Any] | None = None


@dataclass(slots=True)
class LiveStatus:
    """What the live line shows."""

    t: float = 0.0
    flows: int = 0
    flows_up: int = 0
    generated: int = 0
    delivered: int = 0
    live: int = 0
    failed: int = 0
    pids: dict[str, int] = field(default_factory=dict)
    """The running children by name (fw-sim, uavNNN): for tools that watch them."""
    vehicle_ports: list[int] = field(default_factory=list)
    """fw-sim's UDP port of vehicle k at index k - 1 (where a ground station can watch it)."""
    zenoh_endpoint: str = ""

    @property
    def pdr(self) -> float:
        return 100.0 * self.delivered / self.generated if self.generated else math.nan


@dataclass(slots=True)
class SitlRun:
    scenario: Scenario
    options: SitlOptions
    on_progress: Callable[[LiveStatus], None] | None = None
    status: LiveStatus = field(default_factory=LiveStatus)
    counters: dict[str, int] = field(default_factory=dict)
    reasons: tuple[Reason, ...] = ()
    """What went wrong (metrics.json's ``reasons``), once :meth:`run` has returned or raised."""
    auth_rejected: int = 0
    """Messages the run's receivers (BS, ground station, agents) dropped for a bad or
    missing tag, an unknown sender or a replay: an outsider's traffic was seen if > 0."""

    def run(self) -> EngineResult:
        """Run, write the results folder, stop everything; the result (partial on Ctrl-C)."""
        runner = _Runner(self.scenario, self.options, self.on_progress, self.status)
        try:
            return runner.run()
        finally:
            runner.shutdown()
            self.counters = dict(runner.counters)
            self.reasons = tuple(runner.reasons)
            self.auth_rejected = auth_rejected(self.counters)


def _tally(raw: object) -> Counter[str]:
    """A final report's counts (``counters``, ``routing_counters``, ``control_bytes``):
    name -> non-negative integer; anything else in it is left out (it crossed a socket)."""
    out: Counter[str] = Counter()
    if isinstance(raw, dict):
        for key, value in raw.items():
            if isinstance(key, str) and type(value) is int and value >= 0:
                out[key] = value
    return out


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _free_udp_block(count: int) -> int:
    """A base port with ``count`` consecutive free UDP ports after it (best effort)."""
    rng = np.random.default_rng()
    for _ in range(50):
        base = int(rng.integers(20000, 60000 - count))
        socks: list[socket.socket] = []
        try:
            for k in range(count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise SitlError(f"no block of {count} free UDP ports found on 127.0.0.1")


class _Runner:
    def __init__(
        self,
        scenario: Scenario,
        options: SitlOptions,
        on_progress: Callable[[LiveStatus], None] | None,
        status: LiveStatus,
    ) -> None:
        self.s = scenario
        self.o = options
        self.on_progress = on_progress
        self.status = status
        self.counters: dict[str, int] = {}
        self.reasons: list[Reason] = []
        """Everything that went wrong that the scenario did not ask for, in order."""
        s = scenario
        self.n = s.swarm.uavs
        if self.n > MAX_UAVS:  # a Scenario built without the loader, which refuses it
            raise SitlError(f"swarm.uavs: at most {MAX_UAVS} UAVs, one MAVLink system id each")
        self.params = agent_params_from_scenario(s)
        self.dt = s.run.physics_dt_s
        self.end = s.run.duration_s if options.duration_s is None else options.duration_s
        self.end = min(self.end, s.run.duration_s)
        world_seq, bs_seq, _ = node_seeds(options.seed, self.n)
        self.world: World = draw_world(s, np.random.default_rng(world_seq))
        self.bs = BaseStation(self.params, np.random.default_rng(bs_seq))
        self.bs_driver = NodeDriver(self.bs)
        self.geo = GeoFrame(s.world.origin_lat_deg, s.world.origin_lon_deg, s.world.origin_alt_m)
        self.out = options.out_dir
        self.sitl_dir = self.out / "sitl"
        self.children = Children()
        self.router: Any = None
        self.sync: SyncServer | None = None
        self.bs_mesh: ZenohMesh | None = None
        self.monitor: BackgroundMonitor | None = None
        self.fw_sock: socket.socket | None = None
        self.fw_addr: tuple[str, int] | None = None
        self.uavs: dict[int, _Uav] = {}
        self.seq = 0
        self.records: list[Record] = []
        self.recorder = SwarmMetricsRecorder.from_scenario(s, options.seed)
        self.searching = np.ones(self.n, dtype=np.bool_)
        """Per UAV, in the search role as its latest Ack says (only searchers scan)."""
        self.roles: list[Role] = [Role.SEARCH] * self.n
        """Per UAV, its role as its latest Ack says."""
        self.busy: set[int] = set()
        self.oracle_mode = self.params.oracle_connectivity
        """The named oracle option: serve the global view before each STEP phase."""
        self.waypoints: dict[int, tuple[float, float]] = {}
        """Each UAV's next waypoint from its latest Ack (oracle mode only)."""
        self.sent: dict[int, int] = dict.fromkeys(range(self.n + 1), 0)
        """Each node's frames sent so far, from its latest acknowledgement."""
        self.bs_holdback = Holdback()
        self._pos_cache: tuple[float, np.ndarray[Any, np.dtype[np.float64]]] | None = None
        self.generated: dict[int, int] = {}
        self.routes_up: set[int] = set()
        self.t = 0.0
        self.window = (s.run.metrics_start_s, s.run.metrics_end_s)
        self.snap_at = 0.5 * (self.window[0] + self.window[1])
        """When the route map is drawn: each agent snapshots its part at its first STEP here."""
        self.bs_snapshot: dict[str, Any] | None = None
        self.snap_positions: dict[int, tuple[float, float]] | None = None
        """The vehicles' true positions at the snapshot (the monitor's ground truth)."""
        self.key = options.run_key if options.run_key is not None else RunKey.generate()
        self.private: Path | None = None
        """The run's private directory (mode 0700): the key file, the router's users."""

    # --- start ------------------------------------------------------------------------------

    def _start(self) -> None:
        s, o = self.s, self.o
        self.sitl_dir.mkdir(parents=True, exist_ok=True)
        tlog_dir = self.out / "tlogs" if o.tlogs else None
        scenario_file = self.sitl_dir / "scenario.yaml"
        atomic_write_text(scenario_file, dump_scenario_yaml(s))
        layout_file = self.sitl_dir / "layout.json"
        atomic_write_text(layout_file, json.dumps(self._layout(), indent=1))
        endpoint = o.zenoh_endpoint or f"tcp/127.0.0.1:{_free_port()}"
        self.private = Path(tempfile.mkdtemp(prefix="gcs-run-"))  # mode 0700
        key_file = self.private / "run.key"
        write_key_file(key_file, self.key)
        users = self.private / "zenoh-users"
        write_zenoh_dictionary(users, self.key)
        # By path only: a key on a command line is readable by every process on the host.
        signing_argv: list[str] = []
        if o.signing_key is not None:
            signing_file = self.private / "mavlink.key"
            write_signing_key_file(signing_file, o.signing_key)
            signing_argv = ["--signing-key-file", str(signing_file)]
        self.router = open_router(endpoint, dictionary_file=users)
        self.sync = SyncServer(self.router, key=self.key, nodes=range(1, self.n + 1))
        radius = self.params.radio_range_m
        self.bs_mesh = ZenohMesh(
            BS_ID,
            None,
            radius,
            cell_m=max(1000.0, radius),
            session=self.router,
            position=self.params.bs_position,
            key=self.key,
            senders=range(self.n + 1),
        )
        sysids = list(range(1, self.n + 1))
        self.monitor = BackgroundMonitor(
            TelemetryMonitor(
                self.geo,
                sysids,
                tlog_dir=tlog_dir,
                unix_time_at_start=time.time(),
                signing_key=o.signing_key,
            )
        )
        base = o.base_port if o.base_port is not None else _free_udp_block(self.n)
        ready = self.sitl_dir / "fw_sim.ready.json"
        ready.unlink(missing_ok=True)
        mon_host, mon_port = self.monitor.address
        fw_argv = [
            sys.executable,
            "-m",
            "fw_sim.cli",
            "--layout",
            str(layout_file),
            "--origin",
            f"{self.geo.origin_lat},{self.geo.origin_lon},{self.geo.origin_alt}",
            "--airborne",
            "GUIDED",
            "--base-port",
            str(base),
            "--port-step",
            "1",
            "--gcs",
            f"{mon_host}:{mon_port}",
            "--lockstep-port",
            "0",
            "--ready-file",
            str(ready),
            "--dt",
            str(self.dt),
            "--seed",
            str(o.seed),
            "--log-level",
            "WARNING",
        ]
        fw_argv += signing_argv
        self.children.start("fw-sim", fw_argv, self.sitl_dir / "fw_sim.log")
        info = self._wait_ready(ready, o.connect_timeout_s)
        ports = [int(p) for p in info["ports"]]
        self.status.vehicle_ports = ports
        self.status.zenoh_endpoint = endpoint
        log.info(
            "fw-sim vehicles on UDP 127.0.0.1:%d..%d, Zenoh router on %s, logs in %s",
            ports[0],
            ports[-1],
            endpoint,
            self.sitl_dir,
        )
        self.fw_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.fw_sock.bind(("127.0.0.1", 0))
        self.fw_addr = ("127.0.0.1", int(info["lockstep_port"]))
        for node in sysids:
            port = ports[node - 1]
            self.uavs[node] = _Uav(node)
            argv = [
                "--sysid",
                str(node),
                "--mavlink",
                f"udpout:127.0.0.1:{port}",
                "--zenoh",
                endpoint,
                "--key-file",
                str(key_file),
                "--scenario",
                str(scenario_file),
                "--seed",
                str(o.seed),
                "--lockstep",
                "--connect-timeout",
                str(o.connect_timeout_s),
                "--phase-timeout",
                str(max(60.0, 2 * o.ack_timeout_s)),
                "--log-level",
                o.agent_log_level,
            ]
            argv += signing_argv
            if not o.full_telemetry:
                argv.append("--lean-streams")
            self.children.start_agent(
                f"uav{node:03d}", argv, self.sitl_dir / f"uav{node:03d}.log", fork=o.fork_agents
            )
        self._wait_agents(o.connect_timeout_s)

    def _layout(self) -> dict[str, Any]:
        s, w = self.s, self.world
        af = airframe_params(s)
        bp = battery_params(s)
        return {
            "version": 1,
            "airframe": {
                "cruise_speed": af.cruise_speed,
                "min_speed": af.min_speed,
                "max_speed": af.max_speed,
                "max_bank_deg": af.max_bank_deg,
                "roll_rate_deg_s": af.roll_rate_deg_s,
                "l1_period": af.l1_period,
                "cruise_altitude": af.cruise_altitude,
            },
            "battery": {
                "idle_rate": bp.idle_rate,
                "speed_rate": bp.speed_rate,
                "bank_rate": bp.bank_rate,
            },
            "loiter_radius": s.swarm.loiter_radius_m,
            "vehicles": [
                {
                    "sysid": i + 1,
                    "east": float(w.launch[i, 0]),
                    "north": float(w.launch[i, 1]),
                    "heading_deg": float(w.headings_deg[i]),
                    "battery_pct": float(w.battery_pct[i]),
                    "fail_time_s": w.failures.get(i + 1),
                }
                for i in range(self.n)
            ],
        }

    def _wait_ready(self, ready: Path, timeout_s: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if ready.exists():
                data: dict[str, Any] = json.loads(ready.read_text())
                return data
            child = self.children.children["fw-sim"]
            if child.returncode is not None:
                raise SitlError(
                    f"fw-sim exited with {describe_exit(child.returncode)} before it was "
                    f"ready: {self.children.tail('fw-sim', 3)}",
                    "fw_sim_exited",
                )
            time.sleep(0.05)
        raise SitlError(f"fw-sim not ready after {timeout_s:.0f} s (log: {self.sitl_dir})")

    def _wait_agents(self, timeout_s: float) -> None:
        assert self.sync is not None and self.monitor is not None
        waiting = set(self.uavs)
        deadline = time.monotonic() + timeout_s
        while waiting and time.monotonic() < deadline:
            self.monitor.poll(0.0)
            ack = self.sync.recv_ack(0.2)
            if ack is not None and ack.seq == 0:
                waiting.discard(ack.node_id)
            for child in self.children.exited():
                node = self._node_of(child.name)
                if node is not None and node in waiting:
                    waiting.discard(node)
                    self._fail(node, 0.0, "crash", kill_vehicle=True)
                    how = describe_exit(child.returncode)
                    log.error(
                        "%s exited (%s) before it was ready: %s",
                        child.name,
                        how,
                        self.children.tail(child.name, 3),
                    )
                    self._incident("uav_not_ready", f"{child.name} exited with {how} at start-up")
                elif child.name == "fw-sim":
                    raise SitlError(
                        f"fw-sim exited with {describe_exit(child.returncode)} at start-up: "
                        f"{self.children.tail('fw-sim', 3)}",
                        "fw_sim_exited",
                    )
        for node in sorted(waiting):
            log.error("uav%03d not ready after %.0f s: stopped", node, timeout_s)
            self._fail(node, 0.0, "crash", kill_vehicle=True)
            self._incident("uav_not_ready", f"uav{node:03d} not ready after {timeout_s:.0f} s")
        if not any(u.live for u in self.uavs.values()):
            raise SitlError(f"no agent came up (logs: {self.sitl_dir})")

    @staticmethod
    def _node_of(name: str) -> int | None:
        return int(name[3:]) if name.startswith("uav") else None

    # --- the clock --------------------------------------------------------------------------

    def run(self) -> EngineResult:
        partial = False
        error: SitlError | None = None
        try:
            self._start()
            # As in the agents: what start-up built stays; collect the young less often.
            gc.freeze()
            previous = gc.get_threshold()
            gc.set_threshold(20_000, 20, 20)
            try:
                self._loop()
            finally:
                gc.set_threshold(*previous)
                gc.unfreeze()
        except KeyboardInterrupt:
            partial = True
            log.warning("stopped at t = %.1f s: the results are partial", self.t)
            self._incident("interrupted", f"stopped by Ctrl-C or SIGTERM at t = {self.t:.1f} s")
        except SitlError as err:
            if not self.uavs:
                raise  # nothing started: nothing to write
            partial, error = True, err
            log.error("run stopped at t = %.1f s: %s", self.t, err)
            self._incident(err.code, f"run stopped at t = {self.t:.1f} s: {err}")
        result = self._finish(partial)
        if error is not None:
            raise error
        return result

    def _loop(self) -> None:
        assert self.monitor is not None
        dt = self.dt
        steps = round(self.end / dt)
        sample_every = max(1, round(SAMPLE_PERIOD_S / dt))
        mac_s = self.params.radio.mac_frame_s
        mac_done = 0
        wall0 = time.monotonic()
        self._sample(0.0)
        for k in range(1, steps + 1):
            t = k * dt
            self.t = t
            if self.o.speedup is not None:
                lag = t / self.o.speedup - (time.monotonic() - wall0)
                if lag > 0:
                    time.sleep(lag)
            self._step_sim(t)
            self.monitor.set_now(t)
            self._failures_due(t, check_children=k % CHILD_CHECK_TICKS == 0)
            last = math.floor(t / mac_s + 1e-9)
            for f in range(mac_done + 1, last + 1):
                self._mac_frame(f * mac_s, t)
            mac_done = last
            self._rounds(PhaseKind.STEP, t)
            if self.bs_snapshot is None and t >= self.snap_at:
                self.bs_snapshot = self.bs_driver.snapshot(t)
                self.snap_positions = self._live_positions()
            if k % sample_every == 0:
                self._sample(t)
            if self.on_progress is not None:
                self._status(t)

    def _step_sim(self, t: float) -> None:
        assert self.fw_sock is not None and self.fw_addr is not None
        msg = f"STEP {t:.6f}".encode()
        self.fw_sock.sendto(msg, self.fw_addr)
        self.fw_sock.settimeout(5.0)
        for _ in range(20):
            try:
                data, _ = self.fw_sock.recvfrom(256)
            except TimeoutError:
                code = self.children.children["fw-sim"].returncode
                if code is not None:
                    raise SitlError(
                        f"fw-sim exited with {describe_exit(code)} at t = {t:.1f} s: "
                        f"{self.children.tail('fw-sim', 3)}",
                        "fw_sim_exited",
                    ) from None
                self.fw_sock.sendto(msg, self.fw_addr)
                continue
            if data.startswith(b"DONE"):
                return
            if data.startswith(b"ERR"):
                raise SitlError(f"fw-sim refused {msg.decode()}: {data.decode(errors='replace')}")
        raise SitlError(f"fw-sim did not step to t = {t:.1f} s")

    def _mac_frame(self, tf: float, t: float) -> None:
        if not self.busy:
            return
        acks = self._phase(PhaseKind.DATA, tf)
        queued = {k: a for k, a in acks.items() if a.backlog > 0}
        backlog = {k: a.backlog for k, a in queued.items()}
        shares = shares_by_node(
            backlog,
            {k: a.due for k, a in queued.items() if a.due is not None},
            {k: a.data_to for k, a in queued.items()},
            self._positions() if backlog else np.zeros((0, 2)),
            self._live_nodes(),
            self.params.radio_range_m,
            self.params.radio,
        )
        if shares:
            self._rounds(PhaseKind.SERVE, tf, shares)

    def _rounds(self, kind: PhaseKind, t: float, shares: dict[int, float] | None = None) -> None:
        acks = self._phase(kind, t, shares)
        for _ in range(MAX_ROUNDS):
            if not any(a.control for a in acks.values()):
                return
            acks = self._phase(PhaseKind.DELIVER, t, nodes=self._hearers(acks))
        log.error("control frames still echoing after %d rounds at t = %.3f", MAX_ROUNDS, t)
        if not any(r.code == "echo_limit" for r in self.reasons):
            self._incident("echo_limit", f"control frames still echoing at t = {t:.3f} s")
        self.counters["echo_limit"] = self.counters.get("echo_limit", 0) + 1

    def _hearers(self, acks: dict[int, Ack]) -> tuple[int, ...]:
        """Who can have heard the control frames of a phase: the unicasts' destinations and
        every node within R of a node that broadcast one (true positions, with a metre to
        spare). Only they take part in the next DELIVER round; the others would hear
        nothing in it (what they heard earlier waits, held, for their next phase)."""
        nodes = {d for a in acks.values() for d in a.control_to}
        senders = [k for k, a in acks.items() if a.control_broadcast]
        if senders:
            pos = self._positions()
            live = np.asarray(self._live_nodes())
            r = self.params.radio_range_m + 1.0
            for k in senders:
                d = pos[live] - pos[k]
                nodes.update(live[(d * d).sum(axis=1) <= r * r].tolist())
        return tuple(sorted(nodes))

    def _phase(
        self,
        kind: PhaseKind,
        t: float,
        shares: dict[int, float] | None = None,
        nodes: tuple[int, ...] | None = None,
    ) -> dict[int, Ack]:
        """Publish one phase, run the BS's part of it, gather every live node's answer."""
        assert self.sync is not None
        self.seq += 1
        if kind is PhaseKind.DATA:
            nodes = tuple(sorted(self.busy))
        elif kind is PhaseKind.SERVE:
            nodes = tuple(sorted(k for k, v in (shares or {}).items() if v > 0))
        phase = Phase(self.seq, t, kind, dict(shares or {}), self._marks(), nodes)
        if kind is PhaseKind.STEP and self.oracle_mode:
            self.sync.publish_oracle(self._oracle_frame())
        self.sync.publish(phase)
        acks: dict[int, Ack] = {}
        if phase.takes_part(BS_ID):
            acks[BS_ID] = self._bs_phase(phase)
        else:
            self.bs_holdback.note(phase.marks)
        waiting = {u.node for u in self.uavs.values() if u.live and phase.takes_part(u.node)}
        deadline = time.monotonic() + self.o.ack_timeout_s
        while waiting:
            ack = self.sync.recv_ack(min(1.0, max(0.0, deadline - time.monotonic())))
            if ack is not None:
                if ack.seq == self.seq and ack.node_id in waiting:
                    waiting.discard(ack.node_id)
                    acks[ack.node_id] = ack
                continue
            self._check_children(t)
            waiting = {k for k in waiting if self.uavs[k].live}
            if time.monotonic() >= deadline:
                for node in sorted(waiting):
                    log.error("uav%03d did not answer phase %d in time: stopped", node, self.seq)
                    self._fail(node, t, "hung", kill_vehicle=True)
                    self._incident(
                        "uav_hung",
                        f"uav{node:03d} did not answer phase {self.seq} within "
                        f"{self.o.ack_timeout_s:g} s at t = {t:.1f} s: failed by the ground "
                        "station",
                    )
                waiting.clear()
        self._account(acks)
        return acks

    def _marks(self) -> dict[int, int]:
        """Every node's watermark: a node skipped by some phases still knows them all."""
        return dict(self.sent)

    def _bs_hear(self, phase: Phase) -> None:
        assert self.bs_mesh is not None
        due = self.bs_holdback.release(phase.marks, self.bs_mesh.receive())
        self.bs_driver.on_frames(phase.t, self.bs_mesh.gate(due, self.params.bs_position))

    def _bs_phase(self, phase: Phase) -> Ack:
        assert self.bs_mesh is not None
        now = phase.t
        position = self.params.bs_position
        self._bs_hear(phase)
        result = self.bs_driver.run_phase(phase)
        for frame in result.frames:
            self.bs_mesh.send(now, position, frame)
        self.records.extend(self.bs_driver.records())
        return Ack(
            BS_ID,
            phase.seq,
            result.control,
            result.backlog,
            result.busy,
            result.bursts_to,
            sent=self.bs_mesh.frames_sent,
            control_to=result.control_to,
            control_broadcast=result.control_broadcast,
            due=result.due,
            data_to=result.data_to,
        )

    def _account(self, acks: dict[int, Ack]) -> None:
        # In node order, and the receivers of bursts after every node's own word, so that
        # the next phase's participants never depend on the order the answers came in.
        for k, a in sorted(acks.items()):
            self.sent[k] = a.sent
            if k != BS_ID:
                self.searching[k - 1] = a.role is Role.SEARCH
                self.roles[k - 1] = a.role
                if a.waypoint is not None:
                    self.waypoints[k] = a.waypoint
            if a.busy or a.backlog:
                self.busy.add(k)
            else:
                self.busy.discard(k)
        for _, a in sorted(acks.items()):
            self.busy.update(a.bursts_to)
        for k, a in sorted(acks.items()):
            if a.generated:  # a source's STEP answer: its count and its route, both current
                self.generated[k] = a.generated
                if a.route:
                    self.routes_up.add(k)
                else:
                    self.routes_up.discard(k)
        self.busy = {k for k in self.busy if k == BS_ID or (k in self.uavs and self.uavs[k].live)}
        assert self.sync is not None
        for report in self.sync.reports():
            self._take(report)

    def _take(self, report: Report) -> None:
        for t, node, kind, details in report.records:
            self.records.append(Record(t, node, kind, details))
        if report.final is not None and report.node_id in self.uavs:
            self.uavs[report.node_id].report = report.final

    # --- truth, failures --------------------------------------------------------------------

    def _oracle_frame(self) -> OracleFrame:
        """The named oracle option's global view for the STEP phase ``self.seq``: the live
        UAVs' next waypoints as their latest Acks said (the engine builds the same from its
        agents before their timers run)."""
        return OracleFrame(
            self.seq,
            {k: wp for k, wp in sorted(self.waypoints.items()) if self.uavs[k].live},
        )

    def _positions(self) -> np.ndarray[Any, np.dtype[np.float64]]:
        """Every node's true position at the current tick (row 0 the BS), read from the
        monitor once per tick: the vehicles do not move between two steps."""
        if self._pos_cache is not None and self._pos_cache[0] == self.t:
            return self._pos_cache[1]
        assert self.monitor is not None
        pos = np.zeros((self.n + 1, 2))
        pos[0] = self.params.bs_position
        heard = self.monitor.positions_at(self.t, list(range(1, self.n + 1)))
        # Before its first report a vehicle is where the layout launched it.
        pos[1:] = np.where(np.isnan(heard), self.world.launch, heard)
        self._pos_cache = (self.t, pos)
        return pos

    def _live_nodes(self) -> list[int]:
        """The BS and every live UAV, in node order."""
        return [BS_ID, *(u.node for u in self.uavs.values() if u.live)]

    def _live_positions(self) -> dict[int, tuple[float, float]]:
        pos = self._positions()
        return {k: (float(pos[k, 0]), float(pos[k, 1])) for k in self._live_nodes()}

    def _alive(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        return np.asarray([self.uavs[k].live for k in range(1, self.n + 1)], dtype=np.bool_)

    def _sample(self, t: float) -> None:
        self.recorder.on_sample(t, self._positions()[1:], self._alive(), self.searching)
        if self.o.observer is not None:
            self.o.observer(self, t)

    def _failures_due(self, t: float, *, check_children: bool) -> None:
        for node, when in self.world.failures.items():
            uav = self.uavs.get(node)
            if uav is not None and uav.live and when <= t + 1e-9:
                self._fail(node, t, "failure", kill_vehicle=False)
        if check_children:
            self._check_children(t)

    def _check_children(self, t: float) -> None:
        for child in self.children.exited():
            how = describe_exit(child.returncode)
            if child.name == "fw-sim":
                raise SitlError(
                    f"fw-sim exited with {how} at t = {t:.1f} s: {self.children.tail('fw-sim', 3)}",
                    "fw_sim_exited",
                )
            node = self._node_of(child.name)
            if node is not None and self.uavs[node].live:
                log.error(
                    "%s exited with %s at t = %.1f s: counted as a UAV failure",
                    child.name,
                    how,
                    t,
                )
                self._fail(node, t, "crash", kill_vehicle=True)
                self._incident("uav_crashed", f"{child.name} exited with {how} at t = {t:.1f} s")

    def _incident(self, code: str, detail: str) -> None:
        """Something the scenario did not ask for went wrong: it sets the run's status."""
        self.reasons.append(Reason(code, " ".join(detail.split())))  # one line (a log tail)

    def _fail(self, node: int, t: float, reason: str, *, kill_vehicle: bool) -> None:
        uav = self.uavs[node]
        if not uav.live:
            return
        uav.live = False
        uav.failed_at = t
        uav.reason = reason
        self.busy.discard(node)
        self.records.append(Record(t, node, "uav_failed", {"reason": reason}))
        self.counters[f"uav_{reason}"] = self.counters.get(f"uav_{reason}", 0) + 1
        if kill_vehicle and self.monitor is not None:
            # Its plane dies with it: nothing flies on without its companion computer.
            self.monitor.set_param(node, "SIM_FAIL_TIME", max(t, 1e-3))
        self.children.stop(f"uav{node:03d}", grace_s=5.0)

    # --- the end ----------------------------------------------------------------------------

    def _finish(self, partial: bool) -> EngineResult:
        if self.sync is not None:
            if self.seq > 0 and not partial:
                # One last round, so that every burst sent is heard and acknowledged before
                # the nodes settle their ledgers.
                self._phase(PhaseKind.DELIVER, self.t)
            self.seq += 1
            end = Phase(self.seq, self.t, PhaseKind.END, marks=self._marks())
            if self.bs_mesh is not None:
                self._bs_hear(end)
            self.sync.publish(end)
            self._collect_reports(10.0)
        missing = [u.node for u in self.uavs.values() if u.report is None]
        if missing:
            self.counters["reports_missing"] = len(missing)
            log.warning("no final report from %d agent(s): %s", len(missing), missing)
        # A crashed or hung agent cannot report (its reason says so already); any other
        # missing report is an agent lost at the end.
        unexplained = [
            u.node for u in self.uavs.values() if u.report is None and u.reason in (None, "failure")
        ]
        if unexplained and not partial:
            names = ", ".join(f"uav{k:03d}" for k in unexplained)
            self._incident("reports_missing", f"no final report from {names}")
        ledger = PacketLedger(self.window)
        control: Counter[str] = Counter()
        counters: Counter[str] = Counter(self.counters)
        counters["phases"] = self.seq
        routing_counters: Counter[str] = Counter()
        bs_final = self.bs_driver.final_report(self.t)
        for final in [bs_final, *(u.report for u in self.uavs.values() if u.report)]:
            assert final is not None
            ledger.merge(PacketLedger.from_dict(final["ledger"]))
            control.update(_tally(final.get("control_bytes")))
            counters.update(_tally(final.get("counters")))
            routing_counters.update(_tally(final.get("routing_counters")))
        if self.sync is not None:
            for key, v in self.sync.counters.items():
                counters[f"sync_{key}"] = counters.get(f"sync_{key}", 0) + v
        if self.bs_mesh is not None:
            for key, v in self.bs_mesh.counters.items():
                counters[f"bs_mesh_{key}"] = counters.get(f"bs_mesh_{key}", 0) + v
        if self.bs_holdback.late:
            counters["bs_holdback_auth_late"] = self.bs_holdback.late
        if self.monitor is not None:
            for key, v in self.monitor.counters.items():
                counters[f"monitor_{key}"] = counters.get(f"monitor_{key}", 0) + v
        self.counters = dict(counters)
        rejected = auth_rejected(counters)
        if rejected:
            self._incident("auth_rejected", f"{rejected} frame(s) failed authentication")
        failures = {u.node: t for u in self.uavs.values() if (t := u.failed_at) is not None}
        self.records.sort(key=lambda r: (r.time_s, r.node_id))
        routing = routing_metrics(
            self.records,
            ledger,
            dict(sorted(control.items())),
            self.window,
            self.n + 1,
            self.t,
            failures=failures,
        )
        # The after-targets window starts at the last target_found record.
        self.recorder.take_records(self.records)
        result = EngineResult(
            self.o.seed,
            self.recorder.result().with_scalars(routing.scalars),
            self.records,
            counters,
            partial,
            self.t,
            failures,
            routing.flows,
            self._snapshot(),
            ledger,
            routing_counters=dict(sorted(routing_counters.items())),
        )
        if self.uavs:
            more = {
                "sitl": {
                    "mode": "lockstep" if self.o.speedup is None else f"paced x{self.o.speedup}",
                    "phases": self.seq,
                    "failures": {
                        str(u.node): {"t": u.failed_at, "reason": u.reason}
                        for u in self.uavs.values()
                        if u.failed_at is not None
                    },
                    "reports_missing": missing,
                    "auth_rejected": rejected,
                }
            }
            write_run(self.out, self.s, [result], partial, more, self.reasons)
        return result

    def _snapshot(self) -> dict[str, Any] | None:
        """The route map from the nodes' parts (see ``gcs.results.routing_plots``): what each
        live agent had at the window's middle (or at the end, for a run stopped before)."""
        before_mid = self.t < self.snap_at
        bs = self.bs_snapshot if self.bs_snapshot is not None else self.bs_driver.snapshot(self.t)
        parts: dict[int, dict[str, Any]] = {BS_ID: bs}
        for u in self.uavs.values():
            part = (u.report or {}).get("snapshot")
            if not isinstance(part, dict):
                continue
            taken = float(part.get("t", -1.0))
            if not before_mid and taken < self.snap_at - 1e-6:
                continue  # it died or stopped before the middle
            if u.failed_at is not None and u.failed_at <= taken:
                continue
            parts[u.node] = part
        positions = self.snap_positions or self._live_positions()
        return assemble_snapshot(
            float(bs["t"]), parts, positions, self.s.target_positions, self.params.grid.cell_m
        )

    def _collect_reports(self, timeout_s: float) -> None:
        assert self.sync is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for report in self.sync.reports():
                self._take(report)
            # A crashed or hung agent sends nothing; a stopped one (failure) reported.
            pending = [
                u for u in self.uavs.values() if u.report is None and u.reason in (None, "failure")
            ]
            if not pending:
                return
            time.sleep(0.02)

    def _status(self, t: float) -> None:
        st = self.status
        st.t = t
        st.flows = len(self.generated)
        st.flows_up = len(self.routes_up)
        st.generated = sum(self.generated.values())
        st.delivered = self.bs.radio.ledger.totals(window=False)["delivered"]
        st.live = sum(u.live for u in self.uavs.values())
        st.failed = self.n - st.live
        st.pids = {
            name: c.popen.pid for name, c in self.children.children.items() if c.returncode is None
        }
        assert self.on_progress is not None
        self.on_progress(st)

    def shutdown(self) -> None:
        if self.fw_sock is not None and self.fw_addr is not None:
            with contextlib.suppress(OSError):
                self.fw_sock.sendto(b"STOP", self.fw_addr)
        self.children.stop_all(grace_s=5.0)
        for closer in (self.sync, self.bs_mesh, self.monitor):
            if closer is not None:
                try:
                    closer.close()
                except Exception as err:  # shutting down: log and go on
                    log.debug("close failed: %s", err)
        if self.fw_sock is not None:
            self.fw_sock.close()
        if self.router is not None:
            close_session(self.router)
            self.router = None
        ready = self.sitl_dir / "fw_sim.ready.json"
        ready.unlink(missing_ok=True)
        if self.private is not None:
            shutil.rmtree(self.private, ignore_errors=True)
            self.private = None
