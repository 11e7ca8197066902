"""A mirrored camera (a flip setting, a mirror in the optical path) on a clean orbit: the pipeline
compares the image's sense of rotation with the compass, as `check` does (`pipeline/rotation.py`), says
so (`camera_mirrored`) and judges nothing, instead of declaring spoofing. A simulated orbit, its video
flipped frame by frame, replayed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from vospoof_companion.camera.files import VideoFileSource, VideoWriter
from vospoof_companion.config.loader import load_config
from vospoof_companion.cvcompat import cv2
from vospoof_companion.daemon.ground_station import event_text
from vospoof_companion.pipeline.events import CameraMirrored, Event
from vospoof_companion.pipeline.rotation import Sense, rotation_sense
from vospoof_companion.replay.replay import replay, summary
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate


@pytest.fixture(scope="module")
def orbit(tmp_path_factory) -> Path:
    sc = load_scenario("orbit", {"camera.width": 320, "camera.height": 240, "camera.fps": 5.0})
    sc["flight"]["legs"] = sc["flight"]["legs"][:24]  # one turn
    return simulate(sc, tmp_path_factory.mktemp("orbit") / "o").out_dir


def mirrored(flight: Path, out: Path) -> Path:
    src = VideoFileSource(flight / "camera.avi")
    video = out / "mirrored.avi"
    w = VideoWriter(video, 320, 240, 5.0)
    for fr in src.frames():
        w.write(cv2().flip(fr.image, 1), fr.time_s)
    w.close()
    src.close()
    return video


def test_the_sense_of_rotation_is_judged_once_and_alike_for_check_and_the_pipeline():
    assert rotation_sense(-30.0, 10.0) is None  # the compass turned too little to tell
    assert rotation_sense(-30.0, 30.0) is Sense.FOLLOWS
    assert rotation_sense(30.0, 30.0) is Sense.MIRRORED
    assert rotation_sense(2.0, 30.0) is Sense.HELD


def test_a_mirrored_camera_on_a_clean_orbit_is_said_and_not_judged(orbit, tmp_path):
    cfg = load_config(orbit / "replay.yaml")
    r = replay(
        orbit / "flight.tlog",
        cfg,
        tmp_path / "out",
        video=mirrored(orbit, tmp_path),
        show_progress=False,
        plots=False,
    )
    assert r.declarations == [], summary(r)
    said = [e for e in r.events if isinstance(e.payload, CameraMirrored)]
    assert len(said) == 1 and said[0].payload.image_deg * said[0].payload.compass_deg > 0
    after = [w for w in r.windows if w.start_time_s >= said[0].time_s]
    assert after and not any(w.judged for w in after)
    assert "camera_mirrored" in summary(r)
    lines = [json.loads(x) for x in (tmp_path / "out" / "events.jsonl").read_text().splitlines()]
    assert [e["type"] for e in lines].count("camera_mirrored") == 1
    line = event_text(said[0])
    assert line is not None and "camera mirrored" in line.text  # what the live daemon says


def test_the_same_orbit_unmirrored_is_judged(orbit, tmp_path):
    cfg = load_config(orbit / "replay.yaml")
    r = replay(
        orbit / "flight.tlog",
        cfg,
        tmp_path / "out",
        video=orbit / "camera.avi",
        show_progress=False,
        plots=False,
    )
    assert r.declarations == [] and not any(isinstance(e.payload, CameraMirrored) for e in r.events)
    assert any(w.judged for w in r.windows)


def test_the_ground_station_hears_why_nothing_is_judged():
    line = event_text(Event(1.0, None, None, CameraMirrored(40.0, 42.0)))
    assert line is not None and "not judging" in line.text
