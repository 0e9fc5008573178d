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
from dataclasses import dataclass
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


_WINGS_LEVEL = int(Guidance.WINGS_LEVEL)
_TRACK = int(Guidance.TRACK)
_LOITER = int(Guidance.LOITER)


@dataclass(frozen=True, slots=True, eq=False)
class _LawMasks:
    """Which planes fly which law, for one content of ``Fleet.law``."""

    track: BoolArray
    loiter: BoolArray
    any_track: bool
    any_loiter: bool
    all_track: bool
    all_loiter: bool

    @classmethod
    def of(cls, law: IntArray) -> _LawMasks:
        track = law == _TRACK
        loiter = law == _LOITER
        return cls(
            track,
            loiter,
            bool(track.any()),
            bool(loiter.any()),
            bool(track.all()),
            bool(loiter.all()),
        )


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
        self._next_fail = -math.inf  # recomputed at the first step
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
        # Caches of what only changes on a new command or parameter, keyed by the content of
        # the arrays they derive from (see _law_masks and _l1_gains).
        self._law_key = b""
        self._laws = _LawMasks.of(self.law)
        self._gains_key = b""
        self._gains = guidance.l1_gains(self.l1_period, self.l1_damping)

    @property
    def time(self) -> float:
        return self.steps * self.dt

    # --- guidance setters, used by the autopilot logic -------------------------------------

    # The setters run at every new target of every plane: they store and compare plain ints
    # and Python floats, which numpy handles several times faster than IntEnum members or its
    # own scalars (``law[i] != Guidance.LOITER`` alone costs microseconds).

    def set_wings_level(self, i: int) -> None:
        self.law[i] = _WINGS_LEVEL

    def set_track(self, i: int, a: tuple[float, float], b: tuple[float, float]) -> None:
        self.law[i] = _TRACK
        self.ae[i], self.an[i] = a
        self.be[i], self.bn[i] = b
        self._refresh_target(i)

    def set_loiter(
        self, i: int, centre: tuple[float, float], radius: float, clockwise: bool
    ) -> None:
        if radius <= 0:
            raise ValueError(f"loiter radius must be positive, got {radius}")
        if self.law.item(i) != _LOITER or (self.be.item(i), self.bn.item(i)) != centre:
            self.loiter_angle[i] = 0.0
        self.law[i] = _LOITER
        self.be[i], self.bn[i] = centre
        self.radius[i] = radius
        self.direction[i] = 1.0 if clockwise else -1.0
        self._refresh_target(i)

    def set_fail_time(self, i: int, t: float) -> None:
        """Plane i dies at simulated time ``t`` (inf: never)."""
        self.fail_time[i] = t
        self._next_fail = -math.inf

    def _refresh_target(self, i: int) -> None:
        self.dist_to_target[i] = math.hypot(
            self.be.item(i) - self.east.item(i), self.bn.item(i) - self.north.item(i)
        )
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
        if self._any_fail_due(now):
            self.alive &= now < self.fail_time
        moving = self.flying & self.alive
        all_moving = bool(moving.all())
        laws = self._law_masks()

        heading = self.heading
        speed = self.speed
        sin_h = np.sin(heading)
        cos_h = np.cos(heading)
        ve = speed * sin_h
        vn = speed * cos_h
        lat, xtrack = self._lateral_demand(laws, ve, vn)
        if not all_moving:
            lat = np.where(moving, lat, 0.0)
        self.lat_acc = lat
        self.xtrack_error = xtrack

        # Coordinated turn: the bank follows the demand within the roll rate and bank limits.
        # (ndarray.clip is np.clip without its wrapper's overhead; not minimum(maximum()),
        # which can differ from it in the sign of a zero.)
        max_bank = self.max_bank
        min_bank = -max_bank
        bank_cmd = np.arctan(lat * (1.0 / STANDARD_GRAVITY)).clip(min_bank, max_bank)
        max_roll = math.radians(self.airframe.roll_rate_deg_s) * dt
        bank = (self.bank + (bank_cmd - self.bank).clip(-max_roll, max_roll)).clip(
            min_bank, max_bank
        )
        accel = self.airframe.speed_accel * dt
        new_speed = speed + (self.speed_target - speed).clip(-accel, accel)
        if not all_moving:
            bank = np.where(moving, bank, 0.0)
            new_speed = np.where(moving, new_speed, np.where(self.flying, speed, 0.0))
        self.bank = bank
        self.speed = new_speed
        tan_bank = np.tan(bank)
        yaw_rate = STANDARD_GRAVITY * tan_bank / np.maximum(new_speed, 0.1)
        if not all_moving:
            yaw_rate = np.where(moving, yaw_rate, 0.0)
        self.yaw_rate = yaw_rate

        mid = heading + (0.5 * dt) * yaw_rate
        step_len = new_speed * dt
        if not all_moving:
            step_len = np.where(moving, step_len, 0.0)
        self.east = self.east + step_len * np.sin(mid)
        self.north = self.north + step_len * np.cos(mid)
        self.heading = np.mod(heading + yaw_rate * dt, 2.0 * np.pi)
        self.distance_flown += step_len

        climb_max = self.airframe.climb_rate * dt
        climb = (self.alt_target - self.alt).clip(-climb_max, climb_max)
        if not all_moving:
            climb = np.where(moving, climb, 0.0)
        self.climb = climb * (1.0 / dt)
        self.alt = self.alt + climb

        # Loiter progress counts only the angle flown in the circle's own direction.
        if laws.any_loiter:
            turned = np.maximum(yaw_rate * self.direction, 0.0) * dt
            if not (all_moving and laws.all_loiter):
                turned = np.where(laws.loiter & moving, turned, 0.0)
            self.loiter_angle += turned
        de = self.be - self.east
        dn = self.bn - self.north
        self.dist_to_target = np.hypot(de, dn)
        # Past the line through B perpendicular to A -> B (ArduPilot's finish line).
        if laws.any_track:
            self.passed_target = laws.track & (
                (-de) * (self.be - self.ae) + (-dn) * (self.bn - self.an) >= 0.0
            )
        else:
            self.passed_target = np.zeros(self.count, dtype=np.bool_)

        bp = self.battery_params
        # 1/cos(bank) - 1 from tan(bank): sqrt(1 + tan^2) - 1, without another trig call.
        load = np.sqrt(1.0 + tan_bank * tan_bank) - 1.0
        drain = bp.idle_rate + bp.speed_rate * new_speed + bp.bank_rate * load
        if not all_moving:
            drain = np.where(moving, drain, np.where(self.alive, bp.idle_rate, 0.0))
        self.drain = drain
        self.battery = np.maximum(self.battery - drain * dt, 0.0)
        if (self.battery <= 0.0).any():
            self.alive &= self.battery > 0.0

    def _lateral_demand(
        self, laws: _LawMasks, ve: FloatArray, vn: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Lateral acceleration demand and cross-track error of every plane, by its law."""
        # Evaluate a law only when some plane flies it: most runs use one law throughout (the
        # swarm engine's planes all loiter), and then its result is taken as it is.
        lat: FloatArray | None = None
        xtrack: FloatArray | None = None
        if laws.any_track:
            lat_t, xt_t = guidance.track_with(
                self._l1_gains(),
                self.east,
                self.north,
                ve,
                vn,
                self.ae,
                self.an,
                self.be,
                self.bn,
            )
            if laws.all_track:
                return lat_t, xt_t
            lat = np.where(laws.track, lat_t, 0.0)
            xtrack = np.where(laws.track, xt_t, 0.0)
        if laws.any_loiter:
            lat_l, xt_l = guidance.loiter_with(
                self._l1_gains(),
                self.east,
                self.north,
                ve,
                vn,
                self.be,
                self.bn,
                self.radius,
                self.direction,
            )
            if laws.all_loiter:
                return lat_l, xt_l
            lat = np.where(laws.loiter, lat_l, 0.0 if lat is None else lat)
            xtrack = np.where(laws.loiter, xt_l, 0.0 if xtrack is None else xtrack)
        if lat is None or xtrack is None:
            return np.zeros(self.count), np.zeros(self.count)
        return lat, xtrack

    def _law_masks(self) -> _LawMasks:
        # The laws change only on a new command, not at every step: the masks are rebuilt only
        # when the array's content does (compared as bytes, which costs far less than a mask).
        key = self.law.tobytes()
        if key != self._law_key:
            self._law_key = key
            self._laws = _LawMasks.of(self.law)
        return self._laws

    def _l1_gains(self) -> guidance.L1Gains:
        # Parameter changes write the tuning arrays in place, so their content is the key.
        key = self.l1_period.tobytes() + self.l1_damping.tobytes()
        if key != self._gains_key:
            self._gains_key = key
            self._gains = guidance.l1_gains(self.l1_period, self.l1_damping)
        return self._gains

    def _any_fail_due(self, now: float) -> bool:
        # The earliest pending failure is cached so the common case costs one comparison.
        if now < self._next_fail:
            return False
        pending = self.fail_time[self.alive & (self.fail_time > now)]
        self._next_fail = float(pending.min()) if pending.size else math.inf
        return True

    # --- read-outs ----------------------------------------------------------------------------

    def velocity(self, i: int) -> tuple[float, float]:
        h = float(self.heading[i])
        v = float(self.speed[i])
        return v * math.sin(h), v * math.cos(h)

    def turn_rate_limit(self) -> FloatArray:
        """The largest turn rate each plane may fly at its current speed, rad/s."""
        result: FloatArray = STANDARD_GRAVITY * np.tan(self.max_bank) / np.maximum(self.speed, 0.1)
        return result
