"""Turning flight: each step's heading change on the GPS track against the camera's, judged where the
camera-to-GPS time offset is known (detection/window.py `_turn_excess`, pipeline/timing.py).

Orbits and corridors as keyframe-rate point flights (`sim/trajectories.py`: milliseconds each), the
GPS noise of the simulator; one orbit goes the whole way (video, OpenCV, VO, clock alignment, replay)."""

import dataclasses
import math

import numpy as np
import pytest
from vospoof_companion.bench.campaign import CampaignFlight, Condition
from vospoof_companion.bench.campaign import point_keyframes as bench_points
from vospoof_companion.bench.campaign import scenario as bench_scenario
from vospoof_companion.config import load_config
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.course_speed import TURN_CLIP
from vospoof_companion.detection.params import shipped
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.pipeline.events import ClockAligned, TurnCheck
from vospoof_companion.pipeline.lag import course_latency
from vospoof_companion.pipeline.telemetry import AttitudeSample, GpsSample
from vospoof_companion.pipeline.timing import OffsetKnown, TimingStatus, clock_known, valley_half_width
from vospoof_companion.replay.replay import replay, summary, turn_check_line
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.gps_noise import gauss_markov_noise
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_motion, keyframes_from_scenario
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate, true_motion

P = shipped()
# the turn check alone declares: what it catches is not caught by the paper's measures or course
TURN_ONLY = shipped(declare_measures=("turn",), declare_immediate=("turn_cusum",))
SEEDS = (1, 2, 3)
KNOWN = 0.005  # seconds: the camera clock's estimate on the simulated flights, with the latency configured


def keyframes(sc, seed, timing_s=KNOWN):
    kfs = keyframes_from_scenario(sc, NoiseModel(), seed=seed, agl_m=100.0)
    return [dataclasses.replace(k, timing_s=timing_s) for k in kfs]


def windows(kfs, p=P):
    return [o.window for o in detect_flight(kfs, p) if o.window]


def declarations(kfs, p=P):
    return [o.change for o in detect_flight(kfs, p) if o.change and o.change.kind == "spoofing_declared"]


def excess_after_onset(sc, seed, timing_s=KNOWN):
    """The mean turn excess of the windows wholly after the onset (the clean flight: all of them)."""
    k = P.window
    ws = [w for w in windows(keyframes(sc, seed, timing_s)) if w.center_index - k // 2 >= sc.onset]
    values = [w.turn_excess_deg for w in ws if w.turn_excess_deg is not None]
    return float(np.mean(values)) if values else None


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("make", [tr.orbit, tr.corridor])
def test_turn_is_about_zero_on_clean_turning_flights_with_the_timing_known(make, seed):
    ws = windows(keyframes(make(1.0, onset=0), seed))
    values = [w.turn_excess_deg for w in ws if w.turn_excess_deg is not None]
    assert len(values) > 0.8 * len(ws)  # turns are judged: the time offset is known
    # no bias, so nothing to learn: the corridor's 26 bends average its GPS noise (about 1.5 deg a turn)
    # to 0.3 deg (one standard deviation over 20 seeds); an orbit's excesses telescope to ~0
    assert abs(np.mean(values)) < 1.0
    assert max(w.measures.get("turn", 0.0) for w in ws) < P.thresholds["turn"]


@pytest.mark.parametrize("make,turn_deg", [(tr.orbit, 12.0), (tr.corridor, 24.4)])
def test_turn_grows_with_the_exaggeration(make, turn_deg):
    """GPS turn = true turn x ratio: the excess is (ratio - 1) x the turn, signed (a shrunk turn is
    negative), whichever way the turns go (the corridor's alternate); `turn_deg` is the mean |turn|
    of a turning pair."""
    for ratio in (0.9, 1.05, 1.1, 1.2):
        got = np.mean([excess_after_onset(make(ratio), s) for s in SEEDS])
        assert got == pytest.approx((ratio - 1.0) * turn_deg, abs=0.25 + 0.15 * abs(ratio - 1.0) * turn_deg)


@pytest.mark.parametrize("timing_s", [None, 0.05])
def test_turn_abstains_when_the_time_offset_is_not_known_to_30_ms(timing_s):
    """The window's vote needs the flight-wide bound; so does the turn CUSUM, pair by pair, where the
    bound is unknown (None never means "judge everything") or the per-pair gate is off."""
    kfs = keyframes(tr.orbit(1.2), 1, timing_s)
    ws = windows(kfs)
    assert all(w.turn_excess_deg is None and "turn" not in w.measures for w in ws)
    off = dataclasses.replace(P, turn_max_timing_share=0.0)
    assert all("turn_cusum" not in c.measures for c in declarations(kfs, off))
    if timing_s is None:
        assert all(w.turn_pair_deg is None for w in ws)
        assert all("turn_cusum" not in c.measures for c in declarations(kfs))
    assert declarations(keyframes(tr.orbit(1.2), 1), TURN_ONLY)  # the same flight, timing known


ENTRY = 10  # the orbit below flies straight for this many steps, then turns 12 deg a step


def entry_orbit(ratio=1.0, onset=None):
    return tr.turning("entry", np.r_[np.zeros(ENTRY), np.full(70, 12.0)], ratio, onset)


def test_steady_turn_pairs_are_judged_with_a_loose_timing_bound_and_the_entry_is_not():
    """The per-pair timing gate (`window._timing_error_deg`): with the offset known only to 0.1 s, the
    pairs of a steady turn are judged (the offset moves both chords alike), the pairs where the turn
    rate changes are not (the entry's first pair: its chords' rates differ by 3.6 deg/s, 0.36 deg at
    0.1 s, over the 0.15 deg allowed)."""
    kfs = keyframes(entry_orbit(), 1, 0.1)
    judged = {w.newest.index - 1 for w in windows(kfs) if w.turn_pair_deg is not None}  # the news pair
    turning = set(range(ENTRY, len(kfs) - 1))  # the pair into keyframe j turns from j = ENTRY on
    assert ENTRY not in judged  # the entry: its chords' turn rates differ by 3.6 deg/s
    assert judged <= turning and len(judged) > 0.8 * len(turning)
    # at 0.03 s, the flight-wide rule: every turning pair, the entry's too
    timed = {w.newest.index - 1 for w in windows(keyframes(entry_orbit(), 1, 0.03)) if w.turn_pair_deg}
    assert ENTRY in timed and judged < timed


def test_the_timing_gate_lets_the_turn_cusum_declare_an_orbit_exaggerated_with_the_offset_loose():
    """Fails without the gate: an orbit whose GPS turns 1.2 x the camera's from keyframe 30, the offset
    known only to 0.1 s (the latency's search range, say): declared by the turn CUSUM alone."""
    kfs = keyframes(entry_orbit(1.2, onset=30), 1, 0.1)
    decl = declarations(kfs, TURN_ONLY)
    assert decl and "turn_cusum" in decl[0].measures
    assert decl[0].center_index + P.window // 2 >= 30  # known at the window's last keyframe
    assert declarations(keyframes(entry_orbit(), 1, 0.1)) == []  # the clean flight, same bound
    off = dataclasses.replace(TURN_ONLY, turn_max_timing_share=0.0)
    assert not declarations(kfs, off)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("make,ratio", [(tr.orbit, 1.1), (tr.corridor, 1.1), (tr.corridor, 0.9)])
def test_exaggerated_or_shrunk_turns_are_declared_by_the_turn_check(make, ratio, seed):
    sc = make(ratio)
    decl = declarations(keyframes(sc, seed), TURN_ONLY)
    assert decl, "not declared"
    known_at = decl[0].center_index + P.window // 2  # the window's last keyframe: when it is known
    # never before the onset; within 24 keyframes (a minute at 2.5 s) of it: the corridor's bends come
    # every third step and change the heading by 1-4 deg each
    assert sc.onset <= known_at <= sc.onset + 24


@pytest.mark.parametrize("seed", SEEDS)
def test_clean_orbits_and_corridors_make_no_declaration_with_the_turn_check_on(seed):
    assert declarations(keyframes(tr.orbit(1.0, onset=0), seed)) == []
    # the corridor of the scenario file, as VO picks its keyframes (footprint overlap and turns)
    corridor = keyframes_from_motion(load_scenario("corridor_timed", {"seed": seed}), seed=seed)
    assert declarations([dataclasses.replace(k, timing_s=KNOWN) for k in corridor]) == []


def fast_orbit(seed):
    """The campaign's clean-point-00107: a 20 min orbit of 184 m radius at 14 m/s and 110 m, the GPS
    latency configured. Its steps turn about 4.8 deg, just over `max_step_turn_deg`, so the turning
    pairs come one by one between straight ones, and each brings fresh GPS noise."""
    c = Condition(
        "orbit", 110.5, 14.04, 139.8, 1200.0, 183.7, 0.0, 0.0, 317206, False, 0.0, 0.106, True, False
    )
    flight = CampaignFlight("fast-orbit", False, c, None, seed, "", ())
    return bench_points(flight, bench_scenario(flight))[0]


@pytest.mark.parametrize("seed", [742889, 2])
def test_a_clean_fast_orbit_does_not_add_its_gps_noise_up_into_a_declaration(seed):
    """Fed each window's mean excess, the turn CUSUM counted each pair's noise in the k - 2 windows
    holding it: this flight declared 3 times (seed 742889, largest 137 % of the threshold). Fed each
    pair once, in metres, it stays well under its threshold."""
    outs = detect_flight(fast_orbit(seed), P)
    judged = [o.window for o in outs if o.window and o.window.judged]
    assert sum(w.turn_pair_deg is not None for w in judged) > 300  # its turns are judged
    assert max(w.measures.get("turn_cusum", 0.0) for w in judged) < 0.9 * P.thresholds["turn_cusum"]
    assert not [o for o in outs if o.change and o.change.kind == "spoofing_declared"]


def short_step_corridor(seed):
    """The campaign's clean-point-00013: a 20 min corridor of 62 m legs at 12.3 m/s and 116 m, the GPS
    latency configured. Its turning pairs' shorter steps are about 10.8 m (keyframes come closer in
    the bends), where 0.3 deg of allowance is 0.057 m a pair against the same metres of GPS noise as
    at 17-21 m steps."""
    c = Condition(
        "corridor", 115.9, 12.31, 124.3, 1200.0, 62.3, 0.0, 0.0, 882870, False, -2.152, 0.111, True, False
    )
    flight = CampaignFlight("short-steps", False, c, None, seed, "", ())
    return bench_points(flight, bench_scenario(flight))[0]


def test_short_turning_steps_are_charged_the_metres_their_gps_noise_is():
    """Charged the angle alone (0.3 deg x 10.8 m), this clean flight declared (seed 39: 130 % of the
    threshold; 4 of 40 seeds declared). The pair's GPS noise is its chords' end fixes' cross-track
    error, metres whatever the steps' length: charged at least `allowance_pair_m` (0.09 m, the
    angle's at 17 m), it stays under the threshold."""
    kfs = short_step_corridor(39)
    outs = detect_flight(kfs, P)
    judged = [o.window for o in outs if o.window and o.window.judged]
    pairs = [abs(w.turn_pair_m) for w in judged if w.turn_pair_m]
    assert len(pairs) > 500 and float(np.median(pairs)) < 12.0  # its many short turning pairs are judged
    assert max(w.measures.get("turn_cusum", 0.0) for w in judged) < 0.97 * P.thresholds["turn_cusum"]
    assert not [o for o in outs if o.change and o.change.kind == "spoofing_declared"]


def test_the_turn_cusum_is_fed_each_pair_once_between_two_step_chords():
    """A noise-free orbit exaggerated by 10 % from its onset: each window feeds one pair only (its
    second newest), its excess measured between the two-step chords either side, (x_before + 2 x +
    x_after) / 2, which on a steady orbit is 2 x (r - 1) x the camera's turn; in metres, times the
    step. Inside the run the sum grows by that a keyframe less the angle's allowance (the run's was
    paid once), not k - 2 times as fast."""
    sc = tr.orbit(1.1)
    clean = keyframes_from_scenario(sc, NoiseModel.none(), agl_m=100.0)
    kfs = [dataclasses.replace(k, timing_s=0.0) for k in clean]
    ws = [w for w in windows(kfs, TURN_ONLY) if w.judged and w.turn_pair_time_s is not None]
    assert len({w.turn_pair_time_s for w in ws}) == len(ws)  # each pair is one window's
    onset_s = kfs[sc.onset].time_s
    fed = [w for w in ws if w.turn_pair_time_s[0] >= onset_s + 3 * (kfs[1].time_s - kfs[0].time_s)]
    pair = [abs(w.turn_pair_m) * math.sin(math.radians(w.turn_pair_deg)) for w in fed[:4]]
    assert pair[1] == pytest.approx(2 * 0.1 * math.radians(12.0) * abs(fed[1].turn_pair_m), rel=0.1)
    angle = math.radians(P.turn_allowance_deg)
    allowance = [max(angle * abs(w.turn_pair_m), P.turn_allowance_pair_m) for w in fed[1:4]]
    grown = fed[3].measures["turn_cusum"] - fed[0].measures["turn_cusum"]
    clip = P.thresholds["turn_cusum"] * TURN_CLIP
    assert grown == pytest.approx(sum(min(x, clip) for x in pair[1:]) - sum(allowance), abs=0.01)


def test_the_timing_bound_is_the_sum_of_both_parts_and_says_what_is_missing():
    clock, latency = OffsetKnown(0.004, "estimated"), OffsetKnown(0.02, "estimated")
    s = TimingStatus(clock, latency, 0.03)
    assert s.on and s.bound_s == pytest.approx(0.024) and s.why == ""
    loose = TimingStatus(clock, OffsetKnown(0.04, "estimated"), 0.03)
    assert not loose.on and loose.why == "time offset known to 44 ms, 30 ms needed"
    unknown = TimingStatus(clock, OffsetKnown.unknown("being estimated over the first 45 s"), 0.03)
    assert unknown.bound_s is None and "GPS latency" in unknown.why and "45 s" in unknown.why
    configured = ClockAligned(0.3, "configured", True, math.nan, math.nan, "", 0.0)
    assert clock_known(configured) == OffsetKnown(0.0, "configured")
    failed = ClockAligned(0.0, "estimated", False, 20.0, math.nan, "the camera turned 20 deg, 60 needed")
    assert clock_known(failed).uncertainty_s is None and "20 deg" in clock_known(failed).why


def test_the_uncertainty_is_the_cost_valley_within_5_percent_of_the_best():
    offsets = np.arange(-0.1, 0.1001, 0.01)
    costs = 1.0 + 100.0 * (offsets - 0.02) ** 2  # 5 % more at 0.02 +- 0.0224
    assert valley_half_width(offsets, costs, int(np.argmin(costs))) == pytest.approx(0.025)
    assert valley_half_width(offsets, np.ones_like(offsets), 10) == math.inf  # flat: no bound
    # a best at an end of the search (a GPS latency beyond max_s, the cost still falling) is no bound
    falling = np.linspace(5.0, 1.0, len(offsets))
    assert valley_half_width(offsets, falling, len(offsets) - 1) == math.inf
    assert valley_half_width(offsets, falling[::-1], 0) == math.inf


@pytest.mark.realtime
def test_an_orbit_through_video_vo_and_clock_alignment_judges_its_turns(tmp_path):
    """A camera clock 0.7 s off, estimated from the video; the GPS latency configured: the time offset
    is known to a few ms, every window judges turns, the clean orbit stays silent."""
    # one turn of the two (63 s): the clock is estimated, the latency's 45 s trusted period flown; the
    # CUSUM's drift over a long clean orbit is the point flights' (`test_a_clean_fast_orbit_...`)
    one_turn = load_scenario("orbit_clock")["flight"]["legs"][:24]
    sc = load_scenario("orbit_clock", {"camera.width": 320, "camera.height": 240, "flight.legs": one_turn})
    flight = simulate(sc, tmp_path / "sim")
    cfg = load_config(flight.out_dir / "replay.yaml")
    r = replay(flight.tlog, cfg, tmp_path / "replay", video=flight.video, show_progress=False, plots=False)
    assert r.clock is not None and r.clock.payload.offset_s == pytest.approx(0.7, abs=0.01)
    assert abs(r.clock.payload.offset_s - 0.7) <= r.clock.payload.uncertainty_s <= 0.01
    checks = [e.payload for e in r.events if isinstance(e.payload, TurnCheck)]
    assert checks and checks[0].on and (checks[0].bound_s or 1.0) <= 0.03
    judged = [w for w in r.windows if w.judged]
    assert sum("turn" in w.measures for w in judged) > 0.8 * len(judged)
    assert max(w.measures["turn_cusum"] for w in judged) < 0.6 * P.thresholds["turn_cusum"]
    assert r.declarations == []
    assert "turn check: on from" in summary(r)
    # the same flight with the latency left to estimate: on an orbit it cannot be told to 30 ms
    est = replay(
        flight.tlog,
        load_config(flight.out_dir / "replay.yaml", {"gps.estimate_latency.enabled": True}),
        tmp_path / "estimated",
        video=flight.video,
        show_progress=False,
        plots=False,
    )
    off = [e.payload for e in est.events if isinstance(e.payload, TurnCheck)]
    # bound by the latency's search range (0 .. 0.4 s about the shipped 0.1 s) from the start, and by
    # it still after the estimate (the orbit cannot tell the latency): too loose for the window's vote
    assert off and not any(c.on for c in off) and off[0].gps_latency_s == pytest.approx(0.3)
    assert all(c.bound_s is not None and c.bound_s > 0.03 and c.steady_pairs for c in off)
    assert "steady turns judged pair by pair" in turn_check_line(est)
    assert not any("turn" in w.measures for w in est.windows)
    # ... but the steady turn's pairs are judged by the turn CUSUM, and the clean orbit stays clean
    assert sum(w.turn_pair_deg is not None for w in est.windows) > 10
    assert est.declarations == []


# -- the GPS latency from the GPS course against the yaw ------------------------------------------------


def course_inputs(name, latency_s, seed, trusted_s=45.0):
    """A scenario file's first `trusted_s` as the pipeline receives it: 5 Hz fixes with the simulator's
    GPS noise, stamped `latency_s` after the moment they describe, and ATTITUDE yaw at 10 Hz."""
    sc = load_scenario(name, {"seed": seed})
    motion = true_motion(sc)
    t0 = float(motion.time_s[0])
    t = np.arange(t0, t0 + trusted_s, 0.2)
    at = motion.at(t)
    g = at["east"] + 1j * at["north"] + gauss_markov_noise(t, 0.75, 60.0, 0.2, seed)
    lat, lon, _ = LocalTangentPlane(*sc["home"]).to_geodetic(g.real, g.imag)
    gps = [
        GpsSample(float(x + latency_s), float(a), float(b), 600.0, 3)
        for x, a, b in zip(t, lat, lon, strict=True)
    ]
    ta = np.arange(t0, t0 + trusted_s + 1.0, 0.1)
    attitude = [
        AttitudeSample(float(x), 0.0, 0.0, float(y))
        for x, y in zip(ta, motion.at(ta)["yaw_deg"], strict=True)
    ]
    return gps, attitude


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("latency_s", [0.1, 0.3])
def test_the_gps_latency_is_found_from_the_course_against_the_yaw_where_the_turn_rate_changes(
    latency_s, seed
):
    """The corridor's bends: the GPS course turns as the yaw does, `latency_s` later. Found to within
    15 ms, its uncertainty from the cost curve covering the error (and under 40 ms: not yet the 30 ms
    the turn check needs, with the camera clock's part on top)."""
    gps, attitude = course_inputs("corridor", latency_s, seed)
    c = course_latency(gps, attitude, 0.0, 0.4)
    assert c.latency_s is not None, c.why
    assert abs(c.latency_s - latency_s) <= 0.015 and abs(c.latency_s - latency_s) <= c.uncertainty_s < 0.04


@pytest.mark.parametrize("seed", SEEDS)
def test_a_steady_orbit_cannot_tell_the_latency_from_the_course(seed):
    """In a steady turn a time shift of the course is a constant angle, which the crab angle absorbs:
    only changes of the turn rate tell, and an orbit has one (its entry). Unobservable is said, never a
    wrong latency; and on a straight line the yaw does not turn at all."""
    gps, attitude = course_inputs("orbit", 0.1, seed)
    c = course_latency(gps, attitude, 0.0, 0.4)
    assert c.latency_s is None or abs(c.latency_s - 0.1) <= c.uncertainty_s
    gps, attitude = course_inputs("clean", 0.1, seed)
    line = course_latency(gps, attitude, 0.0, 0.4)
    assert line.latency_s is None and "the yaw turned 0 deg" in line.why


def bend_run_growth(every, signs, straight_deg=0.0, timing_s=0.0):
    """The turn CUSUM's growth a bend on a noise-free flight of 20 m steps with a bend of 20 deg every
        `every` steps (turning as `signs` say, in turn; `straight_deg` the first's way at the vertices
        between), shrunk to
    0.9 from its onset, and whether any straight pair between the bends is offered as a bridge."""
    turns = np.full(60, straight_deg * signs[0])
    at = np.arange(every, 60, every)
    turns[at] = 20.0 * np.resize(np.array(signs, dtype=np.float64), len(at))
    sc = tr.turning("bends", turns, 0.9, onset=12)
    kfs = keyframes_from_scenario(sc, NoiseModel.none(), agl_m=100.0)
    kfs = [dataclasses.replace(k, timing_s=timing_s) for k in kfs]
    ws = [w for w in windows(kfs, TURN_ONLY) if w.judged and w.newest.index >= 24]
    bends_fed = [w for w in ws if w.turn_pair_deg is not None]
    offered = any(w.turn_bridge_deg is not None for w in ws)
    if len(bends_fed) < 2:
        return 0.0, offered
    grown = bends_fed[-1].measures["turn_cusum"] - bends_fed[0].measures["turn_cusum"]
    return grown / (len(bends_fed) - 1), offered


@pytest.mark.parametrize(
    "every,signs,straight_deg,runs",
    [
        (2, [1], 0.0, 0),  # one run through the straight pairs
        (2, [-1], 1.5, 0),  # counter-clockwise, the straight vertices turning a little too
        (3, [1], 0.0, 1),  # two straight pairs apart: a run each
        (2, [1], 3.0, 1),  # straight, but near the limit (4 deg): not a bridge
        (2, [1, -1], 0.0, 2),  # turning the other way from the last run's end chord: its error again
        (3, [1, -1], 0.0, 1),  # ... from a chord of fresh fixes
        (4, [1, -1], 0.0, 1),  # ... from one sharing a fix with it, which cancels
    ],
)
def test_a_bend_is_charged_the_run_errors_it_does_not_share(every, signs, straight_deg, runs):
    """Bends turning one way a straight pair apart are one run: the straight pair is fed too (its
    excess half each bend's: every bend then counts twice, as inside a turn) and charged a pair's
    allowance, no run's. Bends two straight pairs apart (a spoofer could unwind each bend there), or
    apart by a pair turning near the straight limit (its selection is in its noise) each start a run of
    their own, charged a run's allowance. A bend turning the other way starts a run too, but where its
    first chord is the last run's end chord, that chord's error enters both runs with the same sign: it
    is charged twice."""
    grown, offered = bend_run_growth(every, signs, straight_deg)
    assert offered == (straight_deg < 2.0)  # clearly straight pairs between bends carry their excess
    pair = max(math.radians(P.turn_allowance_deg) * 20.0, P.turn_allowance_pair_m)
    # a bend's shrink and a straight vertex's, metres across at 20 m (the bend's pair holds half of
    # each neighbour's)
    bend = 20.0 * math.sin(math.radians(0.1 * (20.0 + straight_deg)))
    if runs == 0:
        assert grown == pytest.approx(2 * bend - 2 * pair, abs=0.01)
    else:
        assert grown == pytest.approx(bend - pair - runs * P.turn_allowance_run_m, abs=0.01)


def test_a_run_goes_through_a_straight_pair_only_where_the_timing_is_known_there():
    """Where the camera-to-GPS offset is known only loosely (the latency being estimated), the bends
    are judged pair by pair or not at all, and no straight pair is a bridge: a spoofer's change of
    the offset must not make a run of two."""
    assert bend_run_growth(2, [1], timing_s=0.0)[1]
    assert not bend_run_growth(2, [1], timing_s=0.3)[1]
