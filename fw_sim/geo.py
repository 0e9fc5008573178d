"""Local east/north metres <-> WGS84 latitude/longitude, used only at the MAVLink boundary.

The projection is ArduPilot's own flat-earth approximation (``Location::get_distance_NE`` and
``offset``: 0.011131884502145034 m per 1e-7 degree of latitude, longitude scaled by the cosine of
the latitude), so positions reported by fw_sim and positions a real ArduPlane computes agree to
the centimetre over a map of a few kilometres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Metres per 1e-7 degree, as in ArduPilot's AP_Math/location.h (LOCATION_SCALING_FACTOR).
LOCATION_SCALING_FACTOR = 0.011131884502145034
LOCATION_SCALING_FACTOR_INV = 1.0 / LOCATION_SCALING_FACTOR


@dataclass(frozen=True, slots=True)
class GeoFrame:
    """A local frame: east/north metres from an origin given in degrees (the map's SW corner)."""

    origin_lat: float
    origin_lon: float
    origin_alt: float = 0.0  # metres above mean sea level of the local frame's zero

    def __post_init__(self) -> None:
        if not -90.0 < self.origin_lat < 90.0:
            raise ValueError(f"origin latitude {self.origin_lat} is outside (-90, 90)")
        if not -180.0 <= self.origin_lon <= 180.0:
            raise ValueError(f"origin longitude {self.origin_lon} is outside [-180, 180]")

    @property
    def _lon_scale(self) -> float:
        return max(math.cos(math.radians(self.origin_lat)), 0.01)

    def to_global_e7(self, east: float, north: float) -> tuple[int, int]:
        """Local metres to (lat, lon) in degE7, as MAVLink's int32 fields carry them."""
        lat_e7 = round(self.origin_lat * 1e7 + north * LOCATION_SCALING_FACTOR_INV)
        lon_e7 = round(self.origin_lon * 1e7 + east * LOCATION_SCALING_FACTOR_INV / self._lon_scale)
        return lat_e7, lon_e7

    def to_local_e7(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        """(lat, lon) in degE7 to local (east, north) metres."""
        north = (lat_e7 - self.origin_lat * 1e7) * LOCATION_SCALING_FACTOR
        east = (lon_e7 - self.origin_lon * 1e7) * LOCATION_SCALING_FACTOR * self._lon_scale
        return east, north

    def to_global(self, east: float, north: float) -> tuple[float, float]:
        lat_e7, lon_e7 = self.to_global_e7(east, north)
        return lat_e7 * 1e-7, lon_e7 * 1e-7

    def to_local(self, lat: float, lon: float) -> tuple[float, float]:
        return self.to_local_e7(round(lat * 1e7), round(lon * 1e7))
