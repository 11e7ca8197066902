"""The camera clock against the telemetry's, from the camera's rotation against ATTITUDE yaw."""

import json
import math
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from vospoof_companion.camera.files import (
    VideoFileSource,
    default_times_path,
    read_times_csv,
    write_times_csv,
)
from vospoof_companion.camera.frames import Frame
from vospoof_companion.config import load_config
from vospoof_companion.config.build import settings
from vospoof_companion.pipeline.clock import ClockOffsetEstimator
from vospoof_companion.pipeline.events import ClockAligned
from vospoof_companion.pipeline.pipeline import Pipeline
from vospoof_companion.replay.clock_align import align, estimate_clock_offset
from vospoof_companion.replay.log_data import load_log
from vospoof_companion.replay.render_video import render_camera
from vospoof_companion.replay.replay import replay
from vospoof_companion.vo.odometry import KeyframeStep, TrackedFrame, TrackResult, VisualOdometry

from shared_logs import SHARED, first_seconds, needs_shared

OFFSETS = (-3.0, -1.24, 0.0, 0.7, 3.0)  # camera clock minus telemetry clock, seconds
VIDEO_OFFSETS = (-3.0, 0.7, 3.0)  # through the video: both ends of the range and a fraction between
SITL = SHARED / "sitl"


TURNS = ((10.0, 90.0), (27.0, 90.0), (51.0, -90.0), (62.0, -45.0), (90.0, 120.0), (104.0, 90.0))


def yaw_profile(t: np.ndarray, turns=TURNS) -> np.ndarray:
    """Straight legs of different lengths and turns of 4 s, unwrapped (the compass wraps it)."""
    return 350.0 + np.sum([angle * np.clip((t - start) / 4.0, 0.0, 1.0) for start, angle in turns], axis=0)


@pytest.mark.realtime
@pytest.mark.parametrize("skew", OFFSETS)
def test_the_offset_is_found_from_headings_alone(skew):
    rng = np.random.default_rng(1)
    est = ClockOffsetEstimator()
    for t in np.arange(0.0, 120.0, 0.04):  # ATTITUDE at 25 Hz on the telemetry's clock
        est.add_attitude(float(t), float(yaw_profile(np.array(t))) % 360.0)
    chain_start = 0.0
    for i, t in enumerate(np.arange(0.0, 120.0, 0.1)):  # frames at 10 Hz, stamped by the camera's clock
        chain = i // 400  # VO restarts twice: each chain has a heading constant of its own
        if i % 400 == 0:
            chain_start = float(yaw_profile(np.array(t)))
        yaw = float(yaw_profile(np.array(t))) - chain_start + rng.normal(0, 0.05)
        heading = -math.radians(yaw)  # VO turns counter-clockwise positive
        est.add_frame(float(t) + skew, heading, chain)
    c = est.estimate()
    assert c.observable and c.turn_deg > 400
    assert c.offset_s == pytest.approx(-skew, abs=0.005)
    # its uncertainty (the cost curve's valley, pipeline/timing.py) covers its error, and is a few ms
    assert abs(c.offset_s + skew) <= c.uncertainty_s <= 0.005


def test_turns_that_repeat_are_ambiguous_and_said_so():
    """A lawn-mower whose turns come every 20 s alike: offsets 20 s apart fit the same."""
    every_20_s = tuple((10.0 + 20.0 * i, 90.0) for i in range(6))
    est = ClockOffsetEstimator()
    for t in np.arange(0.0, 120.0, 0.04):
        est.add_attitude(float(t), float(yaw_profile(np.array(t), every_20_s)) % 360.0)
    for t in np.arange(0.0, 120.0, 0.1):
        est.add_frame(float(t) + 3.0, -math.radians(float(yaw_profile(np.array(t), every_20_s))), 0)
    c = est.estimate()
    assert not c.observable and c.offset_s == 0.0 and "turns repeat" in c.why


def test_a_straight_flight_cannot_tell_and_says_why():
    est = ClockOffsetEstimator()
    for t in np.arange(0.0, 60.0, 0.04):
        est.add_attitude(float(t), 10.0)
    for t in np.arange(0.0, 60.0, 0.1):
        est.add_frame(float(t), 0.0, 0)
    c = est.estimate()
    assert not c.observable and c.offset_s == 0.0 and "turned 0 deg" in c.why


def restamped(flight, into: Path, skew: float) -> Path:
    """A copy of the flight's video with its frames stamped `skew` seconds late (a companion's clock)."""
    video = into / "camera.avi"
    shutil.copy(flight.video, video)
    times = read_times_csv(default_times_path(flight.video))
    write_times_csv(default_times_path(video), [t + skew for t in times])
    return video


@pytest.mark.realtime
@pytest.mark.parametrize("skew", VIDEO_OFFSETS)
def test_the_offset_is_found_on_a_simulated_flight_within_30_ms(survey, tmp_path, skew):
    """The video really goes through OpenCV and VO; its frames restamped `skew` seconds off."""
    video = restamped(survey, tmp_path, skew)
    s = settings(load_config(survey.out_dir / "replay.yaml"))
    data = load_log(survey.tlog)
    src = VideoFileSource(video)
    try:
        c = estimate_clock_offset(src.frames(), (a for _, a in data.attitude), s.intrinsics, s.vo)
    finally:
        src.close()
    assert c.observable, c.why
    assert c.offset_s == pytest.approx(-skew, abs=0.03)


@pytest.mark.realtime
def test_replay_aligns_a_skewed_camera_and_stays_silent(survey, tmp_path_factory):
    """Frames stamped 1.24 s late (a companion's clock): estimated, reported, applied; forcing 0
    instead shows what the alignment is for. (The survey's frames restamped: the simulator's
    camera.clock_offset_s stamps the same frames so.)"""
    flight = survey
    video = restamped(survey, tmp_path_factory.mktemp("skewed"), 1.24)
    cfg = load_config(flight.out_dir / "replay.yaml")
    r = replay(flight.tlog, cfg, tmp_path_factory.mktemp("r"), video=video, show_progress=False, plots=False)
    assert r.clock is not None and r.clock.payload.observable
    assert r.clock.payload.offset_s == pytest.approx(-1.24, abs=0.03)
    assert r.declarations == []
    lines = (r.out_dir / "events.jsonl").read_text().splitlines()
    assert '"type": "clock_offset_estimated"' in lines[0]
    forced = load_config(flight.out_dir / "replay.yaml", {"camera.clock_offset_s": 0.0})
    r0 = replay(
        flight.tlog,
        forced,
        tmp_path_factory.mktemp("r0"),
        video=video,
        show_progress=False,
        plots=False,
    )
    assert r0.clock is not None and isinstance(r0.clock.payload, ClockAligned)
    assert r0.clock.payload.source == "configured"
    assert r0.declarations, "unaligned frames 1.24 s late should look like spoofing at the turns"


def test_replay_decodes_and_tracks_each_frame_once(survey, tmp_path, monkeypatch):
    """The clock alignment's tracks are the detection's (a stabilized camera): one pass over the video."""
    reads: Counter[Path] = Counter()
    tracks: Counter[str] = Counter()
    read, track = VideoFileSource._read, VisualOdometry.track

    def counted_read(self, *a):
        reads[self.path] += 1
        return read(self, *a)

    def counted_track(self, *a, **kw):
        tracks["vo"] += 1
        return track(self, *a, **kw)

    monkeypatch.setattr(VideoFileSource, "_read", counted_read)
    monkeypatch.setattr(VisualOdometry, "track", counted_track)
    cfg = load_config(survey.out_dir / "replay.yaml")
    r = replay(survey.tlog, cfg, tmp_path, video=survey.video, show_progress=False, plots=False)
    assert r.clock is not None and r.clock.payload.observable and r.windows
    assert r.frames > 100
    assert reads[survey.video] == r.frames + 1  # and the read that finds the end
    assert tracks["vo"] == r.frames


def test_a_strapdown_camera_is_decoded_once_unless_it_turns_too_little_to_hold(survey):
    """A strapdown camera's frames seen while aligning are held for the pipeline to track with the
    attitude; past `max_held_bytes` the video is read again instead: the same offset, the same frames."""
    s = settings(load_config(survey.out_dir / "replay.yaml"))
    data = load_log(survey.tlog)
    results = []
    for held in (10**9, 0):
        sources: list[VideoFileSource] = []

        def read(sources=sources):
            sources.append(VideoFileSource(survey.video))
            return sources[-1].frames()

        a = align(read(), (a for _, a in data.attitude), s.intrinsics, s.vo, False, read, max_held_bytes=held)
        frames = [(f.index, f.time_s) for f in a.frames if isinstance(f, Frame)]  # images not kept
        for src in sources:
            src.close()
        results.append((a.clock, frames, len(sources)))
    (held_clock, held_frames, held_reads), (cut_clock, cut_frames, cut_reads) = results
    assert held_clock.observable and held_clock == cut_clock
    assert (
        held_frames
        == cut_frames
        == [(i, t) for i, t in enumerate(read_times_csv(default_times_path(survey.video)))]
    )
    assert (held_reads, cut_reads) == (1, 2)


def test_tracked_frames_shift_with_their_keyframes_and_only_for_a_stabilized_camera():
    kf = KeyframeStep(3, 10.0, None)
    f = TrackedFrame(TrackResult(3, 10.0, 50, 0.9, "", kf)).shifted(-1.5)
    assert f.time_s == 8.5 and f.result.keyframe is not None and f.result.keyframe.time_s == 8.5
    s = settings(load_config(None, {"camera.stabilized": False}))
    p = Pipeline(s.intrinsics, s.detector, s.vo, s.pipeline)
    with pytest.raises(ValueError, match="strapdown"):
        p.add(f, 8.5)


def sitl_with_recorded_camera(tlog: Path, tmp: Path, **overrides: object):
    """A SITL flight as a companion would bring it home: the camera (rendered along SIMSTATE) stamped
    on the recording machine's clock, 1-2 s off the autopilot's SYSTEM_TIME; no clock offset given."""
    cfg = load_config(None, {"camera.width": 320, "camera.height": 240, **overrides})
    video = render_camera(tlog, cfg, tmp / "cam")
    assert video.truth == "simstate" and video.clock == "record"
    r = replay(
        tlog, load_config(video.config), tmp / "replay", video=video.video, show_progress=False, plots=False
    )
    assert r.clock is not None and r.clock.payload.observable and r.clock.payload.source == "estimated"
    return r


@pytest.mark.realtime
@needs_shared
def test_sitl_clean_square_on_the_record_clock_is_silent(tmp_path):
    r = sitl_with_recorded_camera(SITL / "copter_square_clean.tlog", tmp_path, **{"camera.fps": 5.0})
    assert -2.0 < r.clock.payload.offset_s < -1.1  # SYSTEM_TIME runs behind the recorder's clock
    assert r.status == "ok" and r.windows and r.declarations == []


@pytest.mark.realtime
@needs_shared
def test_sitl_gps_jump_on_the_record_clock_is_declared_within_3_s(tmp_path):
    events = json.loads((SITL / "copter_square_gps_jump50m_east.tlog.events.json").read_text())["events"]
    jump_rx = next(e["t_wall"] for e in events if e["event"] == "glitch_ramp_start")  # recorder's clock
    # to the end of the glitch and the corner after it (112 s of its 228 s): two turns before, one after
    tlog = first_seconds(SITL / "copter_square_gps_jump50m_east.tlog", 112.0, tmp_path / "jump.tlog")
    r = sitl_with_recorded_camera(tlog, tmp_path)
    jump = r.data.timebase.to_unix(jump_rx)  # on the telemetry's time base, where the verdicts are
    assert r.declarations
    assert jump <= r.declarations[0].time_s <= jump + 3.0


def test_the_live_time_base_keeps_the_windows_fastest_arrival_in_constant_time():
    """The offset is the smallest reception delay of the last `window_s`, as a scan of the window gives,
    also across a reboot (the autopilot's boot time going back starts the window again)."""
    import random

    from vospoof_companion.mavlink.timebase import LiveTimeBase

    rng = random.Random(3)
    tb, window = LiveTimeBase(window_s=5.0), list[tuple[float, float]]()
    rx, boot = 0.0, 100.0
    for i in range(3000):
        rx, boot = rx + rng.uniform(0.001, 0.05), boot + rng.uniform(0.001, 0.05)
        if i == 1500:
            boot = 1.0
        if window and boot + 1.0 < window[-1][0] - window[-1][1]:
            window.clear()
        window = [w for w in [*window, (rx, rx - boot)] if w[0] >= rx - 5.0]
        tb.observe(rx, boot)
        assert tb.offset_s == min(d for _, d in window)
