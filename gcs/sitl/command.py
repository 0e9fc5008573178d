"""``gcs run``: the command line of a SITL run (parsing and the progress line only)."""

from __future__ import annotations

import argparse
import logging
import re
import signal
import socket
import sys
from pathlib import Path
from types import FrameType

from tqdm import tqdm

from gcs.results.atomic import OutDirError, prepare_out_dir
from gcs.results.status import exit_code, run_status
from uav_agent.config import ScenarioError, load_scenario
from uav_agent.security.keys import KeyFileError, read_key_file, read_signing_key_file

RUN_EPILOG = """\
examples:
  gcs run scenarios/sitl-small.yaml --out results/sitl-small
  gcs run scenarios/c1.yaml --set swarm.uavs=30 --scheme tc-pipe --rate 1 --seed 3 \\
      --set run.duration_s=600 --out results/c1-sitl
  gcs run scenarios/sitl-small.yaml --speedup 5      # paced: 5 simulated s per wall s

what starts (all on 127.0.0.1): this process (Zenoh router, the base station, the run
clock, the telemetry monitor, the metrics), one fw-sim with every vehicle in lockstep, and
one uav-agent per UAV. Watch a UAV live: fw-sim's vehicle k listens on UDP port
BASE+k-1 (printed at the start; choose BASE with --base-port); point MAVProxy at it, e.g.
  mavproxy.py --master udpout:127.0.0.1:PORT --streamrate=-1
or add a UDP link to it in QGroundControl (Comm Links > UDP, server 127.0.0.1:PORT).

results (DIR): the same files as `gcs simulate` (metrics.json, coverage.csv, flows.csv,
events.jsonl, plots, scenario.yaml), plus DIR/tlogs/uavNNN.tlog (each UAV's MAVLink
telemetry, e.g. `mavlogdump.py DIR/tlogs/uav001.tlog`) and DIR/sitl/ (every process's log,
the vehicle layout). Ctrl-C stops every process and writes what was measured, marked
partial (exit 130).

exit status (metrics.json "status"; its "reasons" say why, docs/sitl.md):
  0    ok: ran to its end; only the scenario's failure draw failed UAVs
  1    failed: could not start, or fw-sim died (results up to then written, "partial")
  2    refused: a bad scenario (e.g. swarm.uavs above 255, MAVLink's system ids), --set,
       option or --out, in one line, before the router or any process starts
  3    degraded: ran to its end, but an agent died, hung (no answer to the run clock,
       failed by the ground station), never came up, lost its final report, or frames
       failed authentication: the results are not those of the scenario
  130  partial: stopped by Ctrl-C or SIGTERM
"""


def add_run_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    run = sub.add_parser(
        "run",
        help="run a scenario as a multiprocess SITL (fw-sim + one uav-agent per UAV)",
        description="Run SCENARIO as a software-in-the-loop experiment: one fw-sim process "
        "flying every vehicle, one uav-agent process per UAV (MAVLink to its vehicle, Zenoh "
        "mesh to the others) and this ground station as the base station and run clock; "
        "then write a results folder like `gcs simulate`'s.",
        epilog=RUN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("scenario", type=Path, help="scenario YAML file (see scenarios/)")
    run.add_argument(
        "--out", type=Path, default=None, help="results folder (default results/<name>-sitl)"
    )
    run.add_argument(
        "--seed", type=int, default=None, help="run seed (default: the scenario's run.seed)"
    )
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field by its dotted path (repeatable)",
    )
    run.add_argument("--scheme", default=None, help="routing scheme (= --set routing.scheme=)")
    run.add_argument(
        "--rate", type=float, default=None, help="data rate per target, Mbit/s (= --set radio...)"
    )
    run.add_argument(
        "--speedup",
        type=float,
        default=None,
        metavar="X",
        help="pace the run clock at X simulated seconds per wall second "
        "(default: lockstep, as fast as every process can step)",
    )
    run.add_argument(
        "--zenoh",
        default=None,
        metavar="ENDPOINT",
        help="the router's listen endpoint, e.g. tcp/127.0.0.1:7447 (default: a free "
        "loopback port); agents on another host join with --zenoh tcp/HOST:PORT",
    )
    run.add_argument("--base-port", type=int, default=None, help="fw-sim's first vehicle UDP port")
    run.add_argument(
        "--key-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="use the run key in FILE (mode 0600, 64 hex digits; `python -m "
        "uav_agent.security new-key FILE` makes one) instead of a fresh one, e.g. for "
        "agents on other hosts that hold a copy (docs/sitl.md)",
    )
    signing = run.add_mutually_exclusive_group()
    signing.add_argument(
        "--signing-key-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing for fw-sim and every agent: a mode-0600 file holding the key "
        "as 64 hex digits (the children get it by path, never on a command line)",
    )
    signing.add_argument(
        "--signing-key",
        default=None,
        metavar="HEX",
        help="the signing key itself, 64 hex digits; every process on the host can read a "
        "command line: prefer --signing-key-file",
    )
    run.add_argument(
        "--full-telemetry",
        action="store_true",
        help="keep every MAVLink stream of the vehicles (attitude, HUD...), e.g. to watch one "
        "in MAVProxy or QGroundControl; by default the agents turn off what they do not read",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    from gcs.live.command import add_live_options  # the map page (gcs/live, docs/live.md)

    add_live_options(run)


def run_command(args: argparse.Namespace, overrides: list[str]) -> int:
    from gcs.cli import refuse, seed_problem
    from gcs.sitl.run import LiveStatus, SitlError, SitlOptions, SitlRun

    problem = seed_problem(args.seed)
    if problem:
        return refuse(problem)
    try:
        scenario = load_scenario(args.scenario, overrides)
    except ScenarioError as exc:
        return refuse(str(exc))
    run_key = None
    if args.key_file is not None:
        try:
            run_key = read_key_file(args.key_file)
        except KeyFileError as exc:
            return refuse(f"--key-file: {exc}")
    key = None
    if args.signing_key_file is not None:
        try:
            key = read_signing_key_file(args.signing_key_file)
        except KeyFileError as exc:
            return refuse(f"--signing-key-file: {exc}")
    elif args.signing_key is not None:
        try:
            key = bytes.fromhex(args.signing_key)
        except ValueError:
            key = b""
        if len(key) != 32:
            return refuse("--signing-key: expected 64 hex digits")
    if args.speedup is not None and not 0 < args.speedup < float("inf"):
        return refuse(f"--speedup: expected a positive number, got {args.speedup}")
    n = scenario.swarm.uavs
    if args.base_port is not None and not 1024 <= args.base_port <= 65536 - n:
        return refuse(
            f"--base-port: expected a port in [1024, {65536 - n}] ({n} vehicle ports "
            f"from it), got {args.base_port}"
        )
    if args.zenoh is not None:
        problem = endpoint_problem(args.zenoh)
        if problem:
            return refuse(f"--zenoh: {problem}")
    out = args.out or Path("results") / f"{scenario.name}-sitl"
    try:
        for folder in (out, out / "sitl", out / "tlogs"):
            prepare_out_dir(folder)
    except OutDirError as exc:
        return refuse(f"--out: {exc}")
    seed = scenario.run.seed if args.seed is None else args.seed
    from gcs.sitl.live_feed import start_feed

    feed = start_feed(args, scenario, seed)
    if isinstance(feed, str):
        return refuse(feed)
    frames, live = feed
    options = SitlOptions(
        out_dir=out,
        seed=seed,
        speedup=args.speedup,
        zenoh_endpoint=args.zenoh,
        base_port=args.base_port,
        signing_key=key,
        run_key=run_key,
        full_telemetry=args.full_telemetry,
        observer=frames.observe,
    )
    bar = None
    if not args.quiet:
        bar = tqdm(total=round(scenario.run.duration_s), unit="sim s", dynamic_ncols=True)

    told: list[bool] = []

    def progress(st: LiveStatus) -> None:
        assert bar is not None
        if not told and st.vehicle_ports:
            told.append(True)
            bar.write(
                f"UAV 1..{len(st.vehicle_ports)}: fw-sim UDP 127.0.0.1:{st.vehicle_ports[0]}"
                f"..{st.vehicle_ports[-1]} (watch one: mavproxy.py --master "
                f"udpout:127.0.0.1:{st.vehicle_ports[0]} --streamrate=-1); "
                f"Zenoh router {st.zenoh_endpoint}; "
                f"process logs in {out / 'sitl'}"
            )
        bar.update(round(st.t) - bar.n)
        pdr = "-" if st.generated == 0 else f"{st.pdr:.1f}%"
        bar.set_postfix_str(
            f"t={st.t:.0f}s flows up {st.flows_up}/{st.flows} PDR {pdr} "
            f"live {st.live} failed {st.failed}",
            refresh=False,
        )

    # SIGTERM ends a run as Ctrl-C does: children stopped, partial results written.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    run = SitlRun(scenario, options, progress if bar is not None else None)
    try:
        result = run.run()
    except SitlError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
        if bar is not None:
            bar.close()
    status = run_status(result.partial, run.reasons)
    state = "PARTIAL results" if result.partial else "results"
    logging.getLogger(__name__).info("%s", result.counters)
    print(
        f"{state} of SITL seed {seed} ({result.sim_time_s:.0f} simulated s) in {out}: "
        f"status {status.value}"
    )
    for reason in run.reasons:
        print(f"gcs: {reason.code}: {reason.detail}", file=sys.stderr)
    frames.finish(out, live, status.value, result.partial)
    return exit_code(status)


_ENDPOINT = re.compile(
    r"(?P<proto>tcp|udp)/(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s/:\[\]]+):(?P<port>\d+)"
)


def endpoint_problem(endpoint: str) -> str:
    """What is wrong with a router endpoint for ``--zenoh`` (``""`` if nothing).

    The form is ``tcp/HOST:PORT`` (or ``udp/``); a port taken on this host is refused here,
    before the router would fail on it with the run half started.
    """
    m = _ENDPOINT.fullmatch(endpoint)
    if m is None:
        return f"expected an endpoint like tcp/127.0.0.1:7447, got {endpoint!r}"
    port = int(m["port"])
    if not 1 <= port <= 65535:
        return f"port {port} is not in [1, 65535]"
    host = m["host"].strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    kind = socket.SOCK_STREAM if m["proto"] == "tcp" else socket.SOCK_DGRAM
    try:
        with socket.socket(family, kind) as probe:
            # As a listener would: a port left in TIME_WAIT by an earlier run is free.
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((host, port))
    except OSError as exc:
        return f"cannot listen on {host}:{port}: {exc.strerror or exc}"
    return ""


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt
