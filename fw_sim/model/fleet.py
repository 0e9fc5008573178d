"""The kinematic state of N fixed-wing planes, stepped together with numpy.

One ``Fleet`` holds every plane of a process (or of the in-process swarm engine) as arrays, so a
step costs a few dozen array operations whatever N is. Each plane follows one guidance law at a
time, chosen per plane by ``Guidance``; the autopilot logic above (modes, missions) only sets
those laws and reads the flags the step leaves behind.

Time is a whole number of fixed steps of ``dt`` seconds: ``advance_to(t)`` runs exactly the
steps that fit, so a run is reproducible whatever the caller's timing.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from fw_sim.model import guidance
from fw_sim.model.params import STANDARD_GRAVITY, AirframeParams, BatteryParams

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]


class Guidance(IntEnum):
    """The lateral law a plane flies."""

    WINGS_LEVEL = 0
    TRACK = 1
    LOITER = 2


class Fleet:
    """Arrays of plane state; index i is one plane. Units: metres, seconds, radians, percent."""

    def __init__(
        self,
        count: int,
        airframe: AirframeParams | None = None,
        battery: BatteryParams | None = None,
        *,
        dt: float = 0.05,
    ) -> None:
        if count < 1:
            raise ValueError(f"a fleet needs at least one plane, got {count}")
        if dt <= 0:
            raise ValueError(f"dt must be positive, got {dt}")
        self.count = count
        self.airframe = airframe or AirframeParams()
        self.battery_params = battery or BatteryParams()
        self.dt = dt
        self.steps = 0
        af = self.airframe
        n = count
        # Position and attitude.
        self.east = np.zeros(n)
        self.north = np.zeros(n)
        self.alt = np.zeros(n)  # above home, metres
        self.alt_target = np.full(n, af.cruise_altitude)
        self.heading = np.zeros(n)  # clockwise from north
        self.bank = np.zeros(n)  # positive right wing down
        self.yaw_rate = np.zeros(n)
        self.speed = np.zeros(n)  # airspeed = ground speed (no wind)
        self.speed_target = np.full(n, af.cruise_speed)
        self.climb = np.zeros(n)
        # Per-plane tuning, so that a parameter set on one vehicle touches only that vehicle.
        self.max_bank = np.full(n, math.radians(af.max_bank_deg))
        self.l1_period = np.full(n, af.l1_period)
        self.l1_damping = np.full(n, af.l1_damping)
        # Which planes move at all: flying (armed, airborne) and alive (not failed).
        self.flying = np.zeros(n, dtype=np.bool_)
        self.alive = np.ones(n, dtype=np.bool_)
        self.fail_time = np.full(n, np.inf)
        self.battery = np.full(n, 100.0)
        self.drain = np.zeros(n)  # percent per second at the last step
        # Guidance: law, segment A -> B or circle centre B, radius and direction.
        self.law = np.zeros(n, dtype=np.int64)
        self.ae = np.zeros(n)
        self.an = np.zeros(n)
        self.be = np.zeros(n)
        self.bn = np.zeros(n)
        self.radius = np.full(n, 100.0)
        self.direction = np.ones(n)
        # Results of the last step, for the autopilots and for telemetry.
        self.lat_acc = np.zeros(n)
        self.xtrack_error = np.zeros(n)
        self.dist_to_target = np.zeros(n)
        self.passed_target = np.zeros(n, dtype=np.bool_)
        self.loiter_angle = np.zeros(n)  # radians flown around the circle, in its direction
        self.distance_flown = np.zeros(n)

    @property
    def time(self) -> float:
        return self.steps * self.dt

    # --- guidance setters, used by the autopilot logic -------------------------------------

    def set_wings_level(self, i: int) -> None:
        self.law[i] = Guidance.WINGS_LEVEL

    def set_track(self, i: int, a: tuple[float, float], b: tuple[float, float]) -> None:
        self.law[i] = Guidance.TRACK
        self.ae[i], self.an[i] = a
        self.be[i], self.bn[i] = b
        self._refresh_target(i)

    def set_loiter(
        self, i: int, centre: tuple[float, float], radius: float, clockwise: bool
    ) -> None:
        if radius <= 0:
            raise ValueError(f"loiter radius must be positive, got {radius}")
        if self.law[i] != Guidance.LOITER or (self.be[i], self.bn[i]) != centre:
            self.loiter_angle[i] = 0.0
        self.law[i] = Guidance.LOITER
        self.be[i], self.bn[i] = centre
        self.radius[i] = radius
        self.direction[i] = 1.0 if clockwise else -1.0
        self._refresh_target(i)

    def _refresh_target(self, i: int) -> None:
        self.dist_to_target[i] = math.hypot(self.be[i] - self.east[i], self.bn[i] - self.north[i])
        self.passed_target[i] = False

    # --- stepping ---------------------------------------------------------------------------

    def advance_to(self, t: float) -> int:
        """Run every whole step that ends at or before ``t``; returns how many ran."""
        target = math.floor(t / self.dt + 1e-9)
        k = 0
        while self.steps < target:
            self.step()
            k += 1
        return k

    def step(self) -> None:
        dt = self.dt
        self.steps += 1
        now = self.steps * self.dt
        newly_failed = self.alive & (now >= self.fail_time)
        self.alive &= ~newly_failed
        moving = self.flying & self.alive

        ve = self.speed * np.sin(self.heading)
        vn = self.speed * np.cos(self.heading)
        lat_track, xt_track = guidance.track(
            self.east,
            self.north,
            ve,
            vn,
            self.ae,
            self.an,
            self.be,
            self.bn,
            self.l1_period,
            self.l1_damping,
        )
        lat_loiter, xt_loiter = guidance.loiter(
            self.east,
            self.north,
            ve,
            vn,
            self.be,
            self.bn,
            self.radius,
            self.direction,
            self.l1_period,
            self.l1_damping,
        )
        law = self.law
        lat = np.where(
            law == Guidance.TRACK, lat_track, np.where(law == Guidance.LOITER, lat_loiter, 0.0)
        )
        self.lat_acc = np.where(moving, lat, 0.0)
        self.xtrack_error = np.where(
            law == Guidance.TRACK, xt_track, np.where(law == Guidance.LOITER, xt_loiter, 0.0)
        )

        # Coordinated turn: the bank follows the demand within the roll rate and bank limits.
        bank_cmd = np.clip(
            np.arctan(self.lat_acc / STANDARD_GRAVITY), -self.max_bank, self.max_bank
        )
        max_roll = math.radians(self.airframe.roll_rate_deg_s) * dt
        bank = self.bank + np.clip(bank_cmd - self.bank, -max_roll, max_roll)
        bank = np.clip(bank, -self.max_bank, self.max_bank)
        self.bank = np.where(moving, bank, 0.0)

        accel = self.airframe.speed_accel * dt
        speed = self.speed + np.clip(self.speed_target - self.speed, -accel, accel)
        self.speed = np.where(moving, speed, np.where(self.flying, self.speed, 0.0))
        safe_speed = np.maximum(self.speed, 0.1)
        yaw_rate = STANDARD_GRAVITY * np.tan(self.bank) / safe_speed
        self.yaw_rate = np.where(moving, yaw_rate, 0.0)

        mid = self.heading + 0.5 * self.yaw_rate * dt
        step_len = np.where(moving, self.speed * dt, 0.0)
        self.east = self.east + step_len * np.sin(mid)
        self.north = self.north + step_len * np.cos(mid)
        self.heading = np.mod(self.heading + self.yaw_rate * dt, 2.0 * np.pi)
        self.distance_flown += step_len

        climb = np.clip(
            self.alt_target - self.alt,
            -self.airframe.climb_rate * dt,
            self.airframe.climb_rate * dt,
        )
        self.climb = np.where(moving, climb / dt, 0.0)
        self.alt = self.alt + np.where(moving, climb, 0.0)

        # Loiter progress counts only the angle flown in the circle's own direction.
        self.loiter_angle += np.where(
            moving & (law == Guidance.LOITER),
            np.maximum(self.yaw_rate * self.direction, 0.0) * dt,
            0.0,
        )
        de = self.be - self.east
        dn = self.bn - self.north
        self.dist_to_target = np.hypot(de, dn)
        # Past the line through B perpendicular to A -> B (ArduPilot's finish line).
        abe = self.be - self.ae
        abn = self.bn - self.an
        self.passed_target = (law == Guidance.TRACK) & ((-de) * abe + (-dn) * abn >= 0.0)

        bp = self.battery_params
        load = 1.0 / np.cos(self.bank) - 1.0
        drain = np.where(
            moving, bp.idle_rate + bp.speed_rate * self.speed + bp.bank_rate * load, bp.idle_rate
        )
        self.drain = np.where(self.alive, drain, 0.0)
        self.battery = np.maximum(self.battery - self.drain * dt, 0.0)
        self.alive &= self.battery > 0.0

    # --- read-outs ----------------------------------------------------------------------------

    def velocity(self, i: int) -> tuple[float, float]:
        h = float(self.heading[i])
        v = float(self.speed[i])
        return v * math.sin(h), v * math.cos(h)

    def turn_rate_limit(self) -> FloatArray:
        """The largest turn rate each plane may fly at its current speed, rad/s."""
        result: FloatArray = STANDARD_GRAVITY * np.tan(self.max_bank) / np.maximum(self.speed, 0.1)
        return result
