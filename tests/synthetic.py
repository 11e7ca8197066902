"""Helpers shared by tests: rendered synthetic flights run through VO, cached per session."""

from __future__ import annotations

import cmath
import itertools
import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.config.build import shipped_settings
from vospoof_companion.sim.ground import make_ground
from vospoof_companion.sim.motion import Leg, Motion, simulate_motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.synthetic_source import SyntheticSource, true_step
from vospoof_companion.vo.odometry import KeyframeStep, TrackResult, VisualOdometry

INTR = Intrinsics.nominal(640, 480)


@dataclass(frozen=True)
class VoRun:
    motion: Motion
    results: tuple[TrackResult, ...]

    @property
    def keyframes(self) -> list[KeyframeStep]:
        return [r.keyframe for r in self.results if r.keyframe is not None]

    def step_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """Heading error (deg) and step-length error (%) of every judged (non-degraded) keyframe step."""
        heading, length = [], []
        kfs = self.keyframes
        for prev, kf in itertools.pairwise(kfs):
            if kf.step is None or kf.step.quality.degraded:
                continue
            truth = true_step(self.motion, prev.time_s, kf.time_s)
            if abs(truth) < 0.05:
                continue  # turning on the spot: no direction to speak of
            heading.append(math.degrees(cmath.phase(kf.step.translation / truth)))
            length.append((abs(kf.step.translation) / abs(truth) - 1) * 100)
        return np.array(heading), np.array(length)


def run_vo(
    motion: Motion, stabilized: bool, compensate: bool = True, water=(), duration_s=None, seed: int = 3
) -> VoRun:
    return run_vos(motion, stabilized, (compensate,), water, duration_s, seed)[0]


def run_vos(
    motion: Motion, stabilized: bool, compensate: tuple[bool, ...], water=(), duration_s=None, seed: int = 3
) -> tuple[VoRun, ...]:
    """One VO run per entry of `compensate`, all tracking the same frames, each frame rendered once:
    rendering is nine tenths of a run's time, and whether VO compensates roll and pitch changes nothing
    the camera sees."""
    e0, e1 = motion.east.min() - 80, motion.east.max() + 80
    n0, n1 = motion.north.min() - 80, motion.north.max() + 80
    ground = make_ground((e0, e1), (n0, n1), seed=seed, water=water)
    cam = SyntheticCamera(ground, INTR, stabilized=stabilized, noise_sigma=2.0, seed=seed)
    src = SyntheticSource(cam, motion, fps=10.0, duration_s=duration_s)
    vos = [VisualOdometry(INTR, shipped_settings().vo, stabilized=stabilized or not c) for c in compensate]
    results: list[list[TrackResult]] = [[] for _ in vos]
    for f in src.frames():
        attitude = src.attitude(f.time_s)
        for vo, out in zip(vos, results, strict=True):
            out.append(vo.track(f.image, f.time_s, attitude))
    return tuple(VoRun(motion, tuple(r)) for r in results)


T0 = 1.8e9


def straight_flight(stabilized: bool, sway_deg: float, compensate: bool = True) -> VoRun:
    """60 m above ground, 10 m/s, 45 s: an east-north-east line."""
    return _straight_flights(stabilized, sway_deg)[compensate or stabilized]


@cache
def _straight_flights(stabilized: bool, sway_deg: float) -> dict[bool, VoRun]:
    """`straight_flight`'s runs by `compensate`: a strapdown camera's frames tracked with and without
    roll/pitch compensation from one rendering (a gimbal's need none: one run)."""
    m = simulate_motion([Leg(400, 200, 10.0)], agl=60.0, t0=T0, sway_deg=sway_deg, seed=4)
    both = (True,) if stabilized else (True, False)
    return dict(zip(both, run_vos(m, stabilized, both, duration_s=45), strict=True))


WATER = ((120.0, -200.0), (220.0, -200.0), (220.0, 300.0), (120.0, 300.0))


@cache
def water_flight() -> VoRun:
    """Due east over a 100 m wide lake."""
    m = simulate_motion([Leg(420, 0, 10.0)], agl=60.0, t0=T0, seed=5)
    return run_vo(m, stabilized=True, water=(WATER,))
