"""Visual odometry on rendered synthetic flights: accuracy, attitude compensation, and blindness."""

import math

import numpy as np
import pytest
from vospoof_companion.config.build import shipped_settings
from vospoof_companion.detection import Detector
from vospoof_companion.detection.params import shipped
from vospoof_companion.detection.types import GpsFix, Keyframe
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.motion import Leg, simulate_motion
from vospoof_companion.vo.odometry import VisualOdometry

from synthetic import INTR, T0, straight_flight, water_flight


# Measured (opencv-python-headless 4.x, these seeds): median |heading error| 0.0060 deg gimbal, 0.0086 deg
# strapdown; median |length error| 0.054 % and 0.015 %. The bounds are 2-3x that, so a tenfold
# regression fails.
@pytest.mark.realtime
@pytest.mark.parametrize(
    "stabilized,sway,heading_deg,length_pct",
    [(True, 0.0, 0.015, 0.15), (False, 3.0, 0.02, 0.04)],
    ids=["gimbal", "strapdown-sway3"],
)
def test_keyframe_steps_are_accurate(stabilized, sway, heading_deg, length_pct):
    """640x480, 60 m above ground, 10 m/s, sensor noise; the strapdown camera sways +-3 deg."""
    run = straight_flight(stabilized, sway)
    heading, length = run.step_errors()
    assert len(heading) >= 30
    assert np.median(np.abs(heading)) <= heading_deg
    assert np.median(np.abs(length)) <= length_pct


@pytest.mark.realtime
def test_sway_without_compensation_is_far_worse():
    """The same strapdown flight with roll/pitch ignored: the compensation is what makes it accurate.
    Measured: median |heading error| 13 deg without, 0.0086 deg with; RMS 26 deg against 0.012 deg."""
    good = straight_flight(False, 3.0)
    bad = straight_flight(False, 3.0, compensate=False)
    h_good, _ = good.step_errors()
    h_bad, _ = bad.step_errors()
    assert np.median(np.abs(h_bad)) > 5.0 > 0.02 > np.median(np.abs(h_good))
    assert np.sqrt(np.mean(h_bad**2)) > 500 * np.sqrt(np.mean(h_good**2))


def test_keyframes_are_taken_by_image_overlap():
    run = straight_flight(True, 0.0)
    kfs = run.keyframes
    gaps = np.diff([k.time_s for k in kfs])
    # 80 % overlap along the 480 px image height: 20 % of a 56 m footprint is about 11 m, ~1.1 s at 10 m/s
    footprint_m = 60.0 * INTR.height / INTR.fy
    assert np.median(gaps) == pytest.approx(0.2 * footprint_m / 10.0, rel=0.25)
    overlaps = [r.overlap for r in run.results if r.keyframe is None and r.tracked]
    assert min(overlaps) >= 0.8


def test_the_first_keyframe_has_no_step_and_later_ones_do():
    kfs = straight_flight(True, 0.0).keyframes
    assert kfs[0].step is None and all(k.step is not None for k in kfs[1:])


@pytest.mark.realtime
def test_textureless_water_degrades_vo_and_no_window_is_judged_there():
    run = water_flight()
    problems = [r for r in run.results if r.problem]
    assert problems and {r.problem for r in problems} <= {"textureless", "too_few_features"}
    # the frames over water (camera footprint wholly inside the lake) are all reported
    over_water = [r for r in run.results if 150 < run.motion.at(r.time_s)["east"] < 190]
    assert all(r.problem for r in over_water)
    kfs = run.keyframes
    degraded = [k for k in kfs if k.step is not None and k.step.quality.degraded]
    assert len(degraded) == 1 and degraded[0].step is not None
    assert degraded[0].step.quality.reason in ("textureless", "too_few_features", "tracking_lost")
    # feed the detector true GPS: windows across the lake are not judged, and nothing is flagged
    plane = LocalTangentPlane(-35.36, 149.16)
    det = Detector(shipped(window=9))
    windows = []
    for i, k in enumerate(kfs):
        s = run.motion.at(k.time_s)
        lat, lon, _ = plane.to_geodetic(s["east"], s["north"])
        out = det.update(Keyframe(i, k.time_s, k.step, GpsFix(float(lat), float(lon), 0.0, 3), 60.0))
        if out.window:
            windows.append(out.window)
    blind = [w for w in windows if w.reason == "vo_degraded"]
    assert len(blind) == 8  # k - 1: every window whose steps include the one across the lake
    assert all(w.start_time_s < degraded[0].time_s <= w.end_time_s for w in blind)
    others = [w for w in windows if w not in blind]
    assert all(w.judged for w in others if w.start_time_s > T0 + 5)  # after the take-off acceleration
    assert not any(w.flagged for w in windows)


def test_dark_and_frozen_frames_are_reported():
    vo = VisualOdometry(INTR, shipped_settings().vo)
    rng = np.random.default_rng(0)
    textured = rng.integers(0, 255, (480, 640), dtype=np.uint8)
    assert vo.track(textured, T0).problem == ""
    assert vo.track(np.full((480, 640), 5, np.uint8), T0 + 0.1).problem == "dark"
    assert vo.track(np.full((480, 640), 250, np.uint8), T0 + 0.2).problem == "saturated"
    frozen = [vo.track(textured, T0 + 0.3 + 0.1 * i).problem for i in range(4)]
    assert frozen[-1] == "frozen"


def test_strapdown_without_attitude_is_reported_not_guessed():
    vo = VisualOdometry(INTR, shipped_settings().vo, stabilized=False)
    img = np.random.default_rng(1).integers(0, 255, (480, 640), dtype=np.uint8)
    assert vo.track(img, T0, None).problem == "no_attitude"


def test_vo_is_deterministic():
    m = simulate_motion([Leg(60, 0, 10.0)], agl=60.0, t0=T0, seed=1)
    from synthetic import run_vo

    a = run_vo(m, True, duration_s=4)
    b = run_vo(m, True, duration_s=4)
    assert a.results == b.results
    assert math.isfinite(a.results[-1].overlap)
