"""Camera trajectory chaining (Eq. 4), unjudgeable windows, and units."""

import cmath
import dataclasses
import math

import numpy as np
import pytest
from vospoof_companion.detection.params import shipped
from vospoof_companion.detection.types import GpsFix, Keyframe, StepQuality, VoStep
from vospoof_companion.detection.window import camera_trajectory, judge_window, to_arrays
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario


def test_chaining_follows_eq4_rotations_and_scales():
    # three steps: 1 forward; then the camera turned 90 deg left (ccw) and climbed to 2x height
    # and moves 1 (its own units) forward; then 1 forward again at the same height.
    t = np.array([0, 1j, 1j, 1j])
    rot = np.array([0, 0, math.pi / 2, 0])
    scale = np.array([1, 1, 2, 1.0])
    ct = camera_trajectory(t, scale * np.exp(1j * rot))
    # step 2 is in keyframe 1's frame (not yet rotated) and units (height 1): +1j
    # step 3 is in keyframe 2's frame, rotated 90 deg ccw (forward = -x) and at height 2: -2
    assert ct == pytest.approx(np.array([0, 1j, 2j, -2 + 2j]))


def flight(**kw):
    return keyframes_from_scenario(tr.straight(n=9), NoiseModel.none(), **kw)


def test_clean_window_is_judged_with_zero_measures_and_metric_units():
    w = judge_window(to_arrays(flight()), shipped())
    assert w.judged and w.reason == ""
    assert all(v == pytest.approx(0, abs=1e-6) for v in w.measures.values())
    assert not w.flagged
    assert w.unit_source == "altitude" and w.unit_m == pytest.approx(25.0)
    assert w.center_index == 4
    assert w.fit_scale == pytest.approx(1 / 25.0)


def replace(kfs, j, **changes):
    kf = kfs[j]
    kfs[j] = Keyframe(**{**kf.__dict__, **changes})
    return kfs


@pytest.mark.parametrize(
    "change,reason",
    [
        (lambda k: replace(k, 3, step=None), "no_vo"),
        (
            lambda k: replace(k, 3, step=VoStep(1j, quality=StepQuality(degraded=True, reason="dark"))),
            "vo_degraded",
        ),
        (lambda k: replace(k, 5, gps=None), "no_gps"),
        (lambda k: replace(k, 5, gps=GpsFix(k[5].gps.lat_deg, k[5].gps.lon_deg, 0, 2)), "no_3d_fix"),
    ],
)
def test_unjudgeable_windows_say_why_and_are_never_flagged(change, reason):
    w = judge_window(to_arrays(change(flight())), shipped())
    assert not w.judged and w.reason == reason and not w.flagged and w.measures == {}


def test_the_step_into_the_first_keyframe_is_not_needed():
    w = judge_window(to_arrays(replace(flight(), 0, step=None)), shipped())
    assert w.judged


def no_nan(w):
    """The names of the result's fields (or measures) that hold a NaN."""
    bad = []
    for f in dataclasses.fields(w):
        v = getattr(w, f.name)
        for key, x in v.items() if isinstance(v, dict) else [(f.name, v)]:
            if isinstance(x, float) and math.isnan(x):
                bad.append(key)
    return bad


def still_camera(kfs, step=0j, gps_step_m=0.0):
    """The camera sees no motion, or a jitter (a hover); GPS stays put or, spoofed, drifts north."""
    north = gps_step_m / 111_000.0
    return [
        Keyframe(k.index, k.time_s, VoStep(step), GpsFix(k.gps.lat_deg + j * north, k.gps.lon_deg), 60.0)
        for j, k in enumerate(kfs)
    ]


def square_loop():
    """The camera moves, but the window's ends coincide."""
    h = np.array([0, 0, 0, 90, 90, 180, 180, 270, 270.0])
    return keyframes_from_scenario(
        tr.PointScenario("loop", 9, h, np.full(9, 25.0), h, np.full(9, 25.0)), NoiseModel.none()
    )


@pytest.mark.parametrize("fit", ["endpoints", "least_squares"])
@pytest.mark.parametrize(
    "make,reason",
    [
        (lambda: still_camera(flight()), "first_step_too_short"),
        (lambda: still_camera(flight(), step=0.001j), "first_step_too_short"),
        (lambda: still_camera(flight(), gps_step_m=10.0), "first_step_too_short"),
        (square_loop, "vo_span_too_short"),
    ],
    ids=["hover", "hover_jitter", "hover_gps_drifting", "closed_loop"],
)
def test_hover_and_closed_loop_are_not_judgeable_never_nan(make, reason, fit):
    w = judge_window(to_arrays(make()), shipped(fit=fit))
    assert no_nan(w) == []
    assert not w.judged and w.reason == reason and w.measures == {} and not w.flagged
    assert w.lat_deg is not None and w.lon_deg is not None


def test_a_window_without_a_fix_at_its_centre_has_no_position_not_nan():
    w = judge_window(to_arrays(replace(flight(), 4, gps=None)), shipped())
    assert no_nan(w) == [] and w.reason == "no_gps" and w.lat_deg is None and w.lon_deg is None


def test_measures_do_not_depend_on_heading_scale_or_where_on_earth():
    base = None
    for heading in (0.0, 33.0, 250.0):
        for agl in (40.0, 120.0):
            kfs = keyframes_from_scenario(
                tr.redirection(10.0, n=9, onset=4, heading_deg=heading), NoiseModel.none(), agl_m=agl
            )
            m = judge_window(to_arrays(kfs), shipped()).measures
            base = base or m
            assert m["sedcp"] == pytest.approx(base["sedcp"], rel=1e-6)


def test_first_step_units_match_the_paper_and_mean_step_is_an_option():
    sc = tr.velocity(2.0, n=9, onset=4)
    kfs = keyframes_from_scenario(sc, NoiseModel.none())
    first = judge_window(to_arrays(kfs), shipped())
    mean = judge_window(to_arrays(kfs), shipped(units="mean_step"))
    # same shapes, same metric SEDCP; only the unit differs
    assert first.unit_m is not None and mean.unit_m is not None
    assert first.sedcp_m == pytest.approx(mean.sedcp_m)
    assert first.measures["sedcp"] == pytest.approx(mean.measures["sedcp"] * mean.unit_m / first.unit_m)


def test_least_squares_fit_is_available():
    kfs = keyframes_from_scenario(tr.redirection(10.0, n=9, onset=4), NoiseModel.none())
    ends = judge_window(to_arrays(kfs), shipped())
    ls = judge_window(to_arrays(kfs), shipped(fit="least_squares"))
    assert ls.judged and 0 < ls.measures["sedcp"] < ends.measures["sedcp"]


@pytest.mark.parametrize("heading,expected", [(40.0, 40.0), (200.0, -160.0), (300.0, -60.0)])
def test_rotation_of_the_fit_is_the_angle_between_gps_and_camera_frames(heading, expected):
    kfs = keyframes_from_scenario(tr.straight(n=9, heading_deg=heading), NoiseModel.none())
    w = judge_window(to_arrays(kfs), shipped())
    # the camera's nose is the flight direction: north-referenced GPS is rotated by the heading into it
    assert w.fit_rotation_deg is not None and w.fit_rotation_deg == pytest.approx(expected)
    # the rotation takes the GPS direction of flight (east + i north) onto the camera's forward (+y)
    gps_direction = cmath.rect(1.0, math.radians(90.0 - heading))
    assert cmath.isclose(cmath.rect(1.0, math.radians(w.fit_rotation_deg)) * gps_direction, 1j, abs_tol=1e-9)


@pytest.mark.parametrize("fit", ["endpoints", "least_squares"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_path_equals_the_textbook_measures(fit, seed):
    """judge_window works on displacements; recompute everything from points with the plain functions
    (Eq. 5 fit, Eq. 7 SEDCP, Eq. 8-14 HOD) and compare."""
    from vospoof_companion.detection.measures import hod, hod_ad, hod_td, sedcp
    from vospoof_companion.geometry.conformal import fit_endpoints, fit_least_squares
    from vospoof_companion.geometry.geodesy import LocalTangentPlane

    kfs = keyframes_from_scenario(tr.bends(n=97), NoiseModel(), seed=seed)[50:65]
    w = to_arrays(kfs)
    got = judge_window(w, shipped(window=15, fit=fit))
    ct = camera_trajectory(w.step_t, w.step_frame)
    ct = ct / abs(ct[1])
    en = LocalTangentPlane(w.lat[0], w.lon[0]).to_en(w.lat, w.lon)
    gt = en[:, 0] + 1j * en[:, 1]
    sim = (fit_endpoints if fit == "endpoints" else fit_least_squares)(gt, ct, 5.0)
    assert sim is not None
    tgt = sim.apply(gt)
    h_ct, h_tgt = hod(ct).tolist(), hod(tgt).tolist()
    assert got.measures["sedcp"] == pytest.approx(sedcp(ct, tgt), rel=1e-9)
    assert got.measures["hod_ad"] == pytest.approx(hod_ad(h_ct, h_tgt), rel=1e-6, abs=1e-12)
    assert got.measures["hod_td"] == pytest.approx(hod_td(h_ct, h_tgt), rel=1e-9)
    assert got.fit_scale == pytest.approx(sim.scale, rel=1e-9)
    assert got.measures["sedcp"] > 0.1


@pytest.mark.parametrize("heading", [0.0, 40.0, 200.0, 355.0])
def test_course_offset_is_zero_while_gps_is_genuine_and_the_spoof_angle_after(heading):
    """The fit's rotation less the compass yaw: the angle between GPS and camera courses, which the
    endpoint fit absorbs from SEDCP/HOD but which stays visible here for as long as the spoof lasts."""
    clean = keyframes_from_scenario(tr.straight(n=9, heading_deg=heading), NoiseModel.none())
    assert judge_window(to_arrays(clean), shipped()).course_offset_deg == pytest.approx(0.0, abs=1e-6)
    sc = tr.redirection(5.0, n=40, onset=5, heading_deg=heading)
    kfs = keyframes_from_scenario(sc, NoiseModel.none())
    w = judge_window(to_arrays(kfs[20:29]), shipped())  # long after the bend
    assert w.measures["sedcp"] < 1e-6  # invisible to the paper's measures
    # (0.01 deg: the scenario was drawn in a plane tangent 500 m away; meridians converge)
    assert w.course_offset_deg == pytest.approx(-5.0, abs=0.01)  # the true course is 5 deg clockwise of GPS
    no_yaw = [dataclasses.replace(k, yaw_deg=None) for k in kfs[20:29]]
    assert judge_window(to_arrays(no_yaw), shipped()).course_offset_deg is None


def _with_step(kf: Keyframe, change) -> Keyframe:
    assert kf.step is not None
    return dataclasses.replace(kf, step=change(kf.step))


BROKEN = {
    "scale 0": lambda s: dataclasses.replace(s, scale=0.0),
    "scale 1e200": lambda s: dataclasses.replace(s, scale=1e200),
    "translation 1e300": lambda s: dataclasses.replace(s, translation=s.translation * 1e300),
}


@pytest.mark.parametrize("fit", ["endpoints", "least_squares"])
@pytest.mark.parametrize("broken", list(BROKEN))
def test_broken_vo_steps_never_raise_or_flag_and_live_equals_batch(fit, broken):
    """Steps whose scale is 0 or absurd, or whose translation is: the windows holding them are not
    judged (degraded VO) or not flagged, nothing raises, and the live ring gives what the batch gives."""
    from vospoof_companion.detection import Detector, detect_flight

    base = keyframes_from_scenario(tr.bends(n=60), NoiseModel(), seed=3)
    kfs = [_with_step(kf, BROKEN[broken]) if 20 <= i <= 22 else kf for i, kf in enumerate(base)]
    p = shipped(window=9, fit=fit)
    with np.errstate(all="ignore"):
        batch = [o.window for o in detect_flight(kfs, p) if o.window is not None]
        det = Detector(p)
        live = [w for w in (det.update(kf).window for kf in kfs) if w is not None]
    assert live == batch
    holding = [w for w in batch if w.start_time_s <= kfs[22].time_s <= w.end_time_s + 1e-9]
    assert holding and not any(w.flagged for w in holding)
    assert sum(w.judged for w in batch) >= 30  # the others are judged as before


def test_a_step_ratio_that_overflows_has_no_direction():
    """A step of 1e-320 heights and an ordinary one after it: their ratio overflows, and the pair is
    neither a turn nor a straight (its turn is undefined, as for a missing step), never an angle read
    off an infinity. The track turn's running sum stays finite too."""
    from vospoof_companion.detection.window import keyframe_row, pair_row

    kfs = keyframes_from_scenario(tr.bends(n=5), NoiseModel(), seed=3)
    tiny = _with_step(kfs[1], lambda s: dataclasses.replace(s, translation=1e-320 + 3e-321j))
    p = shipped()
    prev = keyframe_row(tiny, p, keyframe_row(kfs[0], p))
    assert pair_row(0.3 + 0.1j, kfs[2].time_s, prev, kfs[0].time_s) == (math.pi, math.inf)


def _end_error(headings, east_error_m):
    """A clean window of 10 m steps on these headings, its last fix `east_error_m` east of the truth."""
    h = np.array(headings, dtype=float)
    s = np.full(len(h), 10.0)
    kfs = keyframes_from_scenario(tr.PointScenario("u", len(h), h, s, h.copy(), s.copy()), NoiseModel.none())
    g = kfs[-1].gps
    assert g is not None
    east = east_error_m / (111_320.0 * math.cos(math.radians(g.lat_deg)))
    return to_arrays(replace(kfs, len(kfs) - 1, gps=dataclasses.replace(g, lon_deg=g.lon_deg + east)))


UTURN = [0, 0, 0, 0, 90, 180, 180, 180, 180]  # 3 steps north, 1 east, 4 south: ends 14 m apart


def test_the_distance_floor_grows_with_the_endpoint_fits_lever():
    """A 2 m error at a U-turn's end turns the whole endpoint fit (its ends 14 m apart, its points up to
    31 m from the first): 2 m of mean deviation per point, a SEDCP vote with the floor alone. With the
    floor times 1/2 + lever (1.6 here) it does not vote, and a 4 m error still does; on a straight window
    (lever 1/2) the same errors are judged as before (0.8 m a point, no vote; 1.6 m, a vote)."""
    before, after = (judge_window(_end_error(UTURN, 2.0), shipped(floor_by_lever=b)) for b in (False, True))
    assert after.fit_lever == pytest.approx(1.09, abs=0.01)
    assert before.sedcp_m is not None and before.sedcp_m / 9 > 1.8
    assert before.flags["sedcp"] and not after.flags["sedcp"] and before.measures == after.measures
    assert judge_window(_end_error(UTURN, 4.0), shipped()).flags["sedcp"]
    for error in (2.0, 4.0):
        straight = [
            judge_window(_end_error([0] * 9, error), shipped(floor_by_lever=b)) for b in (False, True)
        ]
        assert straight[1].fit_lever == pytest.approx(0.5, abs=0.01)
        assert straight[0].flags == straight[1].flags and straight[0].flags["sedcp"] == (error == 4.0)
