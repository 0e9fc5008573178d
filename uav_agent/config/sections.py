"""Scenario sections for the world, the swarm and the run: map, UAVs, targets, failures, energy.

Each section is a frozen, slotted dataclass; every field carries its unit, meaning and range in
a :class:`~uav_agent.config.params.Param`. Values are those of the paper (Table I, "Simulation
Setup") and of the project's algorithms.md; constraints between fields are checked by
:meth:`uav_agent.config.schema.Scenario.problems`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Annotated

from uav_agent.config.enums import TargetSet
from uav_agent.config.params import Param
from uav_agent.config.targets import TARGET_SETS, Position

__all__ = [
    "GRAVITY_MPS2",
    "EnergyConfig",
    "FailuresConfig",
    "MetricsWindow",
    "RunConfig",
    "SwarmConfig",
    "TargetsConfig",
    "WorldConfig",
]

GRAVITY_MPS2 = 9.80665
"""Standard gravity, m/s^2 (turn radius and rate of a coordinated turn)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class WorldConfig:
    """The map, the base station, the radio range and the geographic home of the local frame."""

    width_m: Annotated[float, Param("m", "Map extent east-west (paper: 6 km).", gt=0)] = 6000.0
    height_m: Annotated[float, Param("m", "Map extent south-north (paper: 6 km).", gt=0)] = 6000.0
    cell_m: Annotated[
        float,
        Param(
            "m",
            "Side of a square grid cell (pheromone, waypoints, coverage); must divide the map.",
            gt=0,
        ),
    ] = 100.0
    bs_position_m: Annotated[
        tuple[float, float],
        Param("m", "Base station (east, north); airborne and static (paper: bottom centre).", ge=0),
    ] = (3000.0, 200.0)
    bs_altitude_m: Annotated[
        float, Param("m", "Base station altitude above the local frame's zero.", ge=0)
    ] = 300.0
    radio_range_m: Annotated[
        float, Param("m", "Radio range R: unit disk, line of sight, no fading (paper: 1 km).", gt=0)
    ] = 1000.0
    origin_lat_deg: Annotated[
        float,
        Param(
            "deg",
            "Latitude of the map's south-west corner (MAVLink boundary only). Default: the "
            "Black Rock Desert playa, Nevada, flat and open.",
            gt=-90,
            lt=90,
        ),
    ] = 40.77
    origin_lon_deg: Annotated[
        float, Param("deg", "Longitude of the map's south-west corner.", ge=-180, le=180)
    ] = -119.24
    origin_alt_m: Annotated[
        float, Param("m", "Altitude above mean sea level of the local frame's zero.", ge=-500)
    ] = 1190.0

    @property
    def cells_e(self) -> int:
        """Number of grid cells east-west (60)."""
        return round(self.width_m / self.cell_m)

    @property
    def cells_n(self) -> int:
        """Number of grid cells south-north (60)."""
        return round(self.height_m / self.cell_m)

    @property
    def n_cells(self) -> int:
        """Number of grid cells of the map (3600)."""
        return self.cells_e * self.cells_n

    def contains(self, position: Position) -> bool:
        """Whether a local (east, north) position lies on the map, edges included."""
        east, north = position
        return 0.0 <= east <= self.width_m and 0.0 <= north <= self.height_m


@dataclass(frozen=True, slots=True, kw_only=True)
class SwarmConfig:
    """The UAVs: number, constant airspeed and altitude, launch area, turn performance."""

    uavs: Annotated[
        int,
        Param(
            "1",
            "Number of UAVs, BS not included (paper: 30 or 50); at most 255, as each is a "
            "MAVLink system id (1..255), in the engine's vehicle models as in `gcs run`.",
            ge=1,
        ),
    ] = 30
    speed_mps: Annotated[
        float,
        Param(
            "m/s",
            "Constant airspeed of every UAV (paper: 20 or 40 m/s); ArduPlane's "
            "AIRSPEED_CRUISE range.",
            ge=5,
            le=100,
        ),
    ] = 20.0
    altitude_m: Annotated[
        float,
        Param("m", "Constant flight altitude above the local frame's zero.", gt=0, le=10000),
    ] = 300.0
    launch_center_m: Annotated[
        tuple[float, float],
        Param("m", "Centre (east, north) of the launch box, near the BS.", ge=0),
    ] = (3000.0, 300.0)
    launch_half_extent_m: Annotated[
        tuple[float, float],
        Param(
            "m", "Half width (east, north) of the launch box; positions are uniform in it.", ge=0
        ),
    ] = (200.0, 200.0)
    max_bank_deg: Annotated[
        float,
        Param(
            "deg",
            "Bank limit of a coordinated turn; turn rate = g tan(bank) / v (45 is conservative).",
            ge=1,
            le=80,
        ),
    ] = 60.0
    roll_rate_deg_s: Annotated[
        float,
        Param(
            "deg/s",
            "How fast the bank follows the guidance's demand (ArduPlane-class: 90). BS-CAP's "
            "point-mass UAVs turn at once: 100000 stands for that (docs/bscap.md).",
            ge=1,
            le=100000,
        ),
    ] = 90.0
    l1_period_s: Annotated[
        float,
        Param(
            "s",
            "Period of the L1 lateral guidance (ArduPlane's NAVL1_PERIOD, default 17); shorter "
            "tracks a new heading more tightly.",
            ge=1,
            le=60,
        ),
    ] = 17.0
    loiter_radius_m: Annotated[
        float,
        Param(
            "m",
            "Radius of the circle a target UAV or a relay loiters on (at most 32767: "
            "ArduPilot's WP_LOITER_RAD, which the vehicle takes it as, is 16-bit).",
            gt=0,
            le=32767,
        ),
    ] = 100.0

    @property
    def min_turn_radius_m(self) -> float:
        """Tightest turn at the bank limit, v^2 / (g tan(bank)) (23.5 m at 20 m/s, 60 deg)."""
        return self.speed_mps**2 / (GRAVITY_MPS2 * math.tan(math.radians(self.max_bank_deg)))

    @property
    def max_turn_rate_dps(self) -> float:
        """Turn rate at the bank limit, deg/s (48.7 at 20 m/s, 60 deg)."""
        rate = GRAVITY_MPS2 * math.tan(math.radians(self.max_bank_deg)) / self.speed_mps
        return math.degrees(rate)


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetsConfig:
    """Where the targets are: a named set of the paper or explicit positions (not both)."""

    set: Annotated[
        TargetSet | None,
        Param("1", "Named target set C1-C6 of the paper, or null to use positions_m."),
    ] = TargetSet.C1
    positions_m: Annotated[
        tuple[tuple[float, float], ...],
        Param("m", "Explicit target (east, north) positions; only when set is null.", ge=0),
    ] = ()

    @property
    def positions(self) -> tuple[Position, ...]:
        """The target positions in effect: the named set's, or ``positions_m``."""
        if self.set is not None:
            return TARGET_SETS[self.set]
        return self.positions_m


@dataclass(frozen=True, slots=True, kw_only=True)
class FailuresConfig:
    """Node failures: a fixed fraction of UAVs each stop (no radio, no telemetry) once."""

    fraction: Annotated[
        float, Param("1", "Fraction of UAVs that fail (paper: 0, 0.2 or 0.3).", ge=0, le=1)
    ] = 0.0
    window_start_s: Annotated[
        float, Param("s", "Failure times are uniform in [window_start_s, window_end_s].", ge=0)
    ] = 1000.0
    window_end_s: Annotated[float, Param("s", "End of the failure-time window.", ge=0)] = 3000.0


class MetricsWindow(StrEnum):
    """Which interval the swarm metrics (coverage, fairness, connectivity) cover."""

    FIXED = "fixed"
    """``[metrics_start_s, metrics_end_s)``: the paper's 1000-3000 s."""
    AFTER_TARGETS = "after-targets"
    """The ``metrics_end_s - metrics_start_s`` seconds (2000 s) from the instant the last
    target is found, cut at the end of the run: the paper's "2000 s after the targets are
    found". A target never found leaves no window (the swarm metrics are null); a scenario
    without targets uses the fixed window."""


@dataclass(frozen=True, slots=True, kw_only=True)
class RunConfig:
    """Simulated duration, the metrics window, the physics step and the random seed."""

    duration_s: Annotated[
        float,
        Param("s", "Simulated time: 1000 s to find the targets + 2000 s measured.", gt=0),
    ] = 3000.0
    metrics_start_s: Annotated[float, Param("s", "Start of the metrics window.", ge=0)] = 1000.0
    metrics_end_s: Annotated[
        float, Param("s", "End of the metrics window; at most duration_s.", gt=0)
    ] = 3000.0
    metrics_window: Annotated[
        MetricsWindow,
        Param(
            "1",
            "Window of the swarm metrics (Cv, F, Vf, degree, BS-connected, components): "
            "fixed = [metrics_start_s, metrics_end_s); after-targets = the "
            "metrics_end_s - metrics_start_s seconds from when the last target is found, cut "
            "at the run's end (a target never found: no window, those metrics null; no "
            "targets: fixed). Routing metrics always use the fixed window.",
        ),
    ] = MetricsWindow.FIXED
    physics_dt_s: Annotated[
        float,
        Param(
            "s",
            "Time step of the fixed-wing point-mass integration (L1 guidance holds a loiter "
            "to 1 cm at 0.2 s and 40 m/s).",
            gt=0,
            le=1,
        ),
    ] = 0.2
    seed: Annotated[
        int,
        Param("1", "Seed of the run; every random stream derives from it.", ge=0, le=2**32 - 1),
    ] = 1
    repetitions: Annotated[
        int,
        Param(
            "1",
            "Runs per point for a batch: seeds seed .. seed + repetitions - 1 (paper: 30).",
            ge=1,
        ),
    ] = 30

    @property
    def metrics_window_s(self) -> float:
        """Length of the metrics window (2000 s)."""
        return self.metrics_end_s - self.metrics_start_s


@dataclass(frozen=True, slots=True, kw_only=True)
class EnergyConfig:
    """Battery model, in percent (decision: the paper gives no numbers).

    Drain (%/s) = idle + per-metre drain x airspeed + bank drain x (1 / cos(bank) - 1)
    + transmit drain x Mbit/s sent: the form of fw_sim's BatteryParams, plus the radio.
    Defaults: a 100 Wh battery, 36 W + 0.9 W per m/s (54 W at 20 m/s, 72 W at 40 m/s),
    a 1 W radio at 11 Mbit/s. In level flight a UAV that starts below 65 % (20 m/s) or
    80 % (40 m/s) crosses En_th = 20 % before 3000 s.
    """

    initial_min_pct: Annotated[
        float, Param("%", "Initial battery levels are uniform in [min, max].", ge=0, le=100)
    ] = 60.0
    initial_max_pct: Annotated[
        float, Param("%", "Upper end of the initial battery level range.", ge=0, le=100)
    ] = 100.0
    idle_drain_pct_per_s: Annotated[
        float, Param("%/s", "Drain independent of speed (avionics, motor at zero thrust).", ge=0)
    ] = 0.01
    speed_drain_pct_per_m: Annotated[
        float, Param("%/m", "Extra drain per m/s of airspeed, i.e. per metre flown.", ge=0)
    ] = 0.00025
    bank_drain_pct_per_s: Annotated[
        float,
        Param("%/s", "Extra drain per unit of excess load factor 1 / cos(bank) - 1.", ge=0),
    ] = 0.005
    tx_drain_pct_per_mbit: Annotated[
        float,
        Param(
            "%/Mbit", "Drain per megabit of data transmitted (control traffic is negligible).", ge=0
        ),
    ] = 2.5e-5
    return_to_bs: Annotated[
        bool,
        Param(
            "1", "Whether a UAV below En_th flies back to the BS (and leaves routes under Pipe)."
        ),
    ] = False

    def drain_pct_per_s(
        self, speed_mps: float, bank_deg: float = 0.0, tx_mbps: float = 0.0
    ) -> float:
        """Battery drain, %/s, at an airspeed, a bank angle and a transmitted bit rate."""
        excess_load = 1.0 / math.cos(math.radians(bank_deg)) - 1.0
        return (
            self.idle_drain_pct_per_s
            + self.speed_drain_pct_per_m * speed_mps
            + self.bank_drain_pct_per_s * excess_load
            + self.tx_drain_pct_per_mbit * tx_mbps
        )
