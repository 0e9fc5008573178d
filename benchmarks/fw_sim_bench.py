"""fw_sim throughput: 50 vehicles in one process with default telemetry, on one core.

Prints
- CPU seconds per simulated second, free-running (the host steps as fast as it can, every
  vehicle streaming its default telemetry over real UDP sockets to a listening peer);
- the highest sustained speed-up on one core (simulated seconds per CPU second);
- a check at a fixed speed-up (default 20x) under the real-time clock: simulated time reached
  against the target and the CPU share used.

Usage: python benchmarks/fw_sim_bench.py [--count 50] [--sim-seconds 300] [--speedup 20]
"""

from __future__ import annotations

import argparse
import os
import socket
import threading
import time

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.clock import ScaledClock
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import UdpHost


class _FreeRunningClock:
    """A clock that is always at the next deadline: the host never sleeps."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim

    def now(self) -> float:
        return self.sim.next_deadline()

    def wall_delay(self, deadline: float) -> float | None:
        return 0.0


def _sink() -> tuple[socket.socket, tuple[str, int]]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    return sock, sock.getsockname()


def _drain(sock: socket.socket, stop: threading.Event, counts: list[int]) -> None:
    sock.settimeout(0.2)
    while not stop.is_set():
        try:
            data = sock.recv(65535)
        except TimeoutError:
            continue
        except OSError:
            return
        counts[0] += 1
        counts[1] += len(data)


def free_running(count: int, sim_seconds: float) -> tuple[float, int, int]:
    sim = Simulation(SimConfig(count=count, airborne=PlaneMode.LOITER))
    sink, addr = _sink()
    host = UdpHost(sim, _FreeRunningClock(sim), base_port=0, gcs=[addr])
    stop = threading.Event()
    counts = [0, 0]
    # The sink runs in this process but on a thread that sleeps in recv; its CPU is counted too,
    # which makes the figure pessimistic.
    reader = threading.Thread(target=_drain, args=(sink, stop, counts), daemon=True)
    reader.start()
    cpu0 = time.process_time()
    host.run(until=sim_seconds)
    cpu = time.process_time() - cpu0
    stop.set()
    reader.join()
    host.close()
    sink.close()
    messages = sum(ep.counters["messages_out"] for ep in sim.endpoints)
    return cpu, messages, counts[0]


def realtime(count: int, speedup: float, wall_seconds: float) -> tuple[float, float, float]:
    sim = Simulation(SimConfig(count=count, airborne=PlaneMode.LOITER, speedup=speedup))
    sink, addr = _sink()
    clock = ScaledClock(speedup)
    host = UdpHost(sim, clock, base_port=0, gcs=[addr])
    stop = threading.Event()
    counts = [0, 0]
    reader = threading.Thread(target=_drain, args=(sink, stop, counts), daemon=True)
    reader.start()
    cpu0 = time.process_time()
    wall0 = time.monotonic()
    target = wall_seconds * speedup
    host.run(until=target)
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    stop.set()
    reader.join()
    host.close()
    sink.close()
    return sim.time, wall, cpu


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--count", type=int, default=50)
    p.add_argument("--sim-seconds", type=float, default=300.0)
    p.add_argument("--speedup", type=float, default=20.0)
    p.add_argument("--wall-seconds", type=float, default=10.0)
    args = p.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    cpu, sent, received = free_running(args.count, args.sim_seconds)
    per_sim_s = cpu / args.sim_seconds
    print(f"fw_sim, {args.count} vehicles, default telemetry, one core")
    print(
        f"  free-running: {args.sim_seconds:.0f} simulated s in {cpu:.2f} CPU s = "
        f"{per_sim_s:.4f} CPU s per simulated s"
    )
    print(
        f"  messages sent: {sent} ({sent / args.sim_seconds / args.count:.1f} per vehicle per "
        f"simulated s), datagrams received by the sink: {received}"
    )
    print(f"  highest sustained speed-up on one core: {1.0 / per_sim_s:.1f}x")
    reached, wall, cpu = realtime(args.count, args.speedup, args.wall_seconds)
    print(
        f"  at {args.speedup:g}x real time for {wall:.1f} wall s: reached {reached:.1f} of "
        f"{args.speedup * args.wall_seconds:.1f} simulated s, CPU {100 * cpu / wall:.0f} % "
        f"of one core"
    )


if __name__ == "__main__":
    main()
