"""The one internal frame: local NED metres about a geodetic origin, and its conversions.

A flat-earth (equirectangular) tangent plane about the origin on the WGS-84 ellipsoid: over a 10 km area
the error against a full ENU conversion is below 1 cm in the horizontal (the curvature term grows with
distance squared over the earth radius), which is well inside GPS noise.
"""

from __future__ import annotations

import math
from typing import Any

_A = 6378137.0  # WGS-84 semi-major axis [m]
_E2 = 6.69437999014e-3  # first eccentricity squared


def _radii_m(lat_deg: float) -> tuple[float, float]:
    """Meridional and prime-vertical radii of curvature at ``lat_deg`` [m]."""
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - _E2 * s * s)
    return _A * (1.0 - _E2) / (w**3), _A / w


def ned_from_geodetic(
    lat_deg: Any, lon_deg: Any, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[Any, Any]:
    """(north_m, east_m) of geodetic points about the origin; works on floats and numpy arrays."""
    rm, rn = _radii_m(origin_lat_deg)
    north = (lat_deg - origin_lat_deg) * math.pi / 180.0 * rm
    east = (lon_deg - origin_lon_deg) * math.pi / 180.0 * rn * math.cos(math.radians(origin_lat_deg))
    return north, east


def geodetic_from_ned(
    north_m: Any, east_m: Any, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[Any, Any]:
    """(lat_deg, lon_deg) of local NED points about the origin; inverse of :func:`ned_from_geodetic`."""
    rm, rn = _radii_m(origin_lat_deg)
    lat = origin_lat_deg + north_m / rm * 180.0 / math.pi
    lon = origin_lon_deg + east_m / (rn * math.cos(math.radians(origin_lat_deg))) * 180.0 / math.pi
    return lat, lon
