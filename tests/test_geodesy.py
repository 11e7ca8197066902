"""The local plane against an independent, scalar ECEF -> ENU computation and against the ellipsoid."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from vospoof_companion.geometry.geodesy import WGS84_A, WGS84_E2, LocalTangentPlane

ORIGINS = [(-35.363262, 149.165237), (0.0, 0.0), (51.5, -0.12), (69.6, 18.9), (-89.0, 45.0)]


def reference_enu(lat0, lon0, lat, lon, alt=0.0):
    """Textbook ECEF -> ENU, written out scalar by scalar (no code shared with the package)."""

    def ecef(la, lo, h):
        la, lo = math.radians(la), math.radians(lo)
        n = WGS84_A / math.sqrt(1 - WGS84_E2 * math.sin(la) ** 2)
        return (
            (n + h) * math.cos(la) * math.cos(lo),
            (n + h) * math.cos(la) * math.sin(lo),
            (n * (1 - WGS84_E2) + h) * math.sin(la),
        )

    x0, y0, z0 = ecef(lat0, lon0, 0.0)
    x, y, z = ecef(lat, lon, alt)
    dx, dy, dz = x - x0, y - y0, z - z0
    la, lo = math.radians(lat0), math.radians(lon0)
    e = -math.sin(lo) * dx + math.cos(lo) * dy
    n = -math.sin(la) * math.cos(lo) * dx - math.sin(la) * math.sin(lo) * dy + math.cos(la) * dz
    return e, n


@pytest.mark.parametrize("lat0,lon0", ORIGINS)
def test_plane_matches_exact_ecef_enu_within_1cm_over_5km(lat0, lon0):
    plane = LocalTangentPlane(lat0, lon0)
    rng = np.random.default_rng(3)
    # points up to 5 km away in every direction
    bearings = rng.uniform(0, 2 * math.pi, 200)
    dists = rng.uniform(0, 5000, 200)
    m_per_deg_lat = 111_000.0
    lat = lat0 + dists * np.cos(bearings) / m_per_deg_lat
    lon = lon0 + dists * np.sin(bearings) / (m_per_deg_lat * max(math.cos(math.radians(lat0)), 0.02))
    got = plane.to_en(lat, lon)
    for j in range(len(lat)):
        e, n = reference_enu(lat0, lon0, lat[j], lon[j])
        assert abs(got[j, 0] - e) < 0.01 and abs(got[j, 1] - n) < 0.01


def test_meridian_arc_5km_north_is_within_1cm_of_the_ellipsoid():
    """Northing along a meridian is the meridian arc length (to 1 cm over 5 km), computed here by
    integrating the meridional radius of curvature: an independent check of the ellipsoid."""
    lat0 = -35.0

    def m_radius(phi):
        return WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * math.sin(phi) ** 2) ** 1.5

    dlat = 5000.0 / 110_950.0
    arc, _ = quad(m_radius, math.radians(lat0), math.radians(lat0 + dlat))
    en = LocalTangentPlane(lat0, 10.0).to_en(lat0 + dlat, 10.0)
    assert abs(en[0]) < 1e-6
    assert abs(en[1] - arc) < 0.01


@pytest.mark.parametrize("lat0,lon0", ORIGINS)
def test_round_trip_is_sub_millimetre(lat0, lon0):
    plane = LocalTangentPlane(lat0, lon0, 500.0)
    e = np.array([0.0, 1234.5, -4999.0, 3000.0])
    n = np.array([0.0, -2500.0, 4000.0, 3500.0])
    u = np.array([0.0, 10.0, -3.0, 120.0])
    lat, lon, alt = plane.to_geodetic(e, n, u)
    back = plane.to_enu(lat, lon, alt)
    assert np.allclose(back, np.stack([e, n, u], axis=-1), atol=1e-3)
