"""Course and speed against the compass and the altitude: references, CUSUMs and the declaration."""

import dataclasses

import pytest
from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection.course_speed import CourseSpeed, Reference, median
from vospoof_companion.detection.decision import Declarer
from vospoof_companion.detection.sequential import Cusum
from vospoof_companion.detection.types import WindowResult

P = detector_params(load_config(None))


def window(i, course=0.0, log_scale=0.0, span=160.0, straight=None, level=0.0, recent=None):
    return WindowResult(
        center_index=i,
        center_time_s=1000.0 + 2 * i,
        start_time_s=992.0 + 2 * i,
        end_time_s=1008.0 + 2 * i,
        lat_deg=0.0,
        lon_deg=0.0,
        judged=True,
        measures={"sedcp": 0.0, "hod_ad": 0.0, "hod_td": 0.0},
        flags={"sedcp": False, "hod_ad": False, "hod_td": False},
        course_offset_deg=course,
        gps_span_m=span,
        course_span_m=span if straight is None else straight,
        log_scale=log_scale,
        recent_log_scale=log_scale if recent is None else recent,
        recent_span_m=span / 2,
        level_mismatch=level,
    )


def test_cusum_accumulates_a_persistent_departure_and_forgets_noise():
    c: Cusum = Cusum(0.5, clip=1.5)
    assert max(c.update(x) for x in [0.4, -0.4, 0.3, -0.45] * 20) == 0.0
    values = [c.update(1.0) for _ in range(10)]
    assert values == pytest.approx([0.5 * (i + 1) for i in range(10)])  # grows as long as it lasts
    c2: Cusum = Cusum(0.5, clip=1.5)
    assert c2.update(100.0) == pytest.approx(1.0)  # one outlier adds at most clip - allowance


def test_reference_is_learned_over_the_trusted_period_and_outliers_are_not_learned():
    r = Reference(None, learn_s=10.0, min_windows=4, accept=1.0, angle=True)
    devs = [r.departure(0.0, t, x) for t, x in [(0, 179.0), (2, -179.0), (4, 179.5), (6, 30.0), (8, -179.5)]]
    assert [d for d, _ in devs[:3]] == [None, None, None]  # too early to tell
    assert devs[3][0] == pytest.approx(-149.5)  # judged against the provisional median, not learned
    dev, final = r.departure(0.0, 12.0, 179.8)
    assert final and r.value == pytest.approx(179.8)  # across +-180: the camera mounted backwards
    assert dev is not None and abs(dev) < 1.0
    assert r.departure(0.0, 14.0, -178.2) == (pytest.approx(2.0), False)
    assert median([350.0, 10.0, 0.0], angle=True) == pytest.approx(0.0)


def test_sustained_redirection_is_flagged_for_as_long_as_it_lasts():
    cs = CourseSpeed(P)
    out = [cs.update(window(i, course=0.3 * (-1) ** i)) for i in range(20)]  # trusted: +-0.3 deg
    assert not any(w.flags.get("course_cusum") for w in out)
    assert cs.course.value is not None and abs(cs.course.value) <= 0.31
    spoofed = [cs.update(window(20 + i, course=1.0)) for i in range(40)]  # a 1 deg redirection
    assert not any(w.flags["course"] for w in spoofed)  # below the per-window threshold...
    first = next(i for i, w in enumerate(spoofed) if w.flags["course_cusum"])
    assert first <= 8 and all(w.flags["course_cusum"] for w in spoofed[first:])  # ...but it adds up


def test_speed_is_judged_only_over_level_ground_and_long_enough_windows():
    cs = CourseSpeed(P)
    for i in range(20):
        cs.update(window(i, log_scale=0.002 * (-1) ** i))
    spoof = cs.update(window(20, log_scale=0.095))
    assert spoof.flags["speed"] and spoof.measures["speed"] == pytest.approx(0.095, abs=0.003)
    hill = cs.update(window(21, log_scale=0.095, level=0.08))
    assert "speed" not in hill.measures  # VO saw the ground rise: the altitude is not the height
    hover = cs.update(window(22, log_scale=0.5, course=20.0, span=10.0))
    assert "speed" not in hover.measures and "course" not in hover.measures
    turn = cs.update(window(23, course=5.0, straight=20.0))
    assert "course" not in turn.measures  # too few straight steps: a GPS time offset turns the course
    assert "speed" in turn.measures  # ... but not the length of steady steps


def test_a_cusum_declares_at_once_and_says_what_fired():
    p = dataclasses.replace(P, declare_measures=("sedcp",))
    dec, cs = Declarer(p), CourseSpeed(p)
    changes = [dec.update(cs.update(window(i))) for i in range(20)]
    changes += [dec.update(cs.update(window(20 + i, course=3.0))) for i in range(3)]
    declared = [c for c in changes if c is not None]
    assert len(declared) == 1 and declared[0].kind == "spoofing_declared" and declared[0].immediate
    value, threshold = declared[0].fired["course_cusum"]
    assert value > threshold == P.thresholds["course_cusum"]
    assert declared[0].onset_source == "cusum" and declared[0].onset_index == 20  # the change point


def test_the_cusum_change_point_is_where_its_sum_last_left_zero():
    c: Cusum[int] = Cusum(0.5, clip=1.5)
    for t, x in enumerate([1.0, 0.0, 0.0, -0.2, 0.9, 0.8, 1.0]):
        c.update(x, t)
    assert c.change_point == 4  # left zero at 0, came back to it, left again at 4
    assert Cusum(0.5).change_point is None


def test_a_reference_that_could_not_be_learned_is_reported_once_with_why():
    cs = CourseSpeed(P)
    said = []
    for i in range(40):
        cs.update(window(i, straight=0.0))  # never a straight leg long enough: course never learned
        said.append(cs.not_learned)
    reports = [s for s in said if s]
    assert len(reports) == 1 and list(reports[0]) == ["course_offset_deg"]
    assert "0 of the 8 windows" in reports[0]["course_offset_deg"]
    assert cs.speed.value is not None


def test_the_speed_cusum_is_fed_the_newer_half_of_each_window():
    cs = CourseSpeed(P)
    for i in range(20):
        cs.update(window(i, log_scale=0.001 * (-1) ** i))
    # a x1.1 speed spoof that has reached the newer half of the windows only: the whole-window ratio
    # is still under the per-window threshold, but the CUSUM has started to add it up
    out = [cs.update(window(20 + i, log_scale=0.03, recent=0.095)) for i in range(3)]
    assert not any(w.flags["speed"] for w in out)
    # each adds (0.095 x 0.8 (the half-window weight) - 0.03 (the allowance))
    assert [w.measures["speed_cusum"] for w in out] == pytest.approx([0.046, 0.092, 0.138], abs=0.003)
