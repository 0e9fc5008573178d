"""AgentProcess and the ``uav-agent`` command over real parts on loopback.

Two fw_sim planes are served in-process over UDP (their host on a thread, under a
ScaledClock), an in-process Zenoh router listens on a free 127.0.0.1 port, and two agent
processes, each with its own MavlinkLink and ZenohMesh client, are stepped alternately in
the test thread under the same run clock. Durations are simulated time; wall-clock limits
are only guards against a hang. Everything is closed in ``finally``.
"""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import ExitStack
from pathlib import Path

import pytest

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.clock import ScaledClock
from fw_sim.geo import GeoFrame
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import PortInUseError, UdpHost
from uav_agent.adapters.mavlink_link import MavlinkLink
from uav_agent.adapters.zenoh_mesh import ZenohMesh, close_session, open_router
from uav_agent.config import load_scenario
from uav_agent.process import AgentProcess
from uav_agent.security import RunKey, write_key_file
from uav_agent.security.keys import write_zenoh_dictionary

REPO = Path(__file__).parents[2]
SCENARIO = REPO / "scenarios" / "smoke.yaml"
SPEEDUP = 10.0
RUN_S = 60.0
"""Simulated seconds the two agents fly."""
WALL_GUARD_S = 120.0
KEY = RunKey(bytes(range(32)))


def key_file(directory: Path) -> Path:
    """The test run key in a new mode-0600 file."""
    path = directory / "run.key"
    write_key_file(path, KEY)
    return path


def keyed_router(stack: ExitStack, endpoint: str) -> None:
    """A router on ``endpoint`` admitting only the test key's holders, closed by ``stack``."""
    private = Path(stack.enter_context(tempfile.TemporaryDirectory()))
    write_zenoh_dictionary(private / "users", KEY)
    router = open_router(endpoint, dictionary_file=private / "users")
    stack.callback(close_session, router)


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def udp_host(sim: Simulation, clock: ScaledClock) -> UdpHost:
    """A host for every vehicle of ``sim`` on free loopback ports (retried on a race)."""
    for _ in range(20):
        try:
            return UdpHost(sim, clock, base_port=free_udp_port(), port_step=1)
        except PortInUseError:
            continue
    raise AssertionError("no two consecutive free UDP ports found")


def serve_sim_and_router(
    stack: ExitStack, sim: Simulation, clock: ScaledClock
) -> tuple[UdpHost, threading.Thread, str]:
    """fw_sim on its own thread and a Zenoh router, both stopped by ``stack`` (LIFO: the
    router closes before the simulator stops); returns the host, its thread and the router
    endpoint."""
    host = udp_host(sim, clock)
    stack.callback(host.close)
    sim_thread = threading.Thread(target=host.run, daemon=True)
    sim_thread.start()

    def stop_sim() -> None:
        host.stop()
        sim_thread.join(timeout=10)

    stack.callback(stop_sim)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    keyed_router(stack, endpoint)
    return host, sim_thread, endpoint


@pytest.mark.timeout(60)
def test_two_agents_fly_and_hear_each_other_over_zenoh() -> None:
    scenario = load_scenario(SCENARIO)
    w = scenario.world
    geo = GeoFrame(w.origin_lat_deg, w.origin_lon_deg, w.origin_alt_m)
    radius = w.radio_range_m
    threads_before = set(threading.enumerate())
    clock = ScaledClock(SPEEDUP)
    # Two planes 200 m apart (within R = 1000 m), inside the map near the BS.
    cfg = SimConfig(
        count=2,
        frame=geo,
        home=(2900.0, 400.0),
        spacing=200.0,
        airborne=PlaneMode.GUIDED,
        speedup=SPEEDUP,
    )
    sim = Simulation(cfg, unix_time_at_start=time.time())
    assert math.dist(sim.vehicles[0].position, sim.vehicles[1].position) < radius
    processes: list[AgentProcess] = []
    meshes: list[ZenohMesh] = []
    links: list[MavlinkLink] = []
    with ExitStack() as stack:
        host, sim_thread, endpoint = serve_sim_and_router(stack, sim, clock)
        for k, port in enumerate(host.ports):
            sysid = k + 1
            link = MavlinkLink(
                f"udpout:127.0.0.1:{port}",
                geo,
                sysid_target=sysid,
                source_system=sysid,
                clock=clock.now,
            )
            stack.callback(link.close)
            links.append(link)
            mesh = ZenohMesh(sysid, endpoint, radius, key=KEY)
            stack.callback(mesh.close)  # closed before the router (LIFO)
            meshes.append(mesh)
            link.connect(10.0 * SPEEDUP)
            processes.append(
                AgentProcess(sysid, scenario, link, mesh, seed=1, clock=clock.now, speedup=SPEEDUP)
            )
        a, b = processes
        wall_end = time.monotonic() + WALL_GUARD_S

        def step_both() -> None:
            assert time.monotonic() < wall_end, "wall guard: the agents did not get through"
            deadline = min(a.step(), b.step())
            wait = max(0.0, (deadline - clock.now()) / SPEEDUP)
            time.sleep(min(wait, 0.005))

        def see_each_other(now: float) -> bool:
            return all(
                q.node_id in {r.hello.node_id for r in p.agent.neighbours.live(now)}
                for p, q in ((a, b), (b, a))
            )

        while clock.now() < RUN_S:
            step_both()
        # The clock is paced by the wall: a loaded machine may have stalled both agents past
        # a Hello's expiry just before the end. Fly on until each has heard the other anew.
        seen_at = clock.now()  # the assertions below ask about this instant, not a later one
        while not see_each_other(seen_at):
            step_both()
            seen_at = clock.now()

        for p, other in ((a, b), (b, a)):
            assert p.counters["telemetry"] > 0
            assert p.agent.telemetry is not None
            assert p.counters["frames_out"] > 0 and p.counters["frames_in"] > 0
            assert p.agent.counters["hellos_in"] > 0
            assert other.node_id in {r.hello.node_id for r in p.agent.neighbours.live(seen_at)}
            assert p.counters["commands_sent"] > 0
            assert p.link.counters["commands_acked"] > 0
            assert p.counters["records"] == len(p.records) > 0
        for p, vehicle in zip(processes, sim.vehicles, strict=True):
            assert vehicle.mode == PlaneMode.GUIDED
            target = vehicle.guided_target
            assert target is not None, f"node {p.node_id}: no guided target"
            # The autopilot flies toward one of the agent's waypoints: a GoTo's aim lies
            # aim_beyond_m past its waypoint (a Loiter's centre is the point itself).
            waypoints = [r.details["waypoint"] for r in p.records if r.kind == "waypoint"]
            assert waypoints, "the mobility model chose no waypoint"
            gap = min(math.dist((target.east, target.north), wp) for wp in waypoints)
            assert gap <= p.params.aim_beyond_m + 1.0
    for mesh in meshes:
        assert mesh.closed
    assert not sim_thread.is_alive()
    leftover = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
    assert leftover == []


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "uav_agent.cli", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
        check=False,
    )


@pytest.mark.timeout(60)
def test_cli_help_exits_0() -> None:
    done = run_cli("--help")
    assert done.returncode == 0
    assert "uav-agent" in done.stdout and "fw-sim" in done.stdout and "stderr" in done.stdout


@pytest.mark.timeout(60)
def test_cli_bad_scenario_exits_2_with_one_line_naming_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    done = run_cli(
        "--sysid",
        "1",
        "--mavlink",
        "udpout:127.0.0.1:9",
        "--scenario",
        str(missing),
        "--key-file",
        str(key_file(tmp_path)),
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0]


@pytest.mark.timeout(60)
def test_cli_without_an_autopilot_exits_1_with_one_line(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ExitStack() as stack:
        keyed_router(stack, endpoint)
        done = run_cli(
            "--sysid",
            "1",
            "--mavlink",
            f"udpout:127.0.0.1:{free_udp_port()}",
            "--zenoh",
            endpoint,
            "--scenario",
            str(SCENARIO),
            "--key-file",
            str(key_file(tmp_path)),
            "--connect-timeout",
            "1",
            "--log-level",
            "ERROR",
        )
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "timed out" in lines[0]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_cli_ctrl_c_or_sigterm_closes_and_exits_130(tmp_path: Path, signum: int) -> None:
    scenario = load_scenario(SCENARIO)
    w = scenario.world
    geo = GeoFrame(w.origin_lat_deg, w.origin_lon_deg, w.origin_alt_m)
    clock = ScaledClock(SPEEDUP)
    cfg = SimConfig(frame=geo, home=(2900.0, 400.0), airborne=PlaneMode.GUIDED, speedup=SPEEDUP)
    sim = Simulation(cfg, unix_time_at_start=time.time())
    err_path = tmp_path / "stderr.txt"
    with ExitStack() as stack:
        host, _, endpoint = serve_sim_and_router(stack, sim, clock)
        err = stack.enter_context(err_path.open("w"))
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "uav_agent.cli",
                "--sysid",
                "1",
                "--mavlink",
                f"udpout:127.0.0.1:{host.ports[0]}",
                "--zenoh",
                endpoint,
                "--scenario",
                str(SCENARIO),
                "--key-file",
                str(key_file(tmp_path)),
                "--speedup",
                str(SPEEDUP),
            ],
            stdout=subprocess.DEVNULL,
            stderr=err,
            cwd=REPO,
            # A child of a non-interactive shell may inherit SIGINT ignored: restore it.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        try:
            end = time.monotonic() + 30.0
            while "waypoint" not in err_path.read_text():
                assert proc.poll() is None, err_path.read_text()
                assert time.monotonic() < end, "guard: the agent never chose a waypoint"
                time.sleep(0.05)
            proc.send_signal(signum)
            assert proc.wait(timeout=20) == 130
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = err_path.read_text()
    assert text.strip().splitlines()[-1] == "uav-agent: interrupted"
    assert sim.vehicles[0].guided_target is not None
