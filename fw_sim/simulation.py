"""N simulated vehicles in one process, as one sans-IO object: fleet, autopilots, endpoints.

``advance_to(t)`` steps the shared fleet to ``t`` one fixed step at a time, letting every
autopilot act after each step (so a waypoint passed between two telemetry messages is still
seen), then runs each endpoint's due timers. Adapters feed datagrams in and take them out.

Vehicles start in a row (``home``, ``spacing``, one ``heading_deg``, a seeded battery draw),
or each where ``SimConfig.vehicles`` puts it (``fw-sim --layout``, see ``fw_sim.layout``).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.autopilot.vehicle import SimVehicle
from fw_sim.geo import GeoFrame
from fw_sim.mavlink.endpoint import VehicleEndpoint
from fw_sim.mavlink.flavour import ARDUPILOT, Flavour
from fw_sim.mavlink.guard import BadInputLog
from fw_sim.mavlink.telemetry import DUE_EPSILON
from fw_sim.model.fleet import Fleet
from fw_sim.model.params import AirframeParams, BatteryParams

log = logging.getLogger(__name__)


def whole_steps(t: float, dt: float) -> int:
    """How many physics steps of ``dt`` fit in ``t`` seconds.

    A ``t`` less than DUE_EPSILON short of a step boundary reaches it: a launcher that adds up
    its 0.2 s steps is some 1e-9 s below k * 0.2 after ten thousand of them.
    """
    return math.floor((t + DUE_EPSILON) / dt)


@dataclass(frozen=True, slots=True)
class VehicleInit:
    """The initial state of one vehicle, as a layout file gives it."""

    sysid: int
    east: float
    """Local position, metres east of the map origin."""
    north: float
    """Local position, metres north of the map origin."""
    heading_deg: float = 0.0
    """Clockwise from north, degrees."""
    battery_pct: float = 100.0
    """Initial charge, percent, in (0, 100]."""
    fail_time_s: float | None = None
    """Simulated time at which the vehicle dies (None: never), as ``--fail SYSID:T``."""


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Everything that defines a run of fw_sim; the command line fills it in."""

    count: int = 1
    first_sysid: int = 1
    frame: GeoFrame = field(default_factory=lambda: GeoFrame(-35.363261, 149.165230, 584.0))
    home: tuple[float, float] = (0.0, 0.0)
    """Local position of vehicle 1's home, metres; the others line up beside it."""
    spacing: float = 30.0
    """East distance between homes of consecutive vehicles, metres."""
    heading_deg: float = 0.0
    airframe: AirframeParams = field(default_factory=AirframeParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    initial_battery: tuple[float, float] = (100.0, 100.0)
    """Initial charge, uniform in [low, high] percent, drawn from the seeded generator."""
    fail_times: dict[int, float] = field(default_factory=dict)
    """Simulated time of death per system id."""
    flavour: Flavour = ARDUPILOT
    signing_key: bytes | None = None
    airborne: PlaneMode | None = None
    """Start armed and flying in this mode, instead of disarmed on the ground."""
    dt: float = 0.05
    seed: int = 0
    speedup: float = 1.0
    loiter_radius: float = 100.0
    wp_radius: float = 50.0
    vehicles: tuple[VehicleInit, ...] = ()
    """Per-vehicle initial state; when given it replaces the row (``home``, ``spacing``,
    ``heading_deg``, ``initial_battery``), and ``count`` and ``first_sysid`` must match it."""

    def __post_init__(self) -> None:
        if not 1 <= self.count <= 254:
            raise ValueError(f"count must be in [1, 254], got {self.count}")
        if not 1 <= self.first_sysid <= 255 - self.count:
            raise ValueError(
                f"system ids {self.first_sysid}..{self.first_sysid + self.count - 1}"
                " do not fit in 1..254"
            )
        low, high = self.initial_battery
        if not 0 < low <= high <= 100:
            raise ValueError(f"initial battery range must be within (0, 100], got {low}-{high}")
        if self.vehicles:
            if len(self.vehicles) != self.count:
                raise ValueError(
                    f"count is {self.count} but {len(self.vehicles)} vehicles are laid out"
                )
            for k, v in enumerate(self.vehicles):
                if v.sysid != self.first_sysid + k:
                    raise ValueError(
                        f"vehicle {k} has system id {v.sysid}, expected {self.first_sysid + k}"
                        " (consecutive from the first)"
                    )
                if not 0 < v.battery_pct <= 100:
                    raise ValueError(
                        f"vehicle {v.sysid}: battery must be within (0, 100], got {v.battery_pct}"
                    )


class Simulation:
    """The fleet, its autopilots and their MAVLink endpoints under one simulated clock."""

    def __init__(self, config: SimConfig, *, unix_time_at_start: float = 0.0) -> None:
        self.config = config
        self.fleet = Fleet(config.count, config.airframe, config.battery, dt=config.dt)
        fail_times = dict(config.fail_times)
        homes: list[tuple[float, float]]
        headings: list[float]
        if config.vehicles:
            # Laid out one by one (fw-sim --layout), as the in-process swarm engine draws them.
            homes = [(vi.east, vi.north) for vi in config.vehicles]
            headings = [vi.heading_deg for vi in config.vehicles]
            self.fleet.battery[:] = [vi.battery_pct for vi in config.vehicles]
            for vi in config.vehicles:
                if vi.fail_time_s is not None:
                    fail_times[vi.sysid] = vi.fail_time_s
        else:
            rng = np.random.default_rng(config.seed)
            low, high = config.initial_battery
            self.fleet.battery[:] = rng.uniform(low, high, config.count) if high > low else high
            homes = [
                (config.home[0] + i * config.spacing, config.home[1]) for i in range(config.count)
            ]
            headings = [config.heading_deg] * config.count
        self.vehicles: list[SimVehicle] = []
        self.endpoints: list[VehicleEndpoint] = []
        # One log for the process: a flood that reaches every vehicle is one line per kind.
        self.bad_input = BadInputLog()
        for i in range(config.count):
            sysid = config.first_sysid + i
            v = SimVehicle(
                self.fleet,
                i,
                config.frame,
                sysid=sysid,
                home=homes[i],
                home_alt_amsl=config.frame.origin_alt,
                heading_deg=headings[i],
                item0_is_home=config.flavour.item0_is_home,
                speedup=config.speedup,
                loiter_radius=config.loiter_radius,
                wp_radius=config.wp_radius,
            )
            if sysid in fail_times:
                v.params.set("SIM_FAIL_TIME", fail_times[sysid])
            if config.airborne is not None:
                v.start_airborne(config.airborne, 0.0)
            self.vehicles.append(v)
            self.endpoints.append(
                VehicleEndpoint(
                    v,
                    flavour=config.flavour,
                    signing_key=config.signing_key,
                    unix_time_at_start=unix_time_at_start,
                    bad_input=self.bad_input,
                )
            )

    @property
    def time(self) -> float:
        return self.fleet.time

    def advance_to(self, t: float) -> None:
        fleet = self.fleet
        target = whole_steps(t, fleet.dt)
        vehicles = self.vehicles
        while fleet.steps < target:
            fleet.step()
            now = fleet.time
            for v in vehicles:
                try:
                    v.update(now)
                except Exception as exc:  # one vehicle's bug must not stop the others
                    self.bad_input.report(
                        "navigator error", f"vehicle {v.sysid}: {type(exc).__name__}: {exc}"
                    )
                    log.debug("navigator error on vehicle %d", v.sysid, exc_info=True)
        now = fleet.time
        for ep in self.endpoints:
            deadline = ep.get_timer()
            if ep.vehicle.events or (deadline is not None and deadline <= now + DUE_EPSILON):
                ep.handle_timer(now)

    def next_deadline(self) -> float:
        """The next time anything can happen: the next physics step, or now if a timer is due.

        Timers run in ``advance_to`` at the simulated time of the last whole step, so a
        deadline between two steps is served at the second of them; waking for it earlier
        would only spin (a 1 kHz SET_MESSAGE_INTERVAL used to busy-loop the host). So, as
        ArduPlane sends at most once per main loop, nothing is sent more often than once a
        physics step.
        """
        fleet = self.fleet
        due = fleet.time + DUE_EPSILON
        for ep in self.endpoints:
            d = ep.get_timer()
            if d is not None and d <= due:
                return d
        return fleet.time + fleet.dt

    def input_counters(self) -> Counter[str]:
        """Every endpoint's counters summed (bad frames, denied commands, pack errors, ...)."""
        total: Counter[str] = Counter()
        for ep in self.endpoints:
            total.update(ep.counters)
            total["mission_malformed"] += ep.mission.stats.malformed
        return total

    def input_summary(self) -> str:
        """One line for the log at exit: what arrived and what was refused or dropped."""
        c = self.input_counters()
        keys = (
            "datagrams_in",
            "messages_in",
            "bad_frames",
            "bad_signature",
            "commands_denied",
            "guided_items_rejected",
            "rejected_params",
            "unknown_params",
            "mission_malformed",
            "handler_errors",
            "build_errors",
            "pack_errors",
            "parsers_evicted",
        )
        counts = ", ".join(f"{k} {c[k]}" for k in keys)
        return f"MAVLink input: {counts}; {self.bad_input.summary()}"

    def endpoint_for(self, sysid: int) -> VehicleEndpoint:
        return self.endpoints[sysid - self.config.first_sysid]
