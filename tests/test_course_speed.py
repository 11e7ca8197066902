"""Course and speed against the compass and the altitude: references, CUSUMs and the declaration."""

import dataclasses
import math

import numpy as np
import pytest
from vospoof_companion.bench.campaign import (
    Attack,
    CampaignFlight,
    Condition,
    Plan,
    config_params,
    point_keyframes,
    scenario,
)
from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection.course_speed import CourseSpeed, Reference, median
from vospoof_companion.detection.decision import Declarer
from vospoof_companion.detection.detector import detect_flight
from vospoof_companion.detection.sequential import Cusum, Span
from vospoof_companion.detection.types import Onset, SpeedSteps, WindowResult
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_motion

P = detector_params(load_config(None))


STEP_M = 20.0  # `window`'s steps: 8 of them, 2 s apart


def window(i, course=0.0, log_scale=0.0, span=160.0, straight=None, level=0.0, news=None, step=None):
    """Window i: keyframes i-4 .. i+4, 2 s apart; its news step (into keyframe i+3, `step_offset_deg`)
    has the window's course unless `step` is given; its steps' GPS lengths are STEP_M x e^log_scale,
    the newest's (speed's news) `news` x STEP_M where given."""
    gps = [STEP_M * math.exp(log_scale)] * 8
    if news is not None:
        gps[-1] = news * STEP_M
    return WindowResult(
        center_index=i,
        center_time_s=1000.0 + 2 * i,
        start_time_s=992.0 + 2 * i,
        end_time_s=1008.0 + 2 * i,
        lat_deg=0.0,
        lon_deg=0.0,
        judged=True,
        newest=Onset(i + 4, 1008.0 + 2 * i, 0.0, 0.0),
        measures={"sedcp": 0.0, "hod_ad": 0.0, "hod_td": 0.0},
        flags={"sedcp": False, "hod_ad": False, "hod_td": False},
        course_offset_deg=course,
        gps_span_m=span,
        course_span_m=span if straight is None else straight,
        step_offset_deg=course if step is None else step,
        step_span_m=STEP_M,
        step_time_s=(1004.0 + 2 * i, 1006.0 + 2 * i),
        log_scale=log_scale,
        speed_steps=SpeedSteps(tuple(992.0 + 2 * (i + j) for j in range(9)), tuple(gps), (STEP_M,) * 8),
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
    out = [cs.update(window(i, course=0.3 * (-1) ** i)) for i in range(40)]  # trusted: +-0.3 deg
    assert not any(w.flags.get("course_cusum") for w in out)
    assert cs.course.value is not None and abs(cs.course.value) <= 0.31
    spoofed = [cs.update(window(40 + i, course=1.0)) for i in range(60)]  # a 1 deg redirection
    assert not any(w.flags["course"] for w in spoofed)  # below the per-window threshold...
    first = next(i for i, w in enumerate(spoofed) if w.flags["course_cusum"])
    # ...but it adds up: 0.35 m across a 20 m step, less the allowance (0.5 deg x 20 m + 0.05 m/s x
    # 2 s), is 0.075 m a step: 3 m in 40 steps
    assert first <= 41 and all(w.flags["course_cusum"] for w in spoofed[first:])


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
    # a 3 deg redirection at 1041 s (between keyframes 20 and 21), in the windows as it reaches them:
    # each window's departure is the share of its stretch after the onset
    windows = (cs.update(window(i, 3 * ramp(i, 1041.0), step=3 * step_ramp(i, 1041.0))) for i in range(32))
    changes = [dec.update(w, cs.change_point) for w in windows]
    declared = [c for c in changes if c is not None]
    assert len(declared) == 1 and declared[0].kind == "spoofing_declared" and declared[0].immediate
    value, threshold = declared[0].fired["course_cusum"]
    assert value > threshold == P.thresholds["course_cusum"]
    c = declared[0]
    assert c.onset_source == "cusum" and c.onset_time_s is not None and c.onset_earliest_s is not None
    assert abs(c.onset_time_s - 1041.0) <= 1.0 and c.onset_index == 20  # the last fix before it
    assert c.onset_earliest_s <= c.onset_time_s


def ramp(i, onset_s, start=None, end=None):
    """The share of window i's stretch (`window`'s times) after `onset_s`: how a change of course or
    speed from then on moves the window's value."""
    start, end = 992.0 + 2 * i if start is None else start, 1008.0 + 2 * i if end is None else end
    return min(1.0, max(0.0, (end - onset_s) / (end - start)))


def step_ramp(i, onset_s):
    """The same for window i's news step (`window`)."""
    return ramp(i, onset_s, 1004.0 + 2 * i, 1006.0 + 2 * i)


def left_zero(xs, allowance=0.5, reference=0.0):
    """Where a CUSUM's high sum last left zero (the old change point), for comparison."""
    s, at = 0.0, None
    for i, x in enumerate(xs):
        new = max(0.0, s + x - reference - allowance)
        at = i if s == 0.0 and new > 0.0 else at
        s = new
    return at


@pytest.mark.parametrize("size", [2.0, 5.0])
def test_the_change_point_is_fitted_to_the_ramp_not_where_the_sum_left_zero(size):
    """Steps 2 s apart, each with its own course noise (0.5 deg), from a time between keyframes 30 and
    31 on turned by `size`; a window's course is its 8 steps' mean, so a change reaches the windows as
    a ramp, and noise makes the sum leave zero windows before it begins (where the old change point
    was). The fit of the ramp finds it within a keyframe (2 s) in most flights, and closer than the
    sum's last departure from zero."""
    new, old = [], []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        onset = 1000.0 + 2 * 30 + 2 * rng.uniform()
        steps = rng.normal(0.0, 0.5, 80) + size * (1000.0 + 2 * np.arange(80) > onset)  # into keyframe j
        cs = CourseSpeed(P)
        xs = []
        for i in range(4, 76):  # window i: keyframes i-4 .. i+4, steps into i-3 .. i+4
            xs.append(float(steps[i - 3 : i + 5].mean()))
            if cs.update(window(i, course=xs[-1], step=float(steps[i + 3]))).flags.get("course_cusum"):
                break
        cp = cs.change_point("course_cusum")
        assert cp is not None
        new.append(abs(cp.onset.time_s - onset))
        old.append(abs(1000.0 + 2 * (4 + left_zero(xs, reference=cs.course.value or 0.0)) - onset))
    assert np.median(new) <= 1.5 and np.percentile(new, 75) <= 2.0
    assert np.median(new) < np.median(old) - 1.0


def test_the_change_point_of_a_jump_is_the_step_it_entered():
    """A GPS jump lengthens the GPS steps it ramps over (SITL's 50 m glitch: over 1 s) and none after
    (a pulse): the speed CUSUM's samples are the windows' news steps, each clipped to the threshold,
    so the two steps of the ramp declare and the change point is the first's start."""
    cs = CourseSpeed(P)
    for i in range(20):
        cs.update(window(i, log_scale=0.002 * (-1) ** i))
    jump = 1008.0 + 2 * 36  # the ramp: the steps into keyframes 41 and 42, window 37's and 38's news
    declared = []
    for i in range(20, 60):
        news = 2.0 if i in (37, 38) else 1.0 + 0.004 * (-1) ** i  # 20 m longer each
        w = cs.update(window(i, log_scale=0.0, news=news))
        if w.flags.get("speed_cusum"):
            declared.append(i)
            break
    assert declared == [38]
    cp = cs.change_point("speed_cusum")
    assert cp is not None
    assert abs(cp.onset.time_s - jump) <= 2.0 and cp.earliest_s <= jump + 1.0


def test_the_fit_starts_where_the_sum_last_left_zero_less_a_lead():
    c = Cusum(0.5, clip=1.5, lead=2)
    assert c.change_point is None and Cusum(0.5).change_point is None
    spans = [Span(2.0 * t - 8, 2.0 * t + 8, Onset(t, 2.0 * t, 0.0, 0.0)) for t in range(40)]
    for t in range(40):
        # an old departure, drained, then a new one
        c.update(1.0 if 10 <= t < 14 or t >= 30 else 0.0, spans[t])
    cp = c.change_point
    assert cp is not None and cp.onset.time_s > 2.0 * 20  # the new departure, not the old


def declarer_and_course(k_clear=None):
    p = dataclasses.replace(P, declare_measures=("sedcp",))
    if k_clear is not None:
        p = dataclasses.replace(p, clear_after=k_clear)
    return Declarer(p), CourseSpeed(p)


def test_a_declaration_is_held_while_a_cusum_holds_evidence_and_cleared_once_it_drained():
    """A spoofer who, once declared, brings the course back to just inside the allowance leaves the
    CUSUM under its threshold but not draining: before, the declaration cleared after k windows and the
    next outlier re-declared at once (the alarm flaps). Now it is held until every declaring CUSUM is
    back at 0, and after the clear a single outlier cannot re-declare."""
    dec, cs = declarer_and_course()
    feed = [window(i, 3.0 * ramp(i, 1041.0), step=3.0 * step_ramp(i, 1041.0)) for i in range(28)]
    changes = [dec.update(cs.update(w), cs.change_point) for w in feed]
    assert [c.kind for c in changes if c] == ["spoofing_declared"]
    i = 28
    # drains the allowance a window (allowance_deg x 20 m + allowance_mps x 2 s; the run's is paid)
    while cs.update(window(i, course=0.0)).measures["course_cusum"] >= 0.8 * P.thresholds["course_cusum"]:
        i += 1
    allowance_m = math.radians(P.course_allowance_deg) * STEP_M + P.course_allowance_mps * 2.0
    inside = math.degrees(math.asin(allowance_m / STEP_M)) - 0.01  # 0.42 deg across a 20 m step
    # now just inside the allowance, under the threshold: the sum drains by 3 mm a window
    held = [dec.update(cs.update(window(i + 1 + j, course=inside))) for j in range(30)]
    assert not any(held) and dec.declared  # it cleared after k = 9 windows without the drain rule
    w = cs.update(window(i + 31, course=inside))
    assert 0 < w.measures["course_cusum"] < P.thresholds["course_cusum"]
    changes = [dec.update(cs.update(window(i + 32 + j, course=-0.2))) for j in range(40)]
    assert [c.kind for c in changes if c] == ["spoofing_cleared"] and not dec.declared
    outlier = cs.update(window(i + 72, course=40.0))  # clipped: adds the threshold less the allowance
    assert outlier.measures["course_cusum"] < P.thresholds["course_cusum"] and dec.update(outlier) is None


def test_a_clear_still_takes_k_clean_windows_once_the_cusums_have_drained():
    dec, cs = declarer_and_course()
    feed = [window(i, 20.0 * ramp(i, 1041.0), step=20.0 * step_ramp(i, 1041.0)) for i in range(20)]
    changes = [dec.update(cs.update(w)) for w in feed]
    assert [c.kind for c in changes if c] == ["spoofing_declared"]
    after = [(cs.update(window(20 + j, course=-8.0 if j < 3 else 0.0)), j) for j in range(80)]
    cleared = [(j, w) for w, j in after if (c := dec.update(w)) and c.kind == "spoofing_cleared"]
    # three large negative departures drain the high sum but fill the low one, which drains at
    # the allowance a window: held until it is back at 0, then cleared on that window (k clean ones behind it)
    assert len(cleared) == 1
    j, w = cleared[0]
    assert "course_cusum" not in w.measures or w.measures["course_cusum"] == 0.0
    assert j >= P.clear_run + 3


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


def test_the_speed_cusum_counts_each_step_once_in_metres():
    """Each window feeds its newest step: how much longer it is on the GPS than the camera's, metres,
    less the allowance (a share of its length, a speed times its duration). A window not judged for
    speed (here: a slope) leaves its step to the next judged one, whose sample takes both: the run
    goes on, and pays no second run allowance."""
    cs = CourseSpeed(P)
    for i in range(20):
        cs.update(window(i))
    # a x1.05 speed spoof on the news steps only: the whole windows' ratio has not seen it
    out = [cs.update(window(20 + i, news=1.05)) for i in range(3)]
    assert not any(w.flags["speed"] for w in out)
    each = 1.0 - STEP_M * P.speed_allowance - 2.0 * P.speed_allowance_mps  # 20 m x 5 %, less both
    # each sample is the mean of its step's and the one before's (the first: a clean one)
    values = [w.measures["speed_cusum"] for w in out]
    assert values == pytest.approx([each - 0.5, 2 * each - 0.5, 3 * each - 0.5], abs=0.05)
    cs.update(window(23, news=1.05, level=0.5))  # not judged for speed: its step waits
    w = window(24, news=1.05)
    gps = (*w.speed_steps.gps_m[:6], 1.05 * STEP_M, 1.05 * STEP_M)  # window 23's news, and its own
    w = cs.update(dataclasses.replace(w, speed_steps=dataclasses.replace(w.speed_steps, gps_m=gps)))
    # both steps in one sample, no run allowance: (2 + 1) / 2 m, less the mean of both allowances
    assert w.measures["speed_cusum"] == pytest.approx(4.5 * each - 0.5, abs=0.05)


def test_the_course_reference_waits_for_its_trusted_distance():
    """GPS error wanders by metres over minutes: a course reference learned over the first 30 s at
    4 m/s (about 150 m of straight track) came out up to 1 deg off on clean flights, past the
    allowance, and the CUSUM then grew for the rest of the flight. It is final once `learn.course_m`
    of straight track has been judged too (the windows' news steps, 20 m each here)."""
    r = Reference(None, learn_s=10.0, min_windows=4, accept=1.0, angle=True, learn_m=600.0)
    for t in range(0, 40, 2):
        assert r.departure(0.0, float(t), 0.1, track_m=20.0 * t)[1] is False or 20.0 * t >= 600.0
    assert r.value is not None  # at 600 m, not at 10 s
    cs = CourseSpeed(P)
    for i in range(int(P.learn_course_m // STEP_M) - 1):  # well past trusted_s (30 s at 2 s a window)
        cs.update(window(i, course=0.2))
        assert cs.course.value is None
    said = CourseSpeed(P)
    reports = [said.update(window(i, course=0.2)) and said.not_learned for i in range(20)]
    assert [r for r in reports if r] == [
        {"course_offset_deg": "340 of the 600 m of straight, steady track needed in the first 30 s"}
    ]  # said once, 32 s after the first window: 17 news steps of 20 m; enough windows, not track
    cs.update(window(99, course=0.2))
    assert cs.course.value == pytest.approx(0.2)


# clean point flights of the campaign (clean-point-00021 and -00029), which declared 7 and
# 6 times under the old course CUSUM: (condition, seed)
SLOW_CLEAN = {
    "line": (
        Condition("line", 71.1, 4.49, 102.0, 1200.0, 1971.8, 0.0, 0.0, 1, False, 0.0, 0.141, False, False),
        261003,
    ),
    "corridor": (
        Condition("corridor", 91.2, 6.17, 261.0, 1200.0, 53.0, 0.0, 0.0, 1, False, 0.0, 0.068, False, False),
        767769,
    ),
}


@pytest.mark.parametrize("shape", sorted(SLOW_CLEAN))
def test_gps_wander_on_slow_clean_flights_does_not_declare(shape):
    """20 minutes at 4.5-6 m/s and 70-90 m up, the point simulator's GPS error (Gauss-Markov 0.75 m an
    axis over 60 s, 0.2 m white; the latency 0.03-0.04 s off). The windows' course wandered +-1 deg
    (a metre across 110 m), the reference was learned 0.4-0.55 deg off, and the old CUSUM, in degrees
    per window with each step in 8 windows, held a metre of wander against a threshold of 0.4 m."""
    condition, seed = SLOW_CLEAN[shape]
    flight = CampaignFlight(shape, False, condition, None, seed, "", ())
    lag = condition.gps_latency_s - 0.1  # the shipped latency, not told the true one
    outs = detect_flight(keyframes_from_motion(scenario(flight), NoiseModel(), seed=seed, gps_lag_s=lag), P)
    assert not [o.change for o in outs if o.change]
    peak = max(o.window.measures.get("course_cusum", 0.0) for o in outs if o.window)
    assert peak < 0.6 * P.thresholds["course_cusum"]
    # ... nor speed's: summed in metres along, each step once, the GPS track's length wanders by a metre
    speed = max(o.window.measures.get("speed_cusum", 0.0) for o in outs if o.window)
    assert 0.0 < speed < 0.6 * P.thresholds["speed_cusum"]  # 33 % and 22 % here


def test_a_declaration_by_votes_reports_the_change_point_of_the_cusum_beside_them():
    """A survey redirection votes by `course` before course_cusum reaches its threshold: the onset was
    the first voting window's centre, up to half a window (4.7 s on the surveys) before the true one.
    Now it is the change point of the CUSUM summing the same departure (`test_surveys.py` on flights)."""
    p = dataclasses.replace(P, thresholds={**P.thresholds, "course_cusum": 1e6})  # it never fires
    dec, cs = Declarer(p), CourseSpeed(p)
    feed = (cs.update(window(i, 5 * ramp(i, 1041.0), step=5 * step_ramp(i, 1041.0))) for i in range(60))
    declared = [c for c in (dec.update(w, cs.change_point) for w in feed) if c]
    assert [c.kind for c in declared] == ["spoofing_declared"] and not declared[0].immediate
    c = declared[0]
    assert c.measures == ("course",) and c.onset_source == "cusum" and c.onset_time_s is not None
    assert abs(c.onset_time_s - 1041.0) <= 1.0 and c.onset_index == 20
    first_vote = 1000.0 + 2 * min(i for i in range(60) if 5 * ramp(i, 1041.0) > P.thresholds["course"])
    assert first_vote < 1041.0 - 2.0  # where the votes would have put it


def test_each_straight_run_pays_the_run_allowance_on_its_first_step():
    """Along contiguous steps GPS error telescopes (a run adds its last fix's error less its first's),
    but each run starts from a fresh fix: one step a run between bends, the white part of GPS error
    (0.2 m a fix) added up like a random walk, and a clean corridor at 47 m with a bend every 47 m
    (clean-point-00055) reached 3.0 m. A run's first step pays `allowance_run_m` besides."""
    p = dataclasses.replace(P, course_offset_deg=0.0)
    across = STEP_M * math.sin(math.radians(2.0))
    step_allowance = math.radians(p.course_allowance_deg) * STEP_M + p.course_allowance_mps * 2.0
    run, apart = CourseSpeed(p), CourseSpeed(p)
    for i in range(10):
        along = run.update(window(i, course=2.0)).measures["course_cusum"]  # steps end to end
        alone = apart.update(window(2 * i, course=2.0)).measures["course_cusum"]  # a step apart
    assert along == pytest.approx(10 * (across - step_allowance) - p.course_allowance_run_m)
    assert alone == pytest.approx(10 * (across - step_allowance - p.course_allowance_run_m))


def test_a_small_redirections_onset_is_fitted_where_it_began_not_where_the_sum_last_left_zero():
    """The campaign's point flight redirection-1-point-002 (a 1 deg redirection on a line at 6.6 m/s,
    declared by course_cusum 41 s after its onset): the step CUSUM's sum had left zero at the onset,
    but the fit of the steps alone from there (and 9 before), the later of it and the windows' fit,
    put the onset 33.7 s late. One fit to both, over the kept history, every sample measured against
    the same reference, puts it within 2 s."""
    flight = next(f for f in Plan(45, 6, 0.2, 1).flights("", ()) if f.flight_id == "redirection-1-point-002")
    kfs, start, _ = point_keyframes(flight, scenario(flight))
    assert flight.attack is not None
    onset = start + flight.attack.onset_s
    declared = [
        o.change
        for o in detect_flight(kfs, config_params(None))
        if o.change is not None and o.change.kind == "spoofing_declared"
    ]
    assert declared and declared[0].measures == ("course_cusum",)
    assert declared[0].onset_time_s is not None and abs(declared[0].onset_time_s - onset) <= 2.0


# the campaign's goal flight "x1.05 velocity on a line" (goal-velocity-1.05-line-point-005: 100 m up,
# 10 m/s, the GPS latency 0.05 s off): (condition, seed, onset after the start)
LINE_X105 = (
    Condition("line", 100.0, 10.0, 119.0, 267.8, 1400.0, 0.0, 0.0, 272966, False, 1.926, 0.154, False, False),
    171600,
    87.8,
)


def test_a_x1_05_velocity_spoof_on_a_line_is_declared_within_a_keyframe_of_10_s():
    """Summed over each window's news step in metres, x1.05 at 10 m/s adds 0.5 m a second less its
    allowance; fed each window's newer half in log (each step in (k-1)/2 windows, 0.03 allowed a
    window against 0.049), it took 22.8 s at the median on the campaign's goal flights. This one is
    declared after 10.1 s under the shipped allowance (the issue's goal is 10 s: docs/beyond.md, Speed,
    for the trade against the recorded VTOL's clean margin), within a keyframe (2 s) of it."""
    condition, seed, onset = LINE_X105
    attack = Attack("velocity", 1.05, onset)
    flight = CampaignFlight("goal", False, condition, attack, seed, "", ())
    sc = scenario(flight)
    kfs = keyframes_from_motion(sc, NoiseModel(), seed=seed, gps_lag_s=condition.gps_latency_s - 0.1)
    outs = detect_flight(kfs, P)
    decl = [o for o in outs if o.change is not None and o.change.kind == "spoofing_declared"]
    t_onset = float(sc["start_unix_s"]) + onset
    assert decl and decl[0].window is not None and decl[0].change is not None
    assert 0.0 < decl[0].window.end_time_s - t_onset <= 12.0
    assert decl[0].change.measures == ("speed_cusum",)
    assert decl[0].change.onset_time_s is not None and abs(decl[0].change.onset_time_s - t_onset) <= 2.0
    clean = [
        o.window.measures.get("speed_cusum", 0.0) for o in outs if o.window and o.window.end_time_s < t_onset
    ]
    assert max(clean) < 0.6 * P.thresholds["speed_cusum"]  # and its clean part well under
