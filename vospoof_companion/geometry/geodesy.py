"""WGS84 geodetic coordinates to a local east-north plane in metres, and back.

The local plane is the exact east-north-up frame tangent to the ellipsoid at an origin (via ECEF), with
the up component dropped: over a 5 km window it agrees with the ellipsoid surface to well under 1 cm,
whereas a flat-earth (equirectangular) shortcut is off by metres. It is vectorised because the detector
converts a whole window of fixes at a time.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

FloatArray = NDArray[np.float64]


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0) -> FloatArray:
    """Return ECEF (x, y, z) in metres, shape (..., 3)."""
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    alt = np.asarray(alt_m, dtype=np.float64)
    sin_lat = np.sin(lat)
    cos_lat = np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    x = (n + alt) * cos_lat * np.cos(lon)
    y = (n + alt) * cos_lat * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt) * sin_lat
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse of `geodetic_to_ecef` (Bowring's method with two refinements: sub-millimetre)."""
    p_xyz = np.asarray(xyz, dtype=np.float64)
    x, y, z = p_xyz[..., 0], p_xyz[..., 1], p_xyz[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(3):
        sin_lat = np.sin(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
        alt = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    alt = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), alt


def _enu_rotation(lat_deg: float, lon_deg: float) -> FloatArray:
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    return np.array(
        [
            [-so, co, 0.0],
            [-sl * co, -sl * so, cl],
            [cl * co, cl * so, sl],
        ]
    )


class LocalTangentPlane:
    """East-north(-up) plane tangent to WGS84 at an origin; x = east, y = north, metres."""

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float = 0.0) -> None:
        self.lat0_deg = float(lat0_deg)
        self.lon0_deg = float(lon0_deg)
        self.alt0_m = float(alt0_m)
        self._origin = geodetic_to_ecef(lat0_deg, lon0_deg, alt0_m)
        self._rot = _enu_rotation(lat0_deg, lon0_deg)

    def to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0) -> FloatArray:
        """Return (..., 3) east, north, up in metres."""
        d = geodetic_to_ecef(lat_deg, lon_deg, alt_m) - self._origin
        return d @ self._rot.T

    def to_en(self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0) -> FloatArray:
        """Return (..., 2) east, north in metres: the plane the detector compares trajectories in."""
        return self.to_enu(lat_deg, lon_deg, alt_m)[..., :2]

    def to_geodetic(
        self, east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Inverse: local ENU metres to latitude, longitude (degrees) and ellipsoidal altitude."""
        enu = np.stack(
            np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (east_m, north_m, up_m))), axis=-1
        )
        return ecef_to_geodetic(enu @ self._rot + self._origin)
