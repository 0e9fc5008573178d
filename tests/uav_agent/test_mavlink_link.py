"""MavlinkLink against a real fw_sim vehicle over loopback UDP.

Every test starts fw_sim in-process (its UDP host on a thread, under a ScaledClock) and talks
to it through real sockets with pymavlink. Flight durations are measured in simulated time
(``sim.time``); wall-clock limits are only guards against a hang.
"""

from __future__ import annotations

import math
import random
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from fw_sim.autopilot.mission import Cmd
from fw_sim.autopilot.modes import PlaneMode
from fw_sim.autopilot.vehicle import SimVehicle
from fw_sim.clock import ScaledClock
from fw_sim.geo import GeoFrame
from fw_sim.mavlink import commands as fw_commands
from fw_sim.mavlink.codec import signing_key
from fw_sim.mavlink.endpoint import VehicleEndpoint
from fw_sim.simulation import SimConfig, Simulation
from fw_sim.udp import UdpHost
from uav_agent.adapters.mavlink_link import PLANE_MODE_GUIDED, MavlinkLink, MavlinkLinkError
from uav_agent.core.io import GoTo, Loiter, Telemetry

FRAME = GeoFrame(-35.363261, 149.165230, 584.0)
GPI = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


@dataclass
class RunningSim:
    """One fw_sim vehicle served over UDP from a thread that can be stopped and restarted."""

    sim: Simulation
    host: UdpHost
    thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.host.ports[0]}"

    @property
    def vehicle(self) -> SimVehicle:
        return self.sim.vehicles[0]

    @property
    def endpoint(self) -> VehicleEndpoint:
        return self.sim.endpoints[0]

    def start(self) -> None:
        self.thread = threading.Thread(target=self.host.run, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        """Silence the vehicle: nothing is read or sent until ``start()``."""
        self.host.stop()
        if self.thread is not None:
            self.thread.join(timeout=10)
            assert not self.thread.is_alive()
            self.thread = None


SimFactory = Callable[..., RunningSim]


@pytest.fixture
def make_sim() -> Iterator[SimFactory]:
    """Build (and optionally start) fw_sim hosts; all are stopped and closed afterwards."""
    with ExitStack() as stack:

        def make(
            *, start: bool = True, gcs: Sequence[tuple[str, int]] = (), **config: Any
        ) -> RunningSim:
            config.setdefault("frame", FRAME)
            cfg = SimConfig(**config)
            sim = Simulation(cfg, unix_time_at_start=time.time())
            host = UdpHost(sim, ScaledClock(cfg.speedup), base_port=0, gcs=gcs)
            rs = RunningSim(sim, host)
            stack.callback(host.close)
            stack.callback(rs.stop)
            if start:
                rs.start()
            return rs

        yield make


@pytest.fixture
def links() -> Iterator[Callable[..., MavlinkLink]]:
    """Open MavlinkLinks; all are closed afterwards."""
    with ExitStack() as stack:

        def make(url: str, **kwargs: Any) -> MavlinkLink:
            return stack.enter_context(MavlinkLink(url, FRAME, **kwargs))

        yield make


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def pump(
    link: MavlinkLink,
    until: Callable[[], bool],
    *,
    guard_s: float = 15.0,
    out: list[Telemetry] | None = None,
) -> list[Telemetry]:
    """Poll the link until ``until()`` holds; ``guard_s`` of wall time only stops a hang."""
    got: list[Telemetry] = [] if out is None else out
    end = time.monotonic() + guard_s
    while not until():
        assert time.monotonic() < end, "guard timeout"
        link.wait(0.02)
        tel = link.poll()
        if tel is not None:
            got.append(tel)
    return got


def fly(link: MavlinkLink, rs: RunningSim, seconds: float, **kwargs: Any) -> list[Telemetry]:
    """Poll for ``seconds`` of simulated time; the telemetry received meanwhile."""
    t_end = rs.sim.time + seconds
    return pump(link, lambda: rs.sim.time >= t_end, **kwargs)


# --- connect -------------------------------------------------------------------------------


def test_connect_ignores_other_heartbeats_and_switches_to_guided(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    port = free_udp_port()
    rs = make_sim(start=False, airborne=PlaneMode.LOITER, gcs=[("127.0.0.1", port)])
    link = links(f"udpin:127.0.0.1:{port}", sysid_target=1)
    decoys = [
        # A ground station, a camera claiming to be an autopilot, another plane.
        (255, 190, M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID),
        (1, 100, M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_ARDUPILOTMEGA),
        (42, 1, M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA),
    ]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for sysid, compid, mav_type, autopilot in decoys:
            hb = M.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, 0, 3)
            s.sendto(hb.pack(M.MAVLink(None, sysid, compid)), ("127.0.0.1", port))
    for _ in range(20):  # the decoys are read, and none is taken for the autopilot
        link.wait(0.01)
        link.poll()
    assert link.counters["messages_in"] == len(decoys)
    assert link.target_system is None and not link.connected
    rs.start()
    link.connect(10.0)
    assert link.connected
    assert link.target_system == 1
    assert link.mode == PLANE_MODE_GUIDED == PlaneMode.GUIDED
    assert rs.vehicle.mode == PlaneMode.GUIDED
    assert link.armed  # airborne: armed by its "pilot"; the link did not arm it


def test_connect_arms_only_when_asked(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    rs = make_sim(speedup=5.0)
    link = links(rs.url)
    link.connect(10.0)
    assert link.mode == PlaneMode.GUIDED and not link.armed and not rs.vehicle.armed
    link.connect(10.0, arm=True)
    assert link.armed and rs.vehicle.armed and rs.vehicle.flying


def test_connect_raises_when_guided_is_refused(
    make_sim: SimFactory, links: Callable[..., MavlinkLink], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(
        fw_commands.HANDLERS, Cmd.DO_SET_MODE, lambda ep, c, now: fw_commands.DENIED
    )
    rs = make_sim(speedup=5.0, airborne=PlaneMode.RTL)
    link = links(rs.url)
    with pytest.raises(MavlinkLinkError, match="refused GUIDED"):
        link.connect(10.0)
    assert rs.vehicle.mode == PlaneMode.RTL


def test_connect_times_out_without_an_autopilot(links: Callable[..., MavlinkLink]) -> None:
    link = links(f"udpout:127.0.0.1:{free_udp_port()}")
    with pytest.raises(TimeoutError, match="HEARTBEAT"):
        link.connect(0.5)
    assert link.counters["heartbeats_sent"] >= 1


# --- telemetry -----------------------------------------------------------------------------


def test_telemetry_arrives_at_4hz_in_local_metres(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    # Flying straight (MANUAL: wings level) on a 60 degree heading, far from the origin.
    rs = make_sim(
        start=False, speedup=4.0, airborne=PlaneMode.MANUAL, home=(1500.0, 800.0), heading_deg=60
    )
    rs.endpoint.schedule.set_interval(GPI, 1.0, 0.0)  # 1 Hz: the link must ask for 4 Hz
    rs.start()
    link = links(rs.url)
    link.connect(10.0, guided=False)
    assert link.mode == PlaneMode.MANUAL
    pump(link, lambda: rs.endpoint.schedule.interval_of(GPI) == 0.25)
    fly(link, rs, 1.0)
    n0, t0 = link.counters["positions"], rs.sim.time
    samples: list[tuple[Telemetry, tuple[float, float]]] = []
    t_end = t0 + 8.0
    end = time.monotonic() + 15.0
    while rs.sim.time < t_end:
        assert time.monotonic() < end, "guard timeout"
        link.wait(0.02)
        tel = link.poll()
        if tel is not None:
            samples.append((tel, rs.vehicle.position))
    rate = (link.counters["positions"] - n0) / (rs.sim.time - t0)
    assert 3.5 < rate < 4.5
    # poll() returns the latest position only: how many of them a poll loop sees depends on
    # how often it ran on a loaded machine, so only "some, each checked" is asserted.
    assert len(samples) >= 4
    ux, uy = math.sin(math.radians(60)), math.cos(math.radians(60))
    for tel, (e, n) in samples:
        de, dn = e - tel.position[0], n - tel.position[1]
        along, across = de * ux + dn * uy, de * uy - dn * ux
        # The vehicle is ahead by the message's age; across the track the conversion is exact.
        assert abs(across) < 0.05
        assert -0.05 < along < 20.0 * 2.0  # at most 2 s old
        assert tel.velocity == pytest.approx((20.0 * ux, 20.0 * uy), abs=0.02)
        assert tel.altitude_m == pytest.approx(100.0, abs=0.01)
    assert 95.0 < samples[-1][0].battery_pct <= 100.0
    assert link.telemetry == samples[-1][0]


def test_goto_is_refused_outside_guided_and_loiter_switches_to_guided(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    rs = make_sim(airborne=PlaneMode.CRUISE)
    link = links(rs.url)
    link.connect(10.0, guided=False)
    link.send(GoTo((500.0, 500.0), (600.0, 600.0), 100.0))
    pump(link, lambda: not link.pending())
    assert link.counters["commands_rejected"] == 1  # MAV_MISSION_ERROR: not in GUIDED
    assert link.counters["commands_retried"] == 0  # a refusal is final
    assert rs.vehicle.mode == PlaneMode.CRUISE
    link.send(Loiter((500.0, 500.0), 120.0, 110.0))  # DO_REPOSITION may change the mode
    pump(link, lambda: not link.pending() and link.mode == PlaneMode.GUIDED)
    assert link.counters["commands_acked"] == 1
    target = rs.vehicle.guided_target
    assert target is not None
    assert (target.east, target.north, target.alt) == pytest.approx((500.0, 500.0, 110.0), abs=0.02)


# --- guided commands -----------------------------------------------------------------------


def test_goto_flies_toward_the_aim(make_sim: SimFactory, links: Callable[..., MavlinkLink]) -> None:
    rs = make_sim(speedup=25.0, airborne=PlaneMode.GUIDED)
    link = links(rs.url)
    link.connect(10.0)
    aim = (1500.0, -700.0)
    link.send(GoTo((900.0, -400.0), aim, 120.0))
    pump(link, lambda: link.counters["commands_acked"] == 1)
    target = rs.vehicle.guided_target
    assert target is not None
    assert (target.east, target.north, target.alt) == pytest.approx((*aim, 120.0), abs=0.02)
    before = link.counters["positions"]
    track = fly(link, rs, 40.0)
    dist = [math.dist(t.position, aim) for t in track]
    # Every 4 Hz position arrives (counted), but poll() hands over the latest only: the
    # track's length follows the poll loop's pace at 25x, not the link's.
    assert link.counters["positions"] - before >= 80 and len(dist) >= 4
    assert dist[-1] < dist[0] - 500.0  # 800 m flown in 40 s, some of it turning
    assert track[-1].altitude_m == pytest.approx(120.0, abs=0.5)


@pytest.mark.parametrize("clockwise", [True, False])
def test_loiter_circles_the_centre_at_the_radius(
    make_sim: SimFactory, links: Callable[..., MavlinkLink], clockwise: bool
) -> None:
    rs = make_sim(speedup=30.0, airborne=PlaneMode.GUIDED)
    link = links(rs.url)
    link.connect(10.0)
    centre, radius = (700.0, 300.0), 180.0  # WP_LOITER_RAD is 100: the radius is ours
    link.send(Loiter(centre, radius, 130.0, clockwise=clockwise))
    pump(link, lambda: link.counters["commands_acked"] == 1)
    fly(link, rs, 75.0)  # 760 m to the circle, then the capture
    before = link.counters["positions"]
    circle = fly(link, rs, 60.0)  # one turn takes 2 pi 180 / 20 = 57 s
    # 240 positions at 4 Hz arrive (counted); poll() hands over the latest only, so how
    # many the loop sees at 30x follows the machine's load: each one seen is checked.
    assert link.counters["positions"] - before >= 120 and len(circle) >= 8
    radii = [math.dist(t.position, centre) for t in circle]
    assert sum(radii) / len(radii) == pytest.approx(radius, abs=5.0)
    assert max(abs(r - radius) for r in radii) < 10.0
    assert all(t.altitude_m == pytest.approx(130.0, abs=0.5) for t in circle)
    # Angular momentum about the centre: negative seen from above is clockwise.
    spins = [
        (t.position[0] - centre[0]) * t.velocity[1] - (t.position[1] - centre[1]) * t.velocity[0]
        for t in circle
    ]
    assert all((s < 0) == clockwise for s in spins)


# --- signing -------------------------------------------------------------------------------


def test_signed_link_works_and_a_wrong_key_gets_nothing(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    key = signing_key("correct horse battery staple")
    wrong = signing_key("wrong key")
    assert key is not None and wrong is not None
    port = free_udp_port()
    # The vehicle signs everything and also pushes its stream to a listener on ``port``.
    rs = make_sim(
        speedup=10.0, airborne=PlaneMode.LOITER, signing_key=key, gcs=[("127.0.0.1", port)]
    )
    good = links(rs.url, signing_key=key)
    good.connect(10.0)
    assert rs.vehicle.mode == PlaneMode.GUIDED
    good.send(GoTo((300.0, 300.0), (400.0, 400.0), 100.0))
    got = pump(good, lambda: good.counters["commands_acked"] == 1)
    got += fly(good, rs, 2.0)
    assert got
    assert rs.endpoint.counters["bad_signature"] == 0
    assert good.counters["frames_bad"] == 0
    good.close()

    bad = links(f"udpin:127.0.0.1:{port}", signing_key=wrong)
    with pytest.raises(TimeoutError):
        bad.connect(2.5)
    assert not bad.connected and bad.telemetry is None
    assert bad.counters["frames_bad_signature"] > 0
    assert bad.counters["positions"] == 0
    assert rs.endpoint.counters["bad_signature"] > 0  # its heartbeats were refused too


# --- robustness ----------------------------------------------------------------------------


def test_garbage_datagrams_are_counted_not_fatal(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    port = free_udp_port()
    rs = make_sim(speedup=10.0, airborne=PlaneMode.GUIDED, gcs=[("127.0.0.1", port)])
    link = links(f"udpin:127.0.0.1:{port}")
    link.connect(10.0)
    fly(link, rs, 1.0)
    rng = random.Random(7)
    frame = M.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0).pack(
        M.MAVLink(None, 1, 1)
    )
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(200):
            blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            s.sendto(blob, ("127.0.0.1", port))
        s.sendto(frame[:-3], ("127.0.0.1", port))  # truncated
        s.sendto(frame[:-1] + bytes([frame[-1] ^ 0xFF]), ("127.0.0.1", port))  # bad CRC
        n0 = link.counters["positions"]
        after = fly(link, rs, 2.0)
    assert link.counters["frames_bad"] > 0
    assert link.connected
    assert link.counters["positions"] > n0 and after
    # The corrupted position at (0, 0) was dropped: every position is the plane's.
    assert all(math.dist(t.position, rs.vehicle.position) < 50.0 for t in after)


def test_link_loss_is_detected_and_recovered(
    make_sim: SimFactory, links: Callable[..., MavlinkLink]
) -> None:
    rs = make_sim(speedup=10.0, airborne=PlaneMode.GUIDED)
    link = links(rs.url, link_timeout_s=1.0)
    link.connect(10.0)
    fly(link, rs, 2.0)
    assert link.connected

    rs.stop()
    aim = (-800.0, 900.0)
    link.send(GoTo((-500.0, 600.0), aim, 110.0))
    pump(link, lambda: not link.connected)
    assert link.counters["link_lost"] == 1
    # Unanswered: sent again three times, 1 s apart, then given up.
    pump(link, lambda: not link.pending(), guard_s=10.0)
    assert link.counters["commands_retried"] == 3
    assert link.counters["commands_timed_out"] == link.counters["commands_failed"] == 1
    # Meanwhile the autopilot changed mode and lost its position stream (a reboot, say).
    t = rs.sim.time
    rs.vehicle.set_mode(PlaneMode.LOITER, t)
    rs.endpoint.schedule.set_interval(GPI, 0.0, t)

    rs.start()
    n0 = link.counters["positions"]
    pump(link, lambda: link.connected and link.counters["positions"] > n0 + 4)
    assert link.counters["reconnects"] == 1
    pump(link, lambda: rs.vehicle.mode == PlaneMode.GUIDED and not link.pending())
    assert link.mode == PlaneMode.GUIDED
    assert rs.endpoint.schedule.interval_of(GPI) == 0.25
    # The last guided target was sent again once GUIDED was back.
    target = rs.vehicle.guided_target
    assert target is not None and (target.east, target.north) == pytest.approx(aim, abs=0.02)


def test_old_firmware_gets_request_data_stream(
    make_sim: SimFactory, links: Callable[..., MavlinkLink], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Firmware before ArduPilot 4.0 answers SET_MESSAGE_INTERVAL with UNSUPPORTED.
    monkeypatch.setitem(
        fw_commands.HANDLERS,
        Cmd.SET_MESSAGE_INTERVAL,
        lambda ep, c, now: fw_commands.UNSUPPORTED,
    )
    rs = make_sim(start=False, speedup=5.0, airborne=PlaneMode.GUIDED)
    rs.endpoint.schedule.set_interval(GPI, 1.0, 0.0)
    rs.start()
    link = links(rs.url)
    link.connect(10.0)
    pump(link, lambda: rs.endpoint.schedule.interval_of(GPI) == 0.25)
    assert link.counters["stream_fallbacks"] == 1


@dataclass
class _Clock:
    t: float = 0.0
    calls: list[float] = field(default_factory=list)

    def __call__(self) -> float:
        self.calls.append(self.t)
        return self.t


def test_heartbeat_at_1hz_on_the_given_clock(links: Callable[..., MavlinkLink]) -> None:
    clock = _Clock(100.0)
    link = links(f"udpout:127.0.0.1:{free_udp_port()}", clock=clock)  # nobody there
    sent = []
    for k in range(50):  # 5 s of the link's clock, in 0.1 s steps
        link.poll(100.0 + 0.1 * k)
        sent.append(link.counters["heartbeats_sent"])
    assert sent[0] == 1 and sent[-1] == 5
    assert link.get_timer() == pytest.approx(105.0)
    assert not clock.calls  # every deadline came from the ``now`` given
    with pytest.raises(MavlinkLinkError, match="before connect"):
        link.send(GoTo((0.0, 0.0), (1.0, 1.0), 100.0))
    link.close()
    assert link.poll(200.0) is None
    with pytest.raises(MavlinkLinkError, match="closed"):
        link.connect(1.0)
