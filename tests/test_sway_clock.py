"""A strapdown camera's clock from the airframe's sway (pipeline/sway_clock.py): its image shifts
against ATTITUDE's roll and pitch, where the heading cannot tell (a straight line, an orbit's steady
turn)."""

import cmath
import math

import numpy as np
import pytest
from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.config import load_config
from vospoof_companion.config.build import settings
from vospoof_companion.detection.types import VoStep
from vospoof_companion.pipeline.clock import ClockOffsetEstimator
from vospoof_companion.pipeline.sway_clock import SwayClockEstimator, tilt_shift
from vospoof_companion.replay.clock_align import align
from vospoof_companion.replay.log_data import load_log
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

GRID = np.arange(-1.0, 101.0, 0.02)
GUSTS = np.cumsum(np.random.default_rng(7).normal(0.0, 1.0, (2, len(GRID))), axis=1)
GUSTS -= np.array([np.convolve(g, np.ones(50) / 50, mode="same") for g in GUSTS])  # a wander of ~1 s


def sway(
    t: np.ndarray, deg: float, short_s: float = 1.11, gusts: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch swayed as the simulator does (sim/motion.py: two sinusoids, of 3 s and `short_s`),
    plus gusts (a wander of about a second, `gusts` of `deg`). The simulator's pair alone repeats
    every 29.97 s, within the 30 s searched."""
    roll = deg * (0.7 * np.sin(2 * np.pi * t / 3.0 + 1.0) + 0.3 * np.sin(2 * np.pi * t / short_s + 2.0))
    pitch = deg * (0.7 * np.sin(2 * np.pi * t / 3.0 + 4.0) + 0.3 * np.sin(2 * np.pi * t / short_s + 0.5))
    wander = [np.interp(t, GRID, g) * gusts * deg for g in GUSTS]
    return roll + wander[0], pitch + wander[1]


def fed(
    skew: float, deg: float, turn_dps: float, noise: float = 3e-4, gusts: float = 0.1
) -> SwayClockEstimator:
    """An orbit (or a line at turn 0) at 5 fps: each frame a keyframe whose step is the apparent motion,
    the ground's plus the tilt's shift, with tracking noise; frames stamped `skew` late."""
    rng = np.random.default_rng(1)
    est = SwayClockEstimator()
    t_att = np.arange(0.0, 100.0, 0.1)
    for t, r, p in zip(t_att, *sway(t_att, deg, gusts=gusts), strict=True):
        est.add_attitude(float(t), float(r), float(p))
    t = np.arange(0.0, 100.0, 0.2)
    frame = np.exp(1j * np.radians(turn_dps) * t)  # the camera's axes in the chain's first frame
    ground = 0.1j * np.cumsum(frame)  # forward at 0.1 heights a frame, turning
    apparent = (
        ground
        + frame * tilt_shift(*sway(t, deg, gusts=gusts))
        + noise * (rng.normal(size=len(t)) + 1j * rng.normal(size=len(t)))
    )
    est.add_frame(float(t[0]) + skew, 0, None, None, True)
    for j in range(1, len(t)):
        step = VoStep((apparent[j] - apparent[j - 1]) / frame[j - 1], cmath.phase(frame[j] / frame[j - 1]))
        est.add_frame(float(t[j]) + skew, 0, step, None, True)
    return est


@pytest.mark.parametrize(("skew", "turn_dps"), [(0.386, 0.0), (-2.5, 2.0), (1.2, -6.0)])
def test_the_sway_tells_the_clock_on_lines_and_orbits(skew, turn_dps):
    c = fed(skew, 2.0, turn_dps).estimate()
    assert c.observable and c.method == "sway", c.why
    assert c.offset_s == pytest.approx(-skew, abs=0.005)
    assert abs(c.offset_s + skew) <= c.uncertainty_s + 0.002 and c.uncertainty_s < 0.02


def test_a_sway_that_repeats_is_told_apart_by_the_heading_where_it_can():
    """The simulator's sway without gusts repeats every 29.97 s: offsets 30 s apart fit alike. Without
    a heading the estimate says so; with one whose turns tell the two apart, it takes the heading's."""
    est = fed(0.386, 2.0, 0.0, gusts=0.0)
    alone = est.estimate()
    assert not alone.observable and "the sway repeats" in alone.why
    heading = ClockOffsetEstimator()
    t = np.arange(0.0, 100.0, 0.1)
    yaw = 30.0 * np.sin(t / 4.0) + 20.0 * np.sin(t / 1.7)  # weaving: no offset but the true one fits
    for ti, y in zip(t, yaw, strict=True):
        heading.add_attitude(float(ti), float(y) % 360.0)
        heading.add_frame(float(ti) + 0.386, -math.radians(float(y)), 0)
    c = est.estimate(heading)
    assert c.observable and c.offset_s == pytest.approx(-0.386, abs=0.005)


def test_a_level_camera_cannot_tell_and_says_why():
    c = fed(0.386, 0.0, 0.0).estimate()
    assert not c.observable and c.offset_s == 0.0 and "the sway explains" in c.why


def test_tilt_shift_is_the_shift_the_tilt_makes():
    """A camera pitched nose-up by a small angle sees the ground below it move to the image's bottom:
    VO reads the camera moved forward by about the angle (in heights); rolled right, to the right."""
    assert tilt_shift(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(1j * math.radians(1.0), rel=1e-3)
    assert tilt_shift(np.array([1.0]), np.array([0.0]))[0] == pytest.approx(-math.radians(1.0), rel=1e-3)


def test_a_swaying_line_s_camera_clock_is_found_where_its_heading_cannot_tell(tmp_path):
    """Rendered and tracked (160x120, 36 s): frames stamped 0.386 s early on a straight line with 2 deg
    of sway. The heading alone (a stabilized camera's estimate) cannot tell; the sway does, to 10 ms.
    Before it, replay took the offset as 0, and the tilt compensation, taking each frame's roll and pitch
    0.39 s off, left metres of VO error: false declarations by SEDCP (docs/beyond.md)."""
    sc = load_scenario(
        "clean",
        {
            "camera.width": 160,
            "camera.height": 120,
            "camera.fps": 5.0,
            "camera.stabilized": False,
            "camera.clock_offset_s": -0.386,
            "flight.sway_deg": 2.0,
            "flight.agl_m": 60.0,
            "flight.speed_mps": 6.0,
            "flight.legs": [[0.0, 200.0]],
            "seed": 3,
        },
    )
    flight = simulate(sc, tmp_path / "line")
    s = settings(load_config(flight.out_dir / "replay.yaml"))
    data = load_log(flight.tlog)
    clocks = []
    for stabilized in (False, True):
        src = VideoFileSource(flight.video)
        try:
            a = align(
                src.frames(), (x for _, x in data.attitude), s.intrinsics, s.vo, stabilized, lambda: iter(())
            )
            clocks.append(a.clock)
        finally:
            src.close()
    strapdown, heading = clocks
    assert not heading.observable and "turned" in heading.why
    assert strapdown.observable and strapdown.method == "sway", strapdown.why
    assert strapdown.offset_s == pytest.approx(0.386, abs=0.01)


def test_a_steady_wobble_repeats_and_is_said_so():
    """One sinusoid of 3 s: offsets a period apart fit alike, so the sway cannot tell (the heading may)."""
    est = SwayClockEstimator()
    t_att = np.arange(0.0, 100.0, 0.1)
    wobble = 2.0 * np.sin(2 * np.pi * t_att / 3.0)
    for t, r in zip(t_att, wobble, strict=True):
        est.add_attitude(float(t), float(r), 0.0)
    t = np.arange(0.0, 100.0, 0.2)
    apparent = 0.1j * np.arange(len(t)) + tilt_shift(2.0 * np.sin(2 * np.pi * t / 3.0), np.zeros(len(t)))
    est.add_frame(0.386, 0, None, None, True)
    for j in range(1, len(t)):
        est.add_frame(float(t[j]) + 0.386, 0, VoStep(apparent[j] - apparent[j - 1]), None, True)
    c = est.estimate()
    assert not c.observable and c.offset_s == 0.0 and "the sway repeats" in c.why


def test_attitude_that_never_covers_the_frames_is_refused_not_raised():
    est = fed(0.386, 2.0, 0.0)
    far = SwayClockEstimator()
    for t, r, p in est._att:
        far.add_attitude(t + 100.0, r, p)  # 100 s away: beyond the +-30 s searched
    far.add_attitude(float("nan"), 1.0, 1.0)  # and a broken sample, skipped
    far._frames = est._frames
    c = far.estimate()
    assert not c.observable and "does not cover" in c.why
