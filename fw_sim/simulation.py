"""N simulated vehicles in one process, as one sans-IO object: fleet, autopilots, endpoints.

``advance_to(t)`` steps the shared fleet to ``t`` one fixed step at a time, letting every
autopilot act after each step (so a waypoint passed between two telemetry messages is still
seen), then runs each endpoint's due timers. Adapters feed datagrams in and take them out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fw_sim.autopilot.modes import PlaneMode
from fw_sim.autopilot.vehicle import SimVehicle
from fw_sim.geo import GeoFrame
from fw_sim.mavlink.endpoint import VehicleEndpoint
from fw_sim.mavlink.flavour import ARDUPILOT, Flavour
from fw_sim.model.fleet import Fleet
from fw_sim.model.params import AirframeParams, BatteryParams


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


class Simulation:
    """The fleet, its autopilots and their MAVLink endpoints under one simulated clock."""

    def __init__(self, config: SimConfig, *, unix_time_at_start: float = 0.0) -> None:
        self.config = config
        self.fleet = Fleet(config.count, config.airframe, config.battery, dt=config.dt)
        rng = np.random.default_rng(config.seed)
        low, high = config.initial_battery
        self.fleet.battery[:] = rng.uniform(low, high, config.count) if high > low else high
        self.vehicles: list[SimVehicle] = []
        self.endpoints: list[VehicleEndpoint] = []
        for i in range(config.count):
            sysid = config.first_sysid + i
            home = (config.home[0] + i * config.spacing, config.home[1])
            v = SimVehicle(
                self.fleet,
                i,
                config.frame,
                sysid=sysid,
                home=home,
                home_alt_amsl=config.frame.origin_alt,
                heading_deg=config.heading_deg,
                item0_is_home=config.flavour.item0_is_home,
                speedup=config.speedup,
                loiter_radius=config.loiter_radius,
                wp_radius=config.wp_radius,
            )
            if sysid in config.fail_times:
                v.params.set("SIM_FAIL_TIME", config.fail_times[sysid])
            if config.airborne is not None:
                v.start_airborne(config.airborne, 0.0)
            self.vehicles.append(v)
            self.endpoints.append(
                VehicleEndpoint(
                    v,
                    flavour=config.flavour,
                    signing_key=config.signing_key,
                    unix_time_at_start=unix_time_at_start,
                )
            )

    @property
    def time(self) -> float:
        return self.fleet.time

    def advance_to(self, t: float) -> None:
        fleet = self.fleet
        target = math.floor(t / fleet.dt + 1e-9)
        vehicles = self.vehicles
        while fleet.steps < target:
            fleet.step()
            now = fleet.time
            for v in vehicles:
                v.update(now)
        now = fleet.time
        for ep in self.endpoints:
            deadline = ep.get_timer()
            if ep.vehicle.events or (deadline is not None and deadline <= now + 1e-9):
                ep.handle_timer(now)

    def next_deadline(self) -> float:
        """The next time anything is due: an endpoint timer, or the next physics step."""
        best = self.fleet.time + self.fleet.dt
        for ep in self.endpoints:
            d = ep.get_timer()
            if d is not None and d < best:
                best = d
        return best

    def endpoint_for(self, sysid: int) -> VehicleEndpoint:
        return self.endpoints[sysid - self.config.first_sysid]
