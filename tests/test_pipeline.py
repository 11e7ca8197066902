"""The pipeline on its own: keyframes wait for the GPS fix after them (or, if configured, carry the
track forward), GPS loss is debounced, and everything is measured in data time."""

import math

import pytest
from vospoof_companion.pipeline.telemetry import GpsSample, Series, extrapolate_gps, interpolate_gps

T0 = 1.8e9


def track(n=10, dt=0.2, v_north_m_s=10.0):
    s: Series[GpsSample] = Series(60.0)
    for i in range(n):
        s.add(GpsSample(T0 + i * dt, -35.0 + v_north_m_s * i * dt / 111_000.0, 149.0, 500.0, 3))
    return s


def test_interpolation_needs_a_fix_on_each_side():
    s = track()
    assert interpolate_gps(s, T0 + 0.5, 1.5).lat_deg == pytest.approx(-35.0 + 5.0 / 111_000.0)
    assert interpolate_gps(s, T0 + 5.0, 1.5) is None  # after the last fix: not extrapolated


def test_extrapolation_follows_the_fitted_line():
    s = track()
    g = extrapolate_gps(s, T0 + 1.8 + 0.25, 1.5)
    assert g is not None and g.lat_deg == pytest.approx(-35.0 + 20.5 / 111_000.0, abs=1e-9)
    assert extrapolate_gps(s, T0 + 10.0, 1.5) is None


def test_late_samples_are_inserted_in_order():
    s = track(3)
    s.add(GpsSample(T0 + 0.1, -35.0, 149.0, 500.0, 3))
    assert [round(x.time_s - T0, 1) for x in s._items] == [0.0, 0.1, 0.2, 0.4]
    assert math.isfinite(interpolate_gps(s, T0 + 0.15, 1.5).lat_deg)


def test_gps_loss_is_debounced_and_reported_once():
    from vospoof_companion.camera.intrinsics import Intrinsics
    from vospoof_companion.pipeline.pipeline import Pipeline

    p = Pipeline(Intrinsics.nominal())
    events = []
    t = T0
    for i in range(20):  # a receiver flickering between 2D and 3D: not a loss
        t += 0.2
        events += p.gps(GpsSample(t, -35.0, 149.0, 500.0, 3 if i % 2 else 2)).events
    assert events == []
    for _ in range(20):  # 4 s of 2D only: lost, once
        t += 0.2
        events += p.gps(GpsSample(t, -35.0, 149.0, 500.0, 2)).events
    assert [e.type for e in events] == ["gps_lost"]
    events += p.gps(GpsSample(t + 0.2, -35.0, 149.0, 500.0, 3)).events
    assert [e.type for e in events] == ["gps_lost", "gps_recovered"]
