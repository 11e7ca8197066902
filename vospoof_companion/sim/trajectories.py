"""The paper's spoofing scenarios as keyframe-rate point trajectories (no images).

A scenario is two tracks sampled at the keyframes: where the drone really is (what the camera sees)
and what the spoofed GPS reports. Before the onset they coincide. Tracks are built from per-step
headings (degrees clockwise from north) and step lengths, which is how the paper describes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class PointScenario:
    name: str
    onset: int  # first keyframe whose GPS position is fake
    true_heading_deg: FloatArray  # heading of the step into keyframe j (element 0 unused)
    true_step_m: FloatArray
    gps_heading_deg: FloatArray
    gps_step_m: FloatArray

    @property
    def n(self) -> int:
        return len(self.true_step_m)

    def true_track(self) -> ComplexArray:
        return _track(self.true_heading_deg, self.true_step_m)

    def gps_track(self) -> ComplexArray:
        return _track(self.gps_heading_deg, self.gps_step_m)

    def fake(self) -> NDArray[np.bool_]:
        """Keyframes whose GPS position differs from the truth (the paper's "fake GPS positions")."""
        return np.abs(self.gps_track() - self.true_track()) > 1e-6


def _track(heading_deg: FloatArray, step_m: FloatArray) -> ComplexArray:
    h = np.radians(heading_deg)
    steps = step_m * (np.sin(h) + 1j * np.cos(h))  # east + i north
    steps[0] = 0
    return np.cumsum(steps)


def _base(n: int, step_m: float, heading_deg: float) -> tuple[FloatArray, FloatArray]:
    return np.full(n, float(heading_deg)), np.full(n, float(step_m))


def straight(n: int = 66, step_m: float = 25.0, heading_deg: float = 30.0) -> PointScenario:
    """A clean straight flight: GPS and truth coincide."""
    h, s = _base(n, step_m, heading_deg)
    return PointScenario("straight", n, h, s, h.copy(), s.copy())


def redirection(
    angle_deg: float = 20.0, n: int = 66, onset: int = 33, step_m: float = 25.0, heading_deg: float = 30.0
) -> PointScenario:
    """Scenario 1 (Table 3), and the drift set (Fig. 18) with small angles: GPS keeps the planned line
    while the drone is led off it by `angle_deg` from the onset on."""
    h, s = _base(n, step_m, heading_deg)
    th = h.copy()
    th[onset:] += angle_deg
    return PointScenario(f"redirection_{angle_deg:g}deg", onset, th, s, h, s.copy())


def bends(
    n: int = 97,
    onset: int = 33,
    bend_at: tuple[int, ...] = (55, 76),
    bend_deg: tuple[float, ...] = (35.0, -35.0),
    angle_deg: float = 20.0,
    step_m: float = 25.0,
    heading_deg: float = 30.0,
) -> PointScenario:
    """Scenario 2 (Table 4): GPS shows the planned track with bends; the drone flies straight off it."""
    h, s = _base(n, step_m, heading_deg)
    gh = h.copy()
    for at, d in zip(bend_at, bend_deg, strict=True):
        gh[at:] += d
    th = h.copy()
    th[onset:] += angle_deg
    return PointScenario("bends", onset, th, s, gh, s.copy())


def incremental(
    rate_deg: float = 1.0, n: int = 64, onset: int = 31, step_m: float = 25.0, heading_deg: float = 30.0
) -> PointScenario:
    """Scenario 3 (Table 5): the GPS track turns by `rate_deg` per keyframe; the drone flies straight."""
    h, s = _base(n, step_m, heading_deg)
    gh = h.copy()
    gh[onset:] += rate_deg * np.arange(1, n - onset + 1)
    return PointScenario(f"incremental_{rate_deg:g}deg", onset, h, s, gh, s.copy())


def velocity(
    ratio: float = 1.2, n: int = 64, onset: int = 31, step_m: float = 25.0, heading_deg: float = 30.0
) -> PointScenario:
    """Scenario 4 (Table 6): GPS shows `ratio` times the true speed along the same line."""
    h, s = _base(n, step_m, heading_deg)
    gs = s.copy()
    gs[onset:] *= ratio
    return PointScenario(f"velocity_x{ratio:g}", onset, h, s, h.copy(), gs)


def turning(
    name: str,
    turn_deg: FloatArray,
    ratio: float = 1.0,
    onset: int | None = None,
    step_m: float = 20.0,
    heading_deg: float = 30.0,
) -> PointScenario:
    """A turning flight: the true heading turns by `turn_deg[j]` into step j; from `onset` on, the GPS
    track turns `ratio` times as much (an exaggerated or shrunk turn), so it bends off the true one."""
    n = len(turn_deg)
    s = np.full(n, float(step_m))
    th = heading_deg + np.cumsum(turn_deg)
    gps_turn = np.array(turn_deg, dtype=np.float64)
    start = n if onset is None else onset
    gps_turn[start:] *= ratio
    gh = heading_deg + np.cumsum(gps_turn)
    return PointScenario(name, start, th, s, gh, s.copy())


def orbit(ratio: float = 1.0, onset: int | None = 20, n: int = 80, turn_deg: float = 12.0) -> PointScenario:
    """A steady orbit (12 deg a 20 m step: a radius of about 95 m), its turns exaggerated by `ratio`."""
    return turning(f"orbit_x{ratio:g}", np.full(n, turn_deg), ratio, onset)


def corridor(ratio: float = 1.0, onset: int | None = 20, n: int = 80) -> PointScenario:
    """A corridor with a bend every 60 m (every third 20 m step) of 10-40 deg, alternately left and
    right, its bends exaggerated by `ratio`."""
    bends = np.zeros(n)
    sizes = np.array([20.0, -35.0, 10.0, -25.0, 40.0, -15.0, 30.0, -20.0])
    bends[3::3] = np.resize(sizes, len(bends[3::3]))
    return turning(f"corridor_x{ratio:g}", bends, ratio, onset)
