"""Parameters of the kinematic plane model and of its battery.

Every number is a field with its unit; nothing below is read from the environment. Defaults come
from ``shared/spec/algorithms.md`` (bank limit) and ArduPlane's defaults (L1 period and damping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

STANDARD_GRAVITY = 9.80665  # m/s^2


@dataclass(frozen=True, slots=True)
class AirframeParams:
    """A point-mass fixed wing in coordinated, bank-limited flight at constant airspeed."""

    cruise_speed: float = 20.0
    """Airspeed the plane holds unless a DO_CHANGE_SPEED says otherwise, m/s."""
    min_speed: float = 10.0
    """Lowest airspeed a speed change may ask for, m/s."""
    max_speed: float = 50.0
    """Highest airspeed a speed change may ask for, m/s."""
    speed_accel: float = 2.0
    """How fast the airspeed follows a change, m/s^2."""
    max_bank_deg: float = 60.0
    """Bank limit (ArduPlane ROLL_LIMIT_DEG), degrees. Turn rate is g tan(bank) / v."""
    roll_rate_deg_s: float = 90.0
    """Fastest change of bank angle, degrees per second."""
    l1_period: float = 17.0
    """L1 controller period (ArduPlane NAVL1_PERIOD), seconds."""
    l1_damping: float = 0.75
    """L1 controller damping ratio (ArduPlane NAVL1_DAMPING)."""
    climb_rate: float = 5.0
    """Vertical speed toward a commanded altitude, m/s (altitude is otherwise held)."""
    cruise_altitude: float = 100.0
    """Altitude above home that the plane climbs to once armed, metres."""

    def __post_init__(self) -> None:
        if not 0.0 < self.max_bank_deg < 89.0:
            raise ValueError(f"max_bank_deg must be in (0, 89), got {self.max_bank_deg}")
        if not 0.0 < self.min_speed <= self.cruise_speed <= self.max_speed:
            raise ValueError(
                "speeds must satisfy 0 < min_speed <= cruise_speed <= max_speed, got "
                f"{self.min_speed}, {self.cruise_speed}, {self.max_speed}"
            )
        if self.l1_period <= 0 or self.l1_damping <= 0:
            raise ValueError("l1_period and l1_damping must be positive")

    @property
    def min_turn_radius(self) -> float:
        """Tightest circle at cruise speed and the bank limit, metres."""
        return self.cruise_speed**2 / (STANDARD_GRAVITY * math.tan(math.radians(self.max_bank_deg)))


@dataclass(frozen=True, slots=True)
class BatteryParams:
    """Battery charge in percent, drained by time, airspeed and bank (load factor).

    drain (%/s) = idle_rate + speed_rate * v + bank_rate * (1 / cos(bank) - 1), while flying;
    idle_rate alone on the ground. The defaults empty a full battery in about 1 h 45 min at
    20 m/s in level flight, and in about 1 h at 40 m/s.
    """

    capacity_mah: float = 5000.0
    """Nominal capacity (ArduPilot BATT_CAPACITY), mAh; sets the reported current draw."""
    idle_rate: float = 0.004
    """Drain with the motor idle, percent per second."""
    speed_rate: float = 0.0006
    """Extra drain per m/s of airspeed in flight, percent per second per (m/s)."""
    bank_rate: float = 0.01
    """Extra drain per unit of excess load factor (1/cos(bank) - 1), percent per second."""
    voltage_full: float = 12.6
    """Pack voltage at 100 %, volts (3S LiPo)."""
    voltage_empty: float = 10.5
    """Pack voltage at 0 %, volts."""

    def __post_init__(self) -> None:
        if min(self.idle_rate, self.speed_rate, self.bank_rate) < 0:
            raise ValueError("battery drain rates must be >= 0")
        if self.capacity_mah <= 0:
            raise ValueError("capacity_mah must be positive")
