"""Hostile MAVLink against a real fw-sim process: does it survive, and what does it cost?

Starts ``fw-sim`` as a subprocess (several vehicles, loopback, free ports), then sends
``--count`` fuzzed datagrams from ``--sources`` UDP source ports to its vehicles: random bytes,
frames with a correct checksum around random payloads, COMMAND_LONG / COMMAND_INT with NaN,
infinities and 1e38, every MISSION_* message with hostile fields (guided items with current 2
or 3 among them), odd PARAM_SET names and values, the known minimal killers of issue 13, and
truncated or bit-flipped copies (``fw_sim.mavlink.fuzz.HostileTraffic``, seeded by ``--seed``).
A process that dies is counted and restarted. At the end every vehicle is asked for a parameter
by a well-behaved ground station, the process is stopped with SIGTERM (it logs its input
counters on the way out), and the script prints

- process deaths (and their exit statuses),
- tracebacks found in fw-sim's stderr log,
- vehicles still answering,
- CPU seconds of the fw-sim process per datagram it received (and per datagram sent),
- its resident memory from /proc (after start, at the end, peak),
- fw-sim's own input counters (datagrams in, bad frames, denied commands, pack errors, ...).

Usage: python benchmarks/fw_sim_fuzz.py [--count 100000] [--seed 1] [--vehicles 5]
       [--rate 3000] [--sources 32] [--lethal] [--keep-log PATH] [--fw-sim-from DIR]
Exit status 0 when there were no deaths and no tracebacks, 1 otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.mavlink.fuzz import HostileTraffic

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


@dataclass
class FwSim:
    """One fw-sim subprocess with its log file and vehicle ports."""

    proc: subprocess.Popen[bytes]
    log_path: Path
    ports: list[int]
    rss_start_kb: int = 0
    cpu_start_s: float = 0.0

    @property
    def pid(self) -> int:
        return self.proc.pid


@dataclass
class Tally:
    deaths: list[int] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)
    cpu_s: float = 0.0
    rss_peak_kb: int = 0


def start_fw_sim(workdir: Path, vehicles: int, n: int, pythonpath: str | None = None) -> FwSim:
    ready = workdir / f"ready{n}.json"
    log_path = workdir / f"fw_sim{n}.log"
    argv = [
        sys.executable,
        "-m",
        "fw_sim.cli",
        "--count",
        str(vehicles),
        "--base-port",
        "0",
        "--ready-file",
        str(ready),
        "--airborne",
        "GUIDED",
        "--speedup",
        "5",
        "--log-level",
        "INFO",
    ]
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([pythonpath, env.get("PYTHONPATH", "")])
    with log_path.open("wb") as log:
        # ``python -m`` puts the working directory first on the path: run from DIR.
        proc = subprocess.Popen(
            argv, stdout=subprocess.DEVNULL, stderr=log, env=env, cwd=pythonpath
        )
    deadline = time.monotonic() + 120
    while not ready.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"fw-sim did not start; see {log_path}")
        time.sleep(0.05)
    ports = json.loads(ready.read_text())["ports"]
    sim = FwSim(proc, log_path, ports)
    sim.rss_start_kb = rss_kb(proc.pid)[0]
    sim.cpu_start_s = cpu_seconds(proc.pid)
    return sim


def cpu_seconds(pid: int) -> float:
    """utime + stime of ``pid`` from /proc/PID/stat."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def rss_kb(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) of ``pid`` in kB from /proc/PID/status; zeros if it is gone."""
    rss = hwm = 0
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1])
            elif line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
    except OSError:
        pass
    return rss, hwm


def answering(ports: list[int]) -> int:
    """How many vehicles answer a well-formed PARAM_REQUEST_READ from a fresh GCS (any value:
    the fuzz may have set SYSID_THISMAV, which is a legitimate parameter)."""
    mav = M.MAVLink(None, srcSystem=254, srcComponent=190)
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    ok = 0
    for port in ports:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(0.5)
        try:
            end = time.monotonic() + 10
            found = False
            while not found and time.monotonic() < end:
                req = M.MAVLink_param_request_read_message(0, 0, b"SYSID_THISMAV", -1)
                sock.sendto(req.pack(mav), ("127.0.0.1", port))
                # The vehicle streams telemetry to this new peer too: read until a second
                # passes without the answer, then ask again.
                ask_again = time.monotonic() + 1.0
                while not found and time.monotonic() < min(ask_again, end):
                    try:
                        data = sock.recv(65535)
                    except TimeoutError:
                        break
                    for m in parser.parse_buffer(data) or []:
                        found = found or (
                            m.get_type() == "PARAM_VALUE" and m.param_id == "SYSID_THISMAV"
                        )
            ok += found
        finally:
            sock.close()
    return ok


def stop(sim: FwSim, tally: Tally) -> None:
    # Start-up (imports, binding) is not the fuzz's cost.
    tally.cpu_s += max(cpu_seconds(sim.pid) - sim.cpu_start_s, 0.0)
    tally.rss_peak_kb = max(tally.rss_peak_kb, rss_kb(sim.pid)[1])
    if sim.proc.poll() is None:
        sim.proc.send_signal(signal.SIGTERM)
        try:
            sim.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            sim.proc.kill()
            sim.proc.wait()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description="Send fuzzed MAVLink datagrams to a real fw-sim subprocess and report "
        "deaths, tracebacks, CPU per datagram and resident memory.",
    )
    p.add_argument("--count", type=int, default=100_000, help="datagrams to send (100000)")
    p.add_argument("--seed", type=int, default=1, help="seed of the fuzz generator (1)")
    p.add_argument("--vehicles", type=int, default=5, help="vehicles in the fw-sim (5)")
    p.add_argument(
        "--rate", type=float, default=3000.0, help="datagrams per second, at most (3000)"
    )
    p.add_argument("--sources", type=int, default=32, help="UDP source ports to send from (32)")
    p.add_argument(
        "--lethal",
        action="store_true",
        help="also send what legitimately kills a vehicle (flight termination, SIM_FAIL_TIME)",
    )
    p.add_argument("--keep-log", default=None, metavar="PATH", help="copy fw-sim's log here")
    p.add_argument(
        "--fw-sim-from",
        default=None,
        metavar="DIR",
        help="run the fw_sim package found in DIR (e.g. another checkout, for a before/after)",
    )
    args = p.parse_args(argv)
    if args.count < 0 or args.vehicles < 1 or args.rate <= 0 or args.sources < 1:
        p.error("--count >= 0, --vehicles >= 1, --rate > 0 and --sources >= 1")

    workdir = Path(tempfile.mkdtemp(prefix="fw_sim_fuzz."))
    tally = Tally()
    traffic = HostileTraffic(
        random.Random(args.seed), list(range(1, args.vehicles + 1)), lethal=args.lethal
    )
    pick = random.Random(args.seed + 1)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(args.sources)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
    kinds: dict[str, int] = {}
    sim = start_fw_sim(workdir, args.vehicles, 0, args.fw_sim_from)
    tally.logs.append(sim.log_path)
    rss_start = sim.rss_start_kb
    # What the vehicles cost with nobody talking to them (no peer: no telemetry is built).
    idle_wall = 2.0
    time.sleep(idle_wall)
    idle_rate = (cpu_seconds(sim.pid) - sim.cpu_start_s) / idle_wall
    sim.cpu_start_s = cpu_seconds(sim.pid)
    t0 = time.monotonic()
    try:
        for n in range(args.count):
            if sim.proc.poll() is not None:
                tally.deaths.append(int(sim.proc.returncode))
                stop(sim, tally)
                sim = start_fw_sim(workdir, args.vehicles, len(tally.logs), args.fw_sim_from)
                tally.logs.append(sim.log_path)
            kind, data = traffic.datagram()
            kinds[kind] = kinds.get(kind, 0) + 1
            # A full socket buffer loses the datagram, as on any network.
            with contextlib.suppress(OSError):
                pick.choice(socks).sendto(data, ("127.0.0.1", pick.choice(sim.ports)))
            if n % 100 == 99:
                for s in socks:  # the vehicles answer; do not let replies pile up
                    try:
                        while s.recv(65535):
                            pass
                    except OSError:
                        pass
                ahead = (n + 1) / args.rate - (time.monotonic() - t0)
                if ahead > 0:
                    time.sleep(ahead)
        send_s = time.monotonic() - t0
        time.sleep(1.0)
        if sim.proc.poll() is not None:
            tally.deaths.append(int(sim.proc.returncode))
        alive = answering(sim.ports) if sim.proc.poll() is None else 0
        rss_end = rss_kb(sim.pid)[0]
    finally:
        stop(sim, tally)
        for s in socks:
            s.close()

    text = "".join(path.read_text(errors="replace") for path in tally.logs)
    tracebacks = text.count("Traceback (most recent call last)")
    summary = re.findall(r"MAVLink input: .*", text)
    received = _counter(summary[-1], "datagrams_in") if summary else 0
    if args.keep_log:
        Path(args.keep_log).write_text(text)
    shutil.rmtree(workdir, ignore_errors=True)

    print(f"fw-sim fuzz: {args.count} datagrams, seed {args.seed}, {args.vehicles} vehicles,")
    print(f"  sent in {send_s:.1f} s from {args.sources} source ports; mix: {_mix(kinds)}")
    print(f"process deaths:        {len(tally.deaths)} {tally.deaths if tally.deaths else ''}")
    print(f"tracebacks in log:     {tracebacks}")
    print(f"vehicles answering:    {alive} of {args.vehicles} (after the fuzz)")
    print(
        f"fw-sim CPU:            {tally.cpu_s:.1f} s from the first datagram to SIGTERM "
        f"(idle before: {idle_rate * 100:.1f} % of a core); it includes the telemetry the "
        "vehicles then stream to the fuzzer's ports, which became their peers"
    )
    if received:
        per = tally.cpu_s / received * 1e6
        print(
            f"CPU per datagram:      {per:.0f} us per datagram received "
            f"({received} received, the final liveness check included)"
        )
    if args.count:
        print(f"                       {tally.cpu_s / args.count * 1e6:.0f} us per datagram sent")
    print(
        f"resident memory:       {rss_start / 1024:.1f} MiB after start, "
        f"{rss_end / 1024:.1f} MiB at the end, peak {tally.rss_peak_kb / 1024:.1f} MiB"
    )
    if summary:
        print(f"fw-sim's counters:     {summary[-1]}")
    print(f"log lines:             {text.count(chr(10))}")
    return 0 if not tally.deaths and not tracebacks else 1


def _counter(line: str, key: str) -> int:
    m = re.search(rf"\b{key} (\d+)", line)
    return int(m.group(1)) if m else 0


def _mix(kinds: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(kinds.items()))


if __name__ == "__main__":
    sys.exit(main())
