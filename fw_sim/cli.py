"""``fw-sim``: run simulated fixed-wing vehicles that MAVLink ground stations can fly.

Argument parsing only; ``serve(config, ...)`` and ``fw_sim.demo.main`` do the work.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from collections.abc import Callable, Sequence
from types import FrameType

from fw_sim.autopilot.modes import PlaneMode, parse_mode
from fw_sim.clock import ScaledClock
from fw_sim.geo import GeoFrame
from fw_sim.mavlink.codec import signing_key
from fw_sim.mavlink.flavour import FLAVOURS, get_flavour
from fw_sim.model.params import AirframeParams, BatteryParams
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import Address, PortInUseError, UdpHost

log = logging.getLogger("fw_sim")

EPILOG = """\
examples:
  fw-sim                               one plane, UDP port 14550 on 127.0.0.1
  fw-sim --count 5 --base-port 14560   five planes on ports 14560, 14570, ... 14600
  fw-sim --gcs udp:127.0.0.1:14550     also push telemetry to QGroundControl
  fw-sim --speedup 20 --airborne GUIDED
  fw-sim demo                          fly a short mission and print what happened

connect a ground station to vehicle i (system id i) with
  mavproxy.py --master udpout:127.0.0.1:PORT
  python -c "from pymavlink import mavutil; m = mavutil.mavlink_connection('udpout:127.0.0.1:PORT')"
(the vehicle answers whoever sends it a packet, e.g. the GCS's own heartbeat).
"""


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
    g.add_argument("--count", type=int, default=1, help="number of vehicles (default 1)")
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
        type=_triple,
        default=None,
        metavar="LAT,LON",
        help="south-west corner of the local map frame (default: the home point)",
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
        help="vehicle SYSID dies at this simulated time (repeatable)",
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
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def config_from_args(args: argparse.Namespace) -> SimConfig:
    lat, lon, alt = args.home
    if args.origin is not None:
        frame = GeoFrame(args.origin[0], args.origin[1], alt)
    else:
        frame = GeoFrame(lat, lon, alt)
    home = frame.to_local(lat, lon)
    key = signing_key(args.signing_key, file=args.signing_key_file)
    return SimConfig(
        count=args.count,
        first_sysid=args.sysid,
        frame=frame,
        home=home,
        spacing=args.spacing,
        heading_deg=args.heading,
        airframe=AirframeParams(
            cruise_speed=args.speed,
            max_bank_deg=args.max_bank,
            max_speed=max(50.0, args.speed),
            min_speed=min(10.0, args.speed),
        ),
        battery=BatteryParams(),
        initial_battery=args.battery,
        fail_times=dict(args.fail),
        flavour=get_flavour(args.autopilot),
        signing_key=key,
        airborne=args.airborne,
        dt=args.dt,
        seed=args.seed,
        speedup=args.speedup,
    )


def serve(
    config: SimConfig,
    *,
    base_port: int,
    port_step: int,
    bind: str,
    gcs: Sequence[Address],
    duration: float | None,
) -> int:
    clock = ScaledClock(config.speedup)
    sim = Simulation(config, unix_time_at_start=time.time())
    for v in sim.vehicles:
        # SIM_SPEEDUP set on any vehicle changes the whole process's clock.
        v.params.on_change = _chain(v.params.on_change, clock)
    host = UdpHost(sim, clock, bind_host=bind, base_port=base_port, port_step=port_step, gcs=gcs)

    def _stop(signum: int, frame: FrameType | None) -> None:
        host.stop()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    ports = host.ports
    log.info(
        "%d vehicle(s), system ids %d..%d, UDP %s:%s, speed-up %gx",
        config.count,
        config.first_sysid,
        config.first_sysid + config.count - 1,
        bind,
        ports[0] if len(ports) == 1 else f"{ports[0]}..{ports[-1]}",
        config.speedup,
    )
    try:
        host.run(until=duration)
    finally:
        host.close()
    return 0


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
    try:
        config = config_from_args(args)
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
        )
    except PortInUseError as exc:
        print(f"fw-sim: error: {exc.strerror}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
