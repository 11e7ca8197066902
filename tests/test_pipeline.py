"""The pipeline on its own: keyframes wait for the GPS fix after them (or, if configured, carry the
track forward), strapdown frames wait for their attitude, GPS loss is debounced, and everything is
measured in data time."""

import dataclasses
import math

import numpy as np
import pytest
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.config.build import shipped_settings
from vospoof_companion.detection.types import VoStep
from vospoof_companion.pipeline.pipeline import Pipeline, PipelineOutput
from vospoof_companion.pipeline.telemetry import (
    AltitudeSample,
    ArmedSample,
    AttitudeSample,
    GpsSample,
    Series,
    extrapolate_gps,
    interpolate_gps,
)
from vospoof_companion.vo.odometry import KeyframeStep

T0 = 1.8e9


def track(n=10, dt=0.2, v_north_m_s=10.0):
    s: Series[GpsSample] = Series(60.0)
    for i in range(n):
        s.add(GpsSample(T0 + i * dt, -35.0 + v_north_m_s * i * dt / 111_000.0, 149.0, 500.0, 3))
    return s


def test_interpolation_needs_a_fix_on_each_side():
    g = interpolate_gps(track(), T0 + 0.5, 1.5)
    assert g is not None and g.lat_deg == pytest.approx(-35.0 + 5.0 / 111_000.0)
    s = track()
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
    g = interpolate_gps(s, T0 + 0.15, 1.5)
    assert g is not None and math.isfinite(g.lat_deg)


def test_gps_loss_is_debounced_and_reported_once():
    s = shipped_settings()
    p = Pipeline(Intrinsics.nominal(), s.detector, s.vo, s.pipeline)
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


# -- keyframes waiting for GPS, strapdown frames waiting for attitude ---------------------------------

TEXTURE = np.random.default_rng(0).integers(0, 255, (480, 640), dtype=np.uint8)


def pipeline(**params):
    """A pipeline whose first frame is a keyframe at once (VO takes the first textured frame)."""
    s = shipped_settings()
    return Pipeline(Intrinsics.nominal(), s.detector, s.vo, dataclasses.replace(s.pipeline, **params))


def fix(t, lat=-35.0):
    return GpsSample(t, lat, 149.0, 500.0, 3)


def test_a_keyframe_waits_for_the_gps_fix_after_it_and_gets_the_interpolated_position():
    p = pipeline(gps_latency_s=0.1)
    p.gps(fix(T0, -35.0))
    assert p.frame(Frame(0, T0 + 0.3, TEXTURE)).keyframes == []  # no fix after it yet
    # a fix stamped T0 + 0.35 is after the frame but, 0.1 s late, describes T0 + 0.25: still waiting
    assert p.gps(fix(T0 + 0.35, -35.0 + 0.35e-4)).keyframes == []
    out = p.gps(fix(T0 + 0.6, -35.0 + 0.6e-4))  # describes T0 + 0.5: now the keyframe is bracketed
    assert [k.time_s for k in out.keyframes] == [T0 + 0.3]
    gps = out.keyframes[0].gps
    # interpolated at the stamp T0 + 0.4 between the fixes either side, not the newest fix
    assert gps is not None and gps.lat_deg == pytest.approx(-35.0 + 0.4e-4, abs=1e-9)


def test_a_keyframe_waits_at_most_gps_wait_s_of_data_time_then_goes_on_without_a_fix():
    p = pipeline(gps_wait_s=1.0, gps_lost_after_s=10.0)
    p.gps(fix(T0))
    assert p.frame(Frame(0, T0 + 0.3, TEXTURE)).keyframes == []
    # the wall clock plays no part: only newer data (here altitude) moves time on
    assert p.altitude(AltitudeSample(T0 + 1.25, 60.0)).keyframes == []
    out = p.altitude(AltitudeSample(T0 + 1.35, 60.0))  # 1.05 s after the keyframe
    assert len(out.keyframes) == 1 and out.keyframes[0].gps is None


def test_waiting_is_measured_in_arrival_time_when_it_is_given():
    p = pipeline(gps_wait_s=1.0, gps_lost_after_s=10.0)
    p.gps(fix(T0))
    p.frame(Frame(0, T0 + 0.3, TEXTURE))
    # an old fix (stamped before the keyframe) that arrives 2 s later: the keyframe has waited long enough
    out = p.gps(fix(T0 + 0.2), arrival_s=T0 + 2.3)
    assert len(out.keyframes) == 1 and out.keyframes[0].gps is None


def test_with_extrapolation_a_keyframe_just_after_the_last_fix_does_not_wait():
    p = pipeline(gps_latency_s=0.0, gps_extrapolate_s=0.5)
    for i in range(6):
        p.gps(fix(T0 + 0.2 * i, -35.0 + 1e-4 * i))  # 1e-4 deg every 0.2 s
    out = p.frame(Frame(0, T0 + 1.2, TEXTURE))  # 0.2 s after the newest fix
    assert len(out.keyframes) == 1
    gps = out.keyframes[0].gps
    assert gps is not None and gps.lat_deg == pytest.approx(-35.0 + 6e-4, abs=1e-9)
    assert pipeline(gps_latency_s=0.0).frame(Frame(0, T0 + 1.2, TEXTURE)).keyframes == []


def attitude(t):
    return AttitudeSample(t, 0.0, 0.0, 90.0)


def test_a_keyframe_waits_for_the_attitude_after_it_as_for_the_fix():
    # ATTITUDE at 4 Hz (MAVProxy's rate on the channel): the fix after the keyframe comes before the
    # attitude after it; drained then, the keyframe had no yaw and its step no course (live only: a
    # replay has every sample and always had one)
    p = pipeline(gps_latency_s=0.0)
    p.attitude(attitude(T0))
    p.gps(fix(T0))
    assert p.frame(Frame(0, T0 + 0.3, TEXTURE)).keyframes == []
    assert p.gps(fix(T0 + 0.4, -35.0 + 0.4e-4)).keyframes == []  # covered by the fix, not the attitude
    out = p.attitude(attitude(T0 + 0.5))
    assert [k.time_s for k in out.keyframes] == [T0 + 0.3] and out.keyframes[0].yaw_deg == 90.0


def test_a_strapdown_frame_waits_for_its_attitude():
    p = pipeline(stabilized=False)
    p.attitude(attitude(T0))
    assert p.frame(Frame(0, T0 + 0.3, TEXTURE)).tracks == []  # no attitude after it yet: not tracked
    out = p.attitude(attitude(T0 + 0.4))
    assert [(r.time_s, r.problem) for r in out.tracks] == [(T0 + 0.3, "")]  # roll and pitch interpolated
    assert out.keyframes == []  # and the keyframe it made waits for its GPS fix


def test_a_strapdown_frame_waits_at_most_attitude_wait_s_then_is_tracked_without():
    p = pipeline(stabilized=False, attitude_wait_s=0.5)
    p.attitude(attitude(T0))
    p.frame(Frame(0, T0 + 0.3, TEXTURE))
    assert p.gps(fix(T0 + 0.75)).tracks == []
    out = p.gps(fix(T0 + 0.85))
    assert [r.problem for r in out.tracks] == ["no_attitude"]  # reported, not guessed


def test_a_stabilized_frame_does_not_wait_for_attitude():
    assert len(pipeline().frame(Frame(0, T0, TEXTURE)).tracks) == 1


def _yaw_steps(armed: bool | None, translation: complex) -> list:
    """Keyframes 1 s apart on which ATTITUDE yaw steps 20 degrees twice (the attitude estimator settling
    after a boot) while the camera sees no turn; `armed` None: no HEARTBEAT seen."""
    s = shipped_settings()
    p = Pipeline(Intrinsics.nominal(), s.detector, s.vo, s.pipeline)
    if armed is not None:
        p.armed(ArmedSample(0.0, armed))
    out = PipelineOutput()
    for i, yaw in enumerate((90.0, 110.0, 130.0, 130.0)):
        step = None if i == 0 else VoStep(translation)
        p._heading(KeyframeStep(i, float(i), step), AttitudeSample(float(i), 0, 0, yaw), out)
    return [e.payload for e in out.events]


def test_a_disarmed_still_vehicle_s_settling_yaw_is_no_heading_fault():
    assert _yaw_steps(armed=False, translation=0.001 + 0j) == []
    assert len(_yaw_steps(armed=True, translation=0.001 + 0j)) == 2  # in flight: a fault each time
    assert len(_yaw_steps(armed=None, translation=0.001 + 0j)) == 2  # armed state unknown: as before
    assert len(_yaw_steps(armed=False, translation=0.5 + 0j)) == 2  # disarmed, carried: the camera moved
