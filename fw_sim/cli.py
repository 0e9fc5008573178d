"""``fw-sim``: run simulated fixed-wing vehicles that MAVLink ground stations can fly.

Argument parsing only; ``serve(config, ...)`` and ``fw_sim.demo.main`` do the work.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType

from fw_sim.autopilot.modes import PlaneMode, parse_mode
from fw_sim.clock import ManualClock, ScaledClock
from fw_sim.geo import GeoFrame
from fw_sim.layout import LayoutError, load_layout
from fw_sim.mavlink.codec import signing_key
from fw_sim.mavlink.flavour import FLAVOURS, get_flavour
from fw_sim.model.params import AirframeParams, BatteryParams
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import Address, PortInUseError, UdpHost, bind_udp

log = logging.getLogger("fw_sim")

EPILOG = """\
examples:
  fw-sim                               one plane, UDP port 14550 on 127.0.0.1
  fw-sim --count 5 --base-port 14560   five planes on ports 14560, 14570, ... 14600
  fw-sim --gcs udp:127.0.0.1:14550     also push telemetry to QGroundControl
  fw-sim --speedup 20 --airborne GUIDED
  fw-sim demo                          fly a short mission and print what happened
  fw-sim --layout fleet.json --airborne GUIDED --base-port 0 --lockstep-port 0 --ready-file r.json
                                       planes placed as fleet.json says, on free ports;
                                       simulated time moves only when a launcher sends
                                       "STEP t" to the control port; r.json tells the ports
                                       (docs/fw_sim_lockstep.md)

connect a ground station to vehicle i (system id i) with
  mavproxy.py --master udpout:127.0.0.1:PORT
  python -c "from pymavlink import mavutil; m = mavutil.mavlink_connection('udpout:127.0.0.1:PORT')"
(the vehicle answers whoever sends it a packet, e.g. the GCS's own heartbeat).
"""


def _origin(text: str) -> tuple[float, float, float | None]:
    lat, lon, alt = _triple(text)
    return lat, lon, alt if len(text.split(",")) == 3 else None


def _port(text: str) -> int:
    try:
        number = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range: {text!r}")
    return number


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected LAT,LON[,ALT], got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers in LAT,LON[,ALT], got {text!r}"
        ) from None
    if not -90 < values[0] < 90 or not -180 <= values[1] <= 180:
        raise argparse.ArgumentTypeError(f"latitude/longitude out of range in {text!r}")
    return values[0], values[1], values[2] if len(values) == 3 else 0.0


def _address(text: str) -> Address:
    body = text[4:] if text.startswith("udp:") else text
    host, sep, port = body.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected udp:HOST:PORT, got {text!r}")
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be a number in {text!r}") from None
    if not 1 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range in {text!r}")
    return host, number


def _failure(text: str) -> tuple[int, float]:
    sysid, _sep, t = text.partition(":")
    try:
        return int(sysid), float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SYSID:SECONDS, got {text!r}") from None


def _range(text: str) -> tuple[float, float]:
    low, sep, high = text.partition("-")
    try:
        lo = float(low)
        hi = float(high) if sep else lo
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW-HIGH percent, got {text!r}") from None
    return lo, hi


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def _mode(text: str) -> PlaneMode:
    try:
        return parse_mode(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fw-sim",
        description="Simulated fixed-wing autopilots (ArduPlane-like) speaking MAVLink 2 over "
        "UDP. Each vehicle is a kinematic plane at constant altitude and airspeed with "
        "bank-limited turns, L1 guidance, missions, guided mode, loiter, RTL and a battery.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "command",
        nargs="?",
        choices=["serve", "demo"],
        default="serve",
        help="serve (default): run vehicles until Ctrl-C; demo: fly a short "
        "mission against a built-in client and print the result",
    )
    g = p.add_argument_group("vehicles")
    g.add_argument(
        "--count", type=int, default=None, help="number of vehicles (default 1; not with --layout)"
    )
    g.add_argument(
        "--sysid",
        type=int,
        default=1,
        help="system id of the first vehicle; vehicle i gets SYSID+i (default 1)",
    )
    g.add_argument(
        "--home",
        type=_triple,
        default=(-35.363261, 149.165230, 584.0),
        metavar="LAT,LON,ALT",
        help="home of the first vehicle, degrees and metres "
        "AMSL (default: ArduPilot's SITL field at Canberra)",
    )
    g.add_argument(
        "--origin",
        type=_origin,
        default=None,
        metavar="LAT,LON[,ALT]",
        help="south-west corner of the local map frame (default: the home point); ALT, "
        "metres AMSL, is the ground level vehicles start from (default: --home's ALT)",
    )
    g.add_argument(
        "--spacing",
        type=float,
        default=30.0,
        help="east spacing between the homes of consecutive vehicles, m (default 30)",
    )
    g.add_argument("--heading", type=float, default=0.0, help="initial heading, degrees")
    g.add_argument(
        "--speed", type=_positive, default=20.0, help="cruise airspeed, m/s (default 20)"
    )
    g.add_argument(
        "--max-bank", type=_positive, default=60.0, help="bank limit, degrees (default 60)"
    )
    g.add_argument(
        "--airborne",
        type=_mode,
        default=None,
        metavar="MODE",
        help="start armed and flying in MODE (e.g. GUIDED, LOITER, AUTO) instead of "
        "disarmed on the ground",
    )
    g.add_argument(
        "--autopilot",
        choices=sorted(FLAVOURS),
        default="ardupilot",
        help="ardupilot (default): ArduPilot's MAVLink conventions; generic: the "
        "spec to the letter",
    )
    g.add_argument(
        "--battery",
        type=_range,
        default=(100.0, 100.0),
        metavar="LOW-HIGH",
        help="initial charge in percent, uniform per vehicle (default 100)",
    )
    g.add_argument(
        "--fail",
        type=_failure,
        action="append",
        default=[],
        metavar="SYSID:SECONDS",
        help="vehicle SYSID dies at this simulated time (repeatable; with --layout use "
        "fail_time_s instead)",
    )
    g.add_argument(
        "--layout",
        default=None,
        metavar="FILE",
        help="JSON file giving the airframe and battery parameters, the loiter radius and "
        "each vehicle's system id, start position (east/north metres from --origin), "
        "heading, charge and failure time; replaces --count, --sysid, --home's position, "
        "--spacing, --heading, --speed and --battery (see docs/fw_sim_lockstep.md). "
        "Vehicles still start as --airborne says",
    )
    g.add_argument("--seed", type=int, default=0, help="seed for the random initial state")
    n = p.add_argument_group("network")
    n.add_argument(
        "--base-port",
        type=int,
        default=14550,
        help="UDP port of the first vehicle (default 14550; 0 picks free ports)",
    )
    n.add_argument(
        "--port-step",
        type=int,
        default=10,
        help="port distance between vehicles (default 10, as ArduPilot SITL)",
    )
    n.add_argument("--bind", default="127.0.0.1", help="address to listen on (default loopback)")
    n.add_argument(
        "--gcs",
        type=_address,
        action="append",
        default=[],
        metavar="udp:HOST:PORT",
        help="push every vehicle's stream to this address too (repeatable)",
    )
    n.add_argument(
        "--signing-key",
        default=None,
        metavar="KEY",
        help="MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256, as MAVProxy)",
    )
    n.add_argument(
        "--signing-key-file",
        default=None,
        metavar="FILE",
        help="read the signing key or passphrase from FILE",
    )
    t = p.add_argument_group("time")
    t.add_argument(
        "--speedup",
        type=_positive,
        default=1.0,
        help="simulated seconds per real second (default 1)",
    )
    t.add_argument(
        "--duration",
        type=_positive,
        default=None,
        help="stop after this many simulated seconds (default: run until Ctrl-C)",
    )
    t.add_argument("--dt", type=_positive, default=0.05, help="physics step, s (default 0.05)")
    ls = p.add_argument_group(
        "lockstep (for launchers)",
        "With --lockstep-port, simulated time stands still until a launcher moves it with\n"
        "ASCII datagrams to the control port (docs/fw_sim_lockstep.md):\n"
        "  STEP 12.5  apply every MAVLink message already sent to the vehicles, run the\n"
        "             simulation to t = 12.5 s, send the telemetry due, then answer DONE 12.5\n"
        "  STOP       answer BYE and exit (status 0)\n"
        "anything else is answered ERR <reason> and ignored. Ground stations are answered\n"
        "between steps too, but no time passes. Step in multiples of --dt; --speedup is\n"
        "ignored; --duration ends the run after the STEP that reaches it.",
    )
    ls.add_argument(
        "--lockstep-port",
        type=_port,
        default=None,
        metavar="PORT",
        help="UDP control port on --bind (0 picks a free one; it is logged as 'lockstep "
        "control on HOST:PORT' and written to --ready-file)",
    )
    ls.add_argument(
        "--ready-file",
        default=None,
        metavar="PATH",
        help='once every socket is bound, write {"lockstep_port": P, "ports": [vehicle '
        "UDP ports]} to PATH (written to a temporary file and renamed, so a launcher "
        "polling for PATH never reads half of it; lockstep_port is null without "
        "--lockstep-port)",
    )
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """The run the arguments describe; LayoutError for a bad --layout, ValueError otherwise."""
    lat, lon, alt = args.home
    if args.origin is not None:
        o_lat, o_lon, o_alt = args.origin
        frame = GeoFrame(o_lat, o_lon, alt if o_alt is None else o_alt)
    else:
        frame = GeoFrame(lat, lon, alt)
    home = frame.to_local(lat, lon)
    key = signing_key(args.signing_key, file=args.signing_key_file)
    airframe = AirframeParams(
        cruise_speed=args.speed,
        max_bank_deg=args.max_bank,
        max_speed=max(50.0, args.speed),
        min_speed=min(10.0, args.speed),
    )
    common = SimConfig(
        frame=frame,
        home=home,
        spacing=args.spacing,
        heading_deg=args.heading,
        airframe=airframe,
        battery=BatteryParams(),
        initial_battery=args.battery,
        flavour=get_flavour(args.autopilot),
        signing_key=key,
        airborne=args.airborne,
        dt=args.dt,
        seed=args.seed,
        speedup=args.speedup,
    )
    if args.layout is None:
        return dataclasses.replace(
            common,
            count=1 if args.count is None else args.count,
            first_sysid=args.sysid,
            fail_times=dict(args.fail),
        )
    layout = load_layout(
        args.layout,
        airframe=common.airframe,
        battery=common.battery,
        loiter_radius=common.loiter_radius,
    )
    return dataclasses.replace(
        common,
        count=len(layout.vehicles),
        first_sysid=layout.first_sysid,
        airframe=layout.airframe,
        battery=layout.battery,
        loiter_radius=layout.loiter_radius,
        vehicles=layout.vehicles,
    )


def write_ready_file(path: str | Path, lockstep_port: int | None, ports: Sequence[int]) -> None:
    """Write the ports atomically: a temporary file beside ``path``, then a rename."""
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    body = json.dumps({"lockstep_port": lockstep_port, "ports": list(ports)})
    try:
        tmp.write_text(body + "\n", encoding="utf-8")
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def serve(
    config: SimConfig,
    *,
    base_port: int,
    port_step: int,
    bind: str,
    gcs: Sequence[Address],
    duration: float | None,
    lockstep_port: int | None = None,
    ready_file: str | Path | None = None,
) -> int:
    """Run the vehicles until Ctrl-C, SIGTERM, ``duration`` or (lockstep) a STOP."""
    sim = Simulation(config, unix_time_at_start=time.time())
    clock: ManualClock | ScaledClock
    if lockstep_port is not None:
        clock = ManualClock()
    else:
        clock = ScaledClock(config.speedup)
        for v in sim.vehicles:
            # SIM_SPEEDUP set on any vehicle changes the whole process's clock.
            v.params.on_change = _chain(v.params.on_change, clock)
    host = UdpHost(sim, clock, bind_host=bind, base_port=base_port, port_step=port_step, gcs=gcs)
    control: socket.socket | None = None
    try:
        if lockstep_port is not None:
            control = bind_udp(bind, lockstep_port, what="lockstep control", flag="--lockstep-port")

        def _stop(signum: int, frame: FrameType | None) -> None:
            host.stop()

        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)
        ports = host.ports
        log.info(
            "%d vehicle(s), system ids %d..%d, UDP %s:%s, %s",
            config.count,
            config.first_sysid,
            config.first_sysid + config.count - 1,
            bind,
            _port_span(ports),
            "lockstep" if control is not None else f"speed-up {config.speedup:g}x",
        )
        control_port: int | None = None
        if control is not None:
            control_port = int(control.getsockname()[1])
            log.info("lockstep control on %s:%d", bind, control_port)
        if ready_file is not None:
            try:
                write_ready_file(ready_file, control_port, ports)
            except OSError as exc:
                print(
                    f"fw-sim: error: cannot write --ready-file {ready_file}: {exc.strerror or exc}",
                    file=sys.stderr,
                )
                return 2
        if control is not None:
            host.run_lockstep(control, until=duration)
        else:
            host.run(until=duration)
    finally:
        if control is not None:
            control.close()
        host.close()
        log.info("%s", sim.input_summary())
    return 0


def _port_span(ports: Sequence[int]) -> str:
    if len(ports) == 1:
        return str(ports[0])
    step = ports[1] - ports[0]
    if step > 0 and list(ports) == list(range(ports[0], ports[-1] + 1, step)):
        return f"{ports[0]}..{ports[-1]}"
    return ",".join(map(str, ports))  # free ports (--base-port 0) follow no pattern


def _chain(
    previous: Callable[[str, float], None] | None, clock: ScaledClock
) -> Callable[[str, float], None]:
    def on_change(name: str, value: float) -> None:
        if previous is not None:
            previous(name, value)
        if name == "SIM_SPEEDUP":
            clock.set_speedup(value)

    return on_change


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s: %(message)s")
    if args.layout is not None:
        given = [flag for flag, value in (("--count", args.count), ("--fail", args.fail)) if value]
        if given:
            parser.error(
                f"--layout lists the vehicles, so {' and '.join(given)} cannot be used with it"
                " (put fail_time_s in the layout instead of --fail)"
            )
    try:
        config = config_from_args(args)
    except LayoutError as exc:
        # One line naming the file and the field, before anything starts.
        print(f"fw-sim: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        parser.error(str(exc))
    if args.command == "demo":
        from fw_sim.demo import run_demo

        return run_demo(config)
    try:
        return serve(
            config,
            base_port=args.base_port,
            port_step=args.port_step,
            bind=args.bind,
            gcs=args.gcs,
            duration=args.duration,
            lockstep_port=args.lockstep_port,
            ready_file=args.ready_file,
        )
    except PortInUseError as exc:
        print(f"fw-sim: error: {exc.strerror}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
