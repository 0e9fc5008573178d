"""What a run draws before anything moves: launch points, headings, batteries, failures.

One function for the in-process engine and for a SITL run's launcher (which hands the same
numbers to fw-sim as a layout file), so that both start from the same world for a seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fw_sim.model.params import AirframeParams, BatteryParams
from uav_agent.config import Scenario


@dataclass(frozen=True, slots=True)
class World:
    launch: npt.NDArray[np.float64]
    """(n, 2): each UAV's launch point, east/north metres."""
    headings_deg: npt.NDArray[np.float64]
    battery_pct: npt.NDArray[np.float64]
    failures: dict[int, float]
    """UAV node id (1..n) -> the time it fails, seconds."""


def draw_world(s: Scenario, world: np.random.Generator) -> World:
    n = s.swarm.uavs
    cx, cy = s.swarm.launch_center_m
    hx, hy = s.swarm.launch_half_extent_m
    launch = np.column_stack(
        [world.uniform(cx - hx, cx + hx, n), world.uniform(cy - hy, cy + hy, n)]
    )
    headings = world.uniform(0.0, 360.0, n)
    battery = world.uniform(s.energy.initial_min_pct, s.energy.initial_max_pct, n)
    # Failures: a fixed number of UAVs, each dying at a time uniform in the window.
    failures: dict[int, float] = {}
    k = s.failed_uavs
    if k > 0:
        chosen = world.choice(n, size=k, replace=False)
        times = world.uniform(s.failures.window_start_s, s.failures.window_end_s, k)
        for i, t in sorted(zip(chosen.tolist(), times.tolist(), strict=True)):
            failures[i + 1] = t
    return World(launch, headings, battery, failures)


def airframe_params(s: Scenario) -> AirframeParams:
    speed = s.swarm.speed_mps
    return AirframeParams(
        cruise_speed=speed,
        min_speed=min(10.0, speed),
        max_speed=max(50.0, speed),
        max_bank_deg=s.swarm.max_bank_deg,
        roll_rate_deg_s=s.swarm.roll_rate_deg_s,
        l1_period=s.swarm.l1_period_s,
        cruise_altitude=s.swarm.altitude_m,
    )


def battery_params(s: Scenario) -> BatteryParams:
    e = s.energy
    # speed_drain is per metre flown, i.e. per second per m/s: the same number as speed_rate.
    return BatteryParams(
        idle_rate=e.idle_drain_pct_per_s,
        speed_rate=e.speed_drain_pct_per_m,
        bank_rate=e.bank_drain_pct_per_s,
    )
