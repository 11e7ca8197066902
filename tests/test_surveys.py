"""Course and speed where windows are longer than the legs: surveys at 120 m whose 150-250 m legs are
shorter than a k = 9 window, orbits and corridors with bends, with the shipped defaults.

Most cases fly the scenario files' true motion without images (`keyframes_from_motion`: seconds
each); one survey goes the whole way (simulated video, VO, the replay pipeline). The sweep over seeds
and ground textures on video is `benchmarks/beyond.py`."""

import dataclasses

import numpy as np
import pytest
from vospoof_companion.config import load_config
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.params import shipped
from vospoof_companion.detection.window import judge_window, to_arrays
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_motion, keyframes_from_scenario
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

ATTACKS = {
    "redirection 3 deg": ("survey_redirection", {"spoof.rotation_deg": 3.0}),
    "redirection 5 deg": ("survey_redirection", {}),
    "velocity x1.1": ("survey_velocity", {}),
}
SEEDS = (1, 2, 3)
DEADLINE_S = 15.0
ONSET_S = 2.5  # about a keyframe at 120 m


def flight(name, seed, overrides=None):
    sc = load_scenario(name, {**(overrides or {}), "seed": seed})
    onset = sc["spoof"]["onset_s"]
    kfs = keyframes_from_motion(sc, seed=seed)
    return kfs, None if onset is None else float(sc["start_unix_s"]) + onset


def declarations(kfs):
    return [o for o in detect_flight(kfs) if o.change and o.change.kind == "spoofing_declared"]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("attack", list(ATTACKS))
def test_survey_attacks_are_declared_within_15_s_of_the_onset(attack, seed):
    kfs, onset = flight(*ATTACKS[attack][:1], seed, ATTACKS[attack][1])
    decl = declarations(kfs)
    assert decl, "not declared"
    first = decl[0]
    assert onset <= first.window.end_time_s <= onset + DEADLINE_S  # known within 15 s, never before
    assert first.change is not None and set(first.change.measures) & {
        "course",
        "course_cusum",
        "speed",
        "speed_cusum",
    }
    # the onset reported is within about a keyframe (2.3 s here) of the true one
    assert first.change.onset_time_s is not None and abs(first.change.onset_time_s - onset) <= ONSET_S


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", ["survey_mapping", "orbit", "corridor"])
def test_clean_surveys_orbits_and_corridors_make_no_declaration(name, seed):
    kfs, _ = flight(name, seed)
    outs = detect_flight(kfs)
    ws = [o.window for o in outs if o.window is not None]
    assert sum(w.judged for w in ws) > 0.8 * len(outs)
    assert declarations(kfs) == []
    p = shipped()
    for m in ("course_cusum", "speed_cusum"):  # and with margin: under 60 % of the thresholds
        assert max(w.measures.get(m, 0.0) for w in ws) < 0.6 * p.thresholds[m]


def test_windows_holding_a_turn_judge_course_on_their_straight_legs():
    kfs, _ = flight("survey_mapping", 1)
    ws = [o.window for o in detect_flight(kfs) if o.window is not None and o.window.judged]
    turning = [w for w in ws if (w.track_turn_deg or 0.0) > 60.0]
    assert len(turning) > 0.6 * len(ws)  # a survey at 120 m: most windows hold a corner (or two)...
    judged = [w for w in turning if "course" in w.measures]
    assert len(judged) > 0.25 * len(turning)  # ...and those with a long enough leg judge course on it
    assert sum("course" in w.measures for w in ws) > 1.5 * sum((w.track_turn_deg or 0.0) <= 30.0 for w in ws)
    # both learned; course once its 600 m of straight track is in, which a survey's short straight
    # runs take longer to fly than the 30 s the speed reference needs
    learned = {k for o in detect_flight(kfs) if o.learned for k in o.learned}
    assert learned == {"course_offset_deg", "speed_log_scale"}


def test_the_onset_of_a_cusum_declaration_is_its_change_point():
    kfs, onset = flight("survey_redirection", 1, {"spoof.rotation_deg": 3.0})
    first = declarations(kfs)[0].change
    assert first is not None and first.onset_source == "cusum" and first.onset_time_s is not None
    # the change point fitted to the CUSUM's windows, not the first of them to pass the allowance
    # (that was 5-7.5 s early here); its lower bound is where camera_nav rebases
    assert abs(first.onset_time_s - onset) <= ONSET_S
    assert first.onset_earliest_s is not None and first.onset_earliest_s <= first.onset_time_s


@pytest.fixture(scope="module")
def video_survey(tmp_path_factory):
    """The 3 deg survey redirection through the whole pipeline (320x240 video to keep it short), flown
    to its tenth waypoint: 23 s past the onset (declared 7.8 s after it), beyond the 15 s deadline, so
    that a late declaration is one seen late or none. (At 5 frames a second it is declared 24 s late.)"""
    out = tmp_path_factory.mktemp("survey")
    legs = load_scenario("survey_redirection")["flight"]["legs"][:10]
    sc = load_scenario(
        "survey_redirection",
        {"spoof.rotation_deg": 3.0, "camera.width": 320, "camera.height": 240, "flight.legs": legs},
    )
    f = simulate(sc, out / "sim")
    r = replay(
        f.tlog,
        load_config(f.out_dir / "replay.yaml"),
        out / "replay",
        video=f.video,
        show_progress=False,
        plots=False,
    )
    return f, r


@pytest.mark.realtime
def test_a_video_survey_redirection_is_declared_within_15_s_and_not_before(video_survey):
    f, r = video_survey
    assert f.onset_unix_s is not None
    declared = [e for e in r.events if e.type == "spoofing_declared"]
    assert declared and f.onset_unix_s <= declared[0].time_s <= f.onset_unix_s + DEADLINE_S
    assert any(e.type == "references_learned" for e in r.events)
    # course's reference waits for 600 m of straight, steady track, which the video survey's short
    # runs (97 m of it in its first 30 s) do not fly: said once, the provisional median meanwhile
    said = [e.payload.reasons for e in r.events if e.type == "references_not_learned"]
    assert len(said) <= 1 and all(set(why) == {"course_offset_deg"} for why in said)
    assert all("m of straight, steady track" in why["course_offset_deg"] for why in said)


@pytest.mark.parametrize("turn_deg", [90.0, -120.0])
def test_a_window_holding_a_corner_measures_course_on_the_legs_either_side(turn_deg):
    h = np.full(9, 30.0)
    h[5:] += turn_deg  # steps 1-4 on one leg, 5-8 on the other
    step = np.full(9, 25.0)
    sc = tr.PointScenario("corner", 9, h + 5.0, step, h, step.copy())  # led 5 deg clockwise of GPS
    w = judge_window(to_arrays(keyframes_from_scenario(sc, NoiseModel.none())), shipped())
    assert w.track_turn_deg == pytest.approx(abs(turn_deg))  # the old rule (< 30 deg) judged nothing here
    # the two steps either side of the corner are not straight; the 3 + 3 beyond it are
    assert w.course_span_m == pytest.approx(6 * 25.0, rel=1e-3)
    assert w.course_offset_deg == pytest.approx(-5.0, abs=0.02)
    stop = keyframes_from_scenario(sc, NoiseModel.none())
    slow = [dataclasses.replace(k, time_s=k.time_s + (1.5 if k.index >= 3 else 0.0)) for k in stop]
    w = judge_window(to_arrays(slow), shipped())  # step 3 takes 4 s instead of 2.5: a stop, not steady
    assert w.course_span_m == pytest.approx(4 * 25.0, rel=1e-3)  # nor the slow step and the one before it


@pytest.mark.parametrize(("turn_at", "news"), [(5, -5.0), (6, None), (7, None)])
def test_the_course_cusum_is_fed_the_second_newest_step_within_a_straight_run(turn_at, news):
    """Each window feeds the course CUSUM one step, its second newest (step 7 of 8): every step is that
    of one window only. It must be straight, and so must the step before it: GPS error telescopes
    along a run of straight steps, where an isolated one (an orbit turning about max_step_turn_deg a
    step) is a step of white GPS noise, which summed over a flight made a random walk of metres."""
    h = np.full(9, 30.0)
    h[turn_at:] += 20.0  # steps 1 .. turn_at-1 on one leg, the rest on the other
    step = np.full(9, 25.0)
    sc = tr.PointScenario("corner", 9, h + 5.0, step, h, step.copy())  # led 5 deg clockwise of GPS
    w = judge_window(to_arrays(keyframes_from_scenario(sc, NoiseModel.none())), shipped())
    if news is None:
        assert w.step_offset_deg is None or w.step_span_m is None
    else:
        assert w.step_offset_deg == pytest.approx(news, abs=0.02)
        assert w.step_span_m == pytest.approx(25.0, rel=1e-3)
        assert w.step_time_s is not None and w.step_time_s[1] - w.step_time_s[0] == pytest.approx(2.5)
