"""The scenario's plane (the paper's x, y in metres) on the globe, as ArduPilot places it.

The paper's x and y axes are the local NED north and east axes unchanged, with x = y = 0 at
the scenario's geodetic origin (``geometry.origin_lat_deg/lon_deg/alt_m``). Conversions use
ArduPilot's flat-earth approximation (``Location::offset`` / ``get_distance_NE``: 1e-7 degree
of latitude = 0.011131884502145034 m, longitude scaled by cos(latitude)), so a position sent
to an ArduPilot SITL lands where that SITL puts it, to well below a millimetre over the few
kilometres of a scenario.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: metres per 1e-7 degree of latitude (ArduPilot LOCATION_SCALING_FACTOR).
LOCATION_SCALING_FACTOR = 0.011131884502145034
_DEG_E7 = 1e7


@dataclass(frozen=True)
class Origin:
    """A geodetic origin: latitude and longitude in degrees, ground altitude AMSL in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    @classmethod
    def of(cls, scenario) -> "Origin":
        """The origin of a scenario (``geometry.origin_*``)."""
        g = scenario.geometry
        return cls(g.origin_lat_deg, g.origin_lon_deg, g.origin_alt_m)

    def _lon_scale(self, lat_deg: float) -> float:
        return max(math.cos(math.radians(lat_deg)), 0.01)

    def to_global(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(lat, lon) in degrees of the point ``north_m``, ``east_m`` from the origin."""
        dlat = north_m / LOCATION_SCALING_FACTOR / _DEG_E7
        lat = self.lat_deg + dlat
        dlon = east_m / (LOCATION_SCALING_FACTOR * self._lon_scale((self.lat_deg + lat) / 2)) / _DEG_E7
        return lat, self.lon_deg + dlon

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north, east) in metres of (lat, lon) from the origin (inverse of :meth:`to_global`)."""
        north = (lat_deg - self.lat_deg) * _DEG_E7 * LOCATION_SCALING_FACTOR
        scale = self._lon_scale((self.lat_deg + lat_deg) / 2)
        east = (lon_deg - self.lon_deg) * _DEG_E7 * LOCATION_SCALING_FACTOR * scale
        return north, east

    def to_global_e7(self, north_m: float, east_m: float) -> tuple[int, int]:
        """Like :meth:`to_global`, as MAVLink's int32 degrees * 1e7 (rounded)."""
        lat, lon = self.to_global(north_m, east_m)
        return int(round(lat * _DEG_E7)), int(round(lon * _DEG_E7))

    def to_local_e7(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        """Like :meth:`to_local`, from MAVLink's int32 degrees * 1e7."""
        return self.to_local(lat_e7 / _DEG_E7, lon_e7 / _DEG_E7)
