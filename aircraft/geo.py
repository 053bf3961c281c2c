"""Home position and the local tangent-plane (NED metres) <-> geodetic conversions around it."""
from __future__ import annotations

import math
from dataclasses import dataclass

# WGS-84 ellipsoid.
_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)


@dataclass(frozen=True)
class Home:
    """Where a vehicle starts: geodetic latitude/longitude (deg) and ground altitude AMSL (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def earth_radii(lat_rad: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature (m) at a latitude."""
    s = math.sin(lat_rad)
    w = math.sqrt(1.0 - _E2 * s * s)
    return _A * (1.0 - _E2) / (w ** 3), _A / w


def ned_from_geodetic(home: Home, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """North, east, down metres of a geodetic point from home (flat-earth at home; fine for km-scale fences)."""
    rm, rn = earth_radii(math.radians(home.lat_deg))
    north = math.radians(lat_deg - home.lat_deg) * rm
    east = math.radians(lon_deg - home.lon_deg) * rn * math.cos(math.radians(home.lat_deg))
    return north, east, home.alt_m - alt_m


def geodetic_from_ned(home: Home, north: float, east: float, down: float) -> tuple[float, float, float]:
    """Latitude, longitude (deg) and altitude AMSL (m) of a point given in NED metres from home."""
    rm, rn = earth_radii(math.radians(home.lat_deg))
    lat = home.lat_deg + math.degrees(north / rm)
    lon = home.lon_deg + math.degrees(east / (rn * math.cos(math.radians(home.lat_deg))))
    return lat, lon, home.alt_m - down
