"""``uav-agent``: one UAV's companion-computer process (agent core + MAVLink + Zenoh mesh).

Argument parsing only lives in :func:`main`; :func:`run_agent` does the work from plain
values, so that a launcher can call it directly.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh

from fw_sim.clock import ScaledClock
from fw_sim.geo import GeoFrame
from uav_agent.adapters.lockstep_clock import LockstepClock
from uav_agent.adapters.mavlink_link import LEAN_SILENCE, MavlinkLink, MavlinkLinkError
from uav_agent.adapters.zenoh_mesh import DEFAULT_ENDPOINT, ZenohMesh
from uav_agent.adapters.zenoh_sync import SyncClient
from uav_agent.config import Scenario, ScenarioError, load_scenario
from uav_agent.core.io import Record
from uav_agent.process import AgentProcess
from uav_agent.security.keys import KeyFileError, RunKey, read_key_file, read_signing_key_file

log = logging.getLogger("uav_agent")
records_log = logging.getLogger("uav_agent.records")

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

DESCRIPTION = """\
Run one UAV's agent: the companion-computer software of a fixed-wing swarm UAV. It reads
its own autopilot's telemetry over MAVLink 2, puts the autopilot in GUIDED and steers it
with the scenario's mobility model (guided "fly to" targets and loiters), and talks to the
other UAVs over an emulated radio (Zenoh, range-gated at the scenario's radio range R):
Hellos, pheromone maps, routing packets, and (with --lockstep) the data bursts of its flow.

Start the Zenoh router (the ground station hosts it) and the autopilot first: the agent
connects to both and exits 1 if it cannot. Every mesh frame and run-control message is
authenticated with the run key (--key-file, mode 0600; docs/security.md): the router
admits only sessions holding it, and frames without its tag are counted and dropped."""

EPILOG = """\
example, two planes of fw-sim flown by two agents on one machine (the scenario's map
origin and its launch box, near the base station, in degrees):

  python -m uav_agent.security new-key run.key      # mode 0600; copy it to each aircraft
  python -m uav_agent.security router tcp/127.0.0.1:7447 run.key &
  fw-sim --count 2 --origin 40.77,-119.24,1190 --home 40.7727,-119.2044,1190 \\
         --speedup 10 --airborne GUIDED
  uav-agent --sysid 1 --mavlink udpout:127.0.0.1:14550 --zenoh tcp/127.0.0.1:7447 \\
            --key-file run.key --scenario scenarios/smoke.yaml --speedup 10
  uav-agent --sysid 2 --mavlink udpout:127.0.0.1:14560 --zenoh tcp/127.0.0.1:7447 \\
            --key-file run.key --scenario scenarios/smoke.yaml --speedup 10

--speedup must be fw-sim's: the agent's run clock starts when it starts, at that rate.
logs: everything goes to stderr through Python logging (--log-level); the agent's records
(waypoint decisions, routing events) are logged at INFO by the "uav_agent.records" logger,
one line each: time, node, kind, JSON details.

exit status: 0 done, 1 connection failed (no router or the router refused the key, no
autopilot, GUIDED refused), 2 bad arguments, scenario or key file, 130 interrupted (Ctrl-C
or SIGTERM: the Zenoh session and the MAVLink link are closed first).
"""


@dataclass(frozen=True, slots=True)
class AgentConfig:
    """Everything ``run_agent`` needs, parsed and validated."""

    sysid: int
    mavlink_url: str
    zenoh_endpoint: str
    scenario: Scenario
    key: RunKey
    """The run key (from ``--key-file``): the mesh's and run control's tags, the router's
    credentials."""
    speedup: float = 1.0
    duration_s: float | None = None
    """Simulated seconds to run; None: the scenario's ``run.duration_s``."""
    seed: int = 0
    signing_key: bytes | None = None
    connect_timeout_s: float = 30.0
    """Wall seconds to find the autopilot and get it into GUIDED."""
    lockstep: bool = False
    """Follow the ground station's phases (``gcs run``) instead of a scaled wall clock."""
    phase_timeout_s: float = 60.0
    """Lockstep: wall seconds without a phase after which the ground station counts as gone."""
    lean_streams: bool = False
    """Turn off the autopilot's streams the agent does not read (LEAN_SILENCE)."""


def _log_record(record: Record) -> None:
    records_log.info(
        "t=%.2f node=%d %s %s",
        record.time_s,
        record.node_id,
        record.kind,
        json.dumps(record.details, default=str),
    )


def run_agent(config: AgentConfig) -> int:
    """Connect, run until the duration (or the ground station's END), close; an exit status.
    Closes on any exception."""
    s = config.scenario
    geo = GeoFrame(s.world.origin_lat_deg, s.world.origin_lon_deg, s.world.origin_alt_m)
    lockstep_clock = LockstepClock(config.connect_timeout_s) if config.lockstep else None
    scaled = ScaledClock(config.speedup)
    now = lockstep_clock.now if lockstep_clock is not None else scaled.now
    radius = s.world.radio_range_m
    link = MavlinkLink(
        config.mavlink_url,
        geo,
        sysid_target=config.sysid,
        source_system=config.sysid,
        signing_key=config.signing_key,
        clock=now,
        # In lockstep the core hears its autopilot every physics step, as in the engine.
        position_hz=1.0 / s.run.physics_dt_s if config.lockstep else None,
        silence=LEAN_SILENCE if config.lean_streams else (),
    )
    try:
        mesh = ZenohMesh(
            config.sysid,
            config.zenoh_endpoint,
            radius,
            cell_m=max(1000.0, radius),
            key=config.key,
            senders=range(s.swarm.uavs + 1),  # the BS is node 0
        )
    except BaseException:
        link.close()
        raise
    process = AgentProcess(
        config.sysid,
        s,
        link,
        mesh,
        seed=config.seed,
        clock=now,
        speedup=config.speedup,
        on_record=_log_record,
    )
    sync: SyncClient | None = None
    try:
        if lockstep_clock is not None:
            link.connect(config.connect_timeout_s)
            sync = SyncClient(mesh.session, config.sysid, key=config.key)
            # What was built so far lives as long as the process: keep the collector off
            # it, and collect the young generation less often (a run makes many small,
            # short-lived objects; a 50-agent run shares two cores).
            gc.freeze()
            gc.set_threshold(20_000, 20, 20)
            log.info("node %d: connected; following the ground station's phases", config.sysid)
            ok = process.run_lockstep(
                sync, lockstep_clock.set, phase_timeout_s=config.phase_timeout_s
            )
            log.info("node %d: done: %s", config.sysid, dict(process.counters))
            return EXIT_OK if ok else EXIT_FAILED
        link.connect(config.connect_timeout_s * config.speedup)
        until = s.run.duration_s if config.duration_s is None else config.duration_s
        log.info(
            "node %d: flying until t=%.0f s (speed-up %g)", config.sysid, until, scaled.speedup
        )
        process.run(until_s=until)
        log.info("node %d: done: %s", config.sysid, dict(process.counters))
        return EXIT_OK
    finally:
        if sync is not None:
            sync.close()
        process.close()


def _signing_key(text: str) -> bytes:
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise argparse.ArgumentTypeError("expected 64 hexadecimal digits") from None
    if len(key) != 32:
        raise argparse.ArgumentTypeError(f"expected 32 bytes (64 hex digits), got {len(key)}")
    return key


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= value <= 254:
        raise argparse.ArgumentTypeError(f"expected 1..254, got {value}")
    return value


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-agent",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--sysid",
        type=_sysid,
        required=True,
        metavar="N",
        help="this UAV's MAVLink system id, also its node id on the mesh (1..254)",
    )
    p.add_argument(
        "--mavlink",
        required=True,
        metavar="URL",
        help="pymavlink connection to the autopilot: udpout:127.0.0.1:14550 (fw-sim, SITL), "
        "udpin:127.0.0.1:14550, tcp:HOST:PORT or /dev/ttyAMA0,921600",
    )
    p.add_argument(
        "--zenoh",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help=f"the ground station's Zenoh router (default {DEFAULT_ENDPOINT})",
    )
    p.add_argument(
        "--key-file",
        required=True,
        type=Path,
        metavar="PATH",
        help="the run key: 64 hex digits in a file only its owner may read (mode 0600); "
        "`gcs run` writes one per run, a real aircraft gets it from its operator",
    )
    p.add_argument("--scenario", required=True, metavar="FILE", help="scenario YAML file")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field, e.g. --set routing.scheme=aodv (repeatable)",
    )
    p.add_argument(
        "--speedup",
        type=_positive,
        default=1.0,
        metavar="X",
        help="simulated seconds per wall second; use the simulator's (default 1)",
    )
    p.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="simulated seconds to run (default: the scenario's run.duration_s)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="run seed (default 0)")
    signing = p.add_mutually_exclusive_group()
    signing.add_argument(
        "--signing-key-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key: a mode-0600 file holding 64 hex digits (default: unsigned)",
    )
    signing.add_argument(
        "--signing-key",
        type=_signing_key,
        default=None,
        metavar="HEX",
        help="the signing key itself, 64 hex digits; every process on the host can read a "
        "command line: prefer --signing-key-file",
    )
    p.add_argument(
        "--connect-timeout",
        type=_positive,
        default=30.0,
        metavar="S",
        help="wall seconds to find the autopilot and switch it to GUIDED (default 30)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="follow the ground station's run clock phase by phase (how `gcs run` starts "
        "agents; the autopilot must be fw-sim in lockstep too); the data plane runs only "
        "in this mode",
    )
    p.add_argument(
        "--lean-streams",
        action="store_true",
        help="turn off the autopilot's streams the agent does not read (ATTITUDE, VFR_HUD, "
        "GPS_RAW_INT, ...): less parsing for many agents on one machine, but every other "
        "ground station of that vehicle loses them too",
    )
    p.add_argument(
        "--phase-timeout",
        type=_positive,
        default=60.0,
        metavar="S",
        help="lockstep: wall seconds without a phase before the agent gives up (default 60)",
    )
    p.add_argument(
        "--log-level",
        default="INFO",
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="stderr logging level (default INFO)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        scenario = load_scenario(args.scenario, args.set)
    except ScenarioError as err:
        print(f"uav-agent: {err}", file=sys.stderr)
        return EXIT_USAGE
    try:
        key = read_key_file(args.key_file)
        signing_key = (
            args.signing_key
            if args.signing_key_file is None
            else read_signing_key_file(args.signing_key_file)
        )
    except KeyFileError as err:
        print(f"uav-agent: {err}", file=sys.stderr)
        return EXIT_USAGE
    config = AgentConfig(
        sysid=args.sysid,
        mavlink_url=args.mavlink,
        zenoh_endpoint=args.zenoh,
        scenario=scenario,
        key=key,
        speedup=args.speedup,
        duration_s=args.duration,
        seed=args.seed,
        signing_key=signing_key,
        connect_timeout_s=args.connect_timeout,
        lockstep=args.lockstep,
        phase_timeout_s=args.phase_timeout,
        lean_streams=args.lean_streams,
    )
    # A launcher stops its children with SIGTERM: shut down as cleanly as on Ctrl-C (the
    # finally blocks close the MAVLink link and the Zenoh session; a live subscriber would
    # otherwise keep the interpreter from exiting).
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return run_agent(config)
    except KeyboardInterrupt:
        print("uav-agent: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except TimeoutError as err:
        print(f"uav-agent: connection timed out: {err}", file=sys.stderr)
        return EXIT_FAILED
    except zenoh.ZError as err:
        print(f"uav-agent: zenoh {config.zenoh_endpoint}: {_one_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except (MavlinkLinkError, OSError) as err:
        print(f"uav-agent: {_one_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        signal.signal(signal.SIGTERM, previous)


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
