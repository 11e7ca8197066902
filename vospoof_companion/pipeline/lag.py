"""The GPS latency, estimated over the trusted period.

A GPS fix describes a moment 100-300 ms before its time stamp. A wrong latency shifts every GPS position
along the track by speed x error: harmless on a straight line at constant speed, but at accelerations,
stops and turns the GPS track's shape no longer matches the camera's, and the measures rise.

Where the flight turns, the latency is estimated as the camera clock is (`pipeline/clock.py`): the GPS
track's course (from fixes `COURSE_BASE_S` apart) turns as the autopilot's yaw does (ATTITUDE: gyros and
compass, which a GPS spoofer does not set, on the telemetry's own time base) but `latency` later, so the
latency is the delay that makes the two differ by a constant (a crab angle, the nose off the track),
bounded from its own cost curve (`pipeline/timing.py`). It needs the nose to follow the track: a
copter that keeps its heading while its track turns gives a flat curve, and then (and on flights that
turn too little) the trusted keyframes are re-judged with their GPS positions taken at each candidate
latency, and the candidate with the smallest mean SEDCP per point (in metres) wins, if it beats the
configured latency clearly; on a straight constant-speed line neither can tell, and the configured one
stays.

Pure: fed keyframes, fixes and attitude with their times, no clock.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.detection.window import judge_window, to_arrays
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.pipeline.telemetry import AttitudeSample, GpsSample, Series, interpolate_gps
from vospoof_companion.pipeline.timing import valley_half_width

FloatArray = NDArray[np.float64]
COURSE_BASE_S = 2.0  # the GPS course is taken over fixes this far apart (its noise: GPS noise over that)
COURSE_MIN_SPEED = 3.0  # m/s: slower, the course is mostly GPS noise (a hover, a turn on the spot)
COURSE_MIN_TURN_DEG = 90.0  # the nose must turn this much in all at speed over the trusted period
COURSE_STEP_S = 0.005


@dataclass(frozen=True)
class LagParams:
    """`gps.estimate_latency` (defaults: config/default.yaml)."""

    enabled: bool
    min_s: float  # the search range of the total GPS latency
    max_s: float
    step_s: float
    trusted_s: float  # keyframes of this long after the first one are used
    min_gain: float = 0.05  # the best offset must cut the cost by this fraction, or the configured stays


@dataclass(frozen=True)
class LagEstimate:
    latency_s: float  # the total GPS latency to apply
    observable: bool  # False: the trusted period could not tell (straight, constant speed)
    cost_m: float  # mean SEDCP per point at the chosen latency, metres
    configured_cost_m: float
    windows: int
    # how far off latency_s may be, from the cost curve (`pipeline/timing.py`); nan when not observable
    uncertainty_s: float = math.nan
    # "course" (the GPS course against ATTITUDE yaw) or "sedcp" (the trusted windows re-judged)
    method: str = "sedcp"
    why: str = ""  # why the course could not tell it (then the SEDCP estimate is used)


@dataclass(frozen=True)
class CourseLatency:
    """The GPS latency from the GPS course against the yaw: None where it cannot tell, and why."""

    latency_s: float | None
    uncertainty_s: float
    turn_deg: float
    residual_deg: float
    why: str = ""


def course_latency(
    gps: list[GpsSample], attitude: list[AttitudeSample], min_s: float, max_s: float
) -> CourseLatency:
    """The latency in [min_s, max_s] that best lines the GPS track's course (stamped times) up with the
    ATTITUDE yaw `latency` earlier, a constant apart; its uncertainty from the cost curve's valley."""
    fixes = [g for g in gps if g.fix_type >= 3 and math.isfinite(g.lat_deg + g.lon_deg)]
    if len(fixes) < 10 or len(attitude) < 10:
        return CourseLatency(None, math.nan, 0.0, math.nan, "too few fixes or ATTITUDE")
    t = np.array([g.time_s for g in fixes])
    plane = LocalTangentPlane(fixes[0].lat_deg, fixes[0].lon_deg)
    en = plane.to_en(np.array([g.lat_deg for g in fixes]), np.array([g.lon_deg for g in fixes]))
    j = np.searchsorted(t, t + COURSE_BASE_S)
    i = np.flatnonzero(j < len(t))
    j = j[i]
    dt = t[j] - t[i]
    d = en[j] - en[i]
    ok = (dt < 1.5 * COURSE_BASE_S) & (np.hypot(d[:, 0], d[:, 1]) >= COURSE_MIN_SPEED * dt)
    if ok.sum() < 10:
        return CourseLatency(None, math.nan, 0.0, math.nan, "too little flight at speed")
    mid = ((t[i] + t[j]) / 2)[ok]
    half = (dt[ok] / 2)[:, None] * np.linspace(-1.0, 1.0, 5)[None, :]  # the chord's span, about `mid`
    course = np.degrees(np.arctan2(d[ok, 0], d[ok, 1]))
    att = sorted((a.time_s, a.yaw_deg) for a in attitude)
    t_att = np.array([a[0] for a in att])
    yaw = np.degrees(np.unwrap(np.radians([a[1] for a in att])))
    # how much the nose turned while flying at speed (the yaw is smooth; the course has GPS noise)
    turn = float(np.sum(np.abs(np.diff(np.interp(mid, t_att, yaw)))))
    if turn < COURSE_MIN_TURN_DEG:
        why = f"the yaw turned {turn:.0f} deg at speed, {COURSE_MIN_TURN_DEG:.0f} needed"
        return CourseLatency(None, math.nan, turn, math.nan, why)
    grid = np.arange(min_s, max_s + 1e-9, COURSE_STEP_S)
    costs = np.array([_course_cost(mid - lat, half, course, t_att, yaw) for lat in grid])
    if not np.isfinite(costs).any():
        return CourseLatency(None, math.nan, turn, math.nan, "ATTITUDE does not cover the fixes")
    best = int(np.argmin(costs))
    residual = math.sqrt(float(costs[best]))
    # a yaw that does not follow the track (or too little turning) leaves a flat curve: no valley
    spread = valley_half_width(grid, costs, best)
    if not math.isfinite(spread):
        why = "no valley in the course against the yaw (a steady turn, or the nose off the track)"
        return CourseLatency(None, math.nan, turn, residual, why)
    return CourseLatency(float(grid[best]), spread, turn, residual)


def _course_cost(
    t: FloatArray, half: FloatArray, course: FloatArray, t_att: FloatArray, yaw: FloatArray
) -> float:
    """Mean squared disagreement (deg^2) of each chord's course with the yaw over the chord's span
    (`t` + `half`: its mean over five points, as the chord averages the track's heading), their mean
    (circular) removed; inf where the attitude covers fewer than half of the chords."""
    valid = (t + half[:, 0] >= t_att[0]) & (t + half[:, -1] <= t_att[-1])
    if valid.sum() < max(10, len(t) // 2):
        return math.inf
    over = np.interp(t[valid, None] + half[valid], t_att, yaw).mean(axis=1)
    diff = np.radians(course[valid] - over)
    mean = math.atan2(float(np.sin(diff).mean()), float(np.cos(diff).mean()))
    r = np.degrees(np.angle(np.exp(1j * (diff - mean))))
    return float(np.mean(r * r))


def _wrap(deg: FloatArray) -> FloatArray:
    return (deg + 180.0) % 360.0 - 180.0


class LagEstimator:
    """Collects the trusted period's keyframes and fixes (as stamped: a candidate latency L takes each
    keyframe's GPS position at the stamp time keyframe time + L)."""

    def __init__(
        self, params: LagParams, detector: DetectorParams, configured_s: float, max_gap_s: float
    ) -> None:
        self.p, self._det, self._configured, self._max_gap = params, detector, configured_s, max_gap_s
        self._gps: Series[GpsSample] = Series(params.trusted_s + 30.0)
        self._att: Series[AttitudeSample] = Series(params.trusted_s + 30.0)
        self._kfs: list[Keyframe] = []
        self.result: LagEstimate | None = None

    @property
    def collecting(self) -> bool:
        return self.p.enabled and self.result is None

    def add_gps(self, s: GpsSample) -> None:
        if self.collecting:
            self._gps.add(s)

    def add_attitude(self, s: AttitudeSample) -> None:
        if self.collecting:
            self._att.add(s)

    def add_keyframe(self, kf: Keyframe) -> LagEstimate | None:
        """Feed a keyframe; returns the estimate once, when the trusted period is complete."""
        if not self.collecting:
            return None
        self._kfs.append(kf)
        if kf.time_s - self._kfs[0].time_s < self.p.trusted_s:
            return None
        self.result = self._estimate()
        self._kfs, self._gps, self._att = [], Series(1.0), Series(1.0)
        return self.result

    def _estimate(self) -> LagEstimate:
        """From the course where the flight tells it, else from SEDCP over the trusted windows."""
        t0, t1 = self._kfs[0].time_s, self._kfs[-1].time_s
        gps = [g for g in self._gps.items if t0 - 1.0 <= g.time_s <= t1 + self.p.max_s + 1.0]
        c = course_latency(gps, self._att.items, self.p.min_s, self.p.max_s)
        if c.latency_s is None:
            return dataclasses.replace(self._sedcp_estimate(), why=c.why)
        configured = self._cost(self._configured)
        cost, windows = self._cost(c.latency_s)
        return LagEstimate(c.latency_s, True, cost, configured[0], windows, c.uncertainty_s, "course")

    def _sedcp_estimate(self) -> LagEstimate:
        n = int(round((self.p.max_s - self.p.min_s) / self.p.step_s)) + 1
        candidates = [self.p.min_s + i * self.p.step_s for i in range(n)]
        configured = self._cost(self._configured)
        costs = [self._cost(c) for c in candidates]
        finite = [(c, lat) for c, lat in zip(costs, candidates, strict=True) if np.isfinite(c[0])]
        if not finite or not np.isfinite(configured[0]):
            return LagEstimate(self._configured, False, configured[0], configured[0], configured[1])
        (best, windows), lat = min(finite, key=lambda x: x[0][0])
        observable = best <= (1.0 - self.p.min_gain) * configured[0]
        curve = np.array([c[0] if np.isfinite(c[0]) else np.inf for c in costs])
        spread = (
            valley_half_width(np.array(candidates), curve, candidates.index(lat)) if observable else math.nan
        )
        return LagEstimate(
            lat if observable else self._configured,
            observable,
            best if observable else configured[0],
            configured[0],
            windows,
            spread,
        )

    def _cost(self, latency_s: float) -> tuple[float, int]:
        """Mean SEDCP per point (metres) over the trusted windows, GPS taken `latency_s` before stamps."""
        kfs = [
            dataclasses.replace(kf, gps=interpolate_gps(self._gps, kf.time_s + latency_s, self._max_gap))
            for kf in self._kfs
        ]
        arrays, k = to_arrays(kfs, self._det), self._det.window
        per_point = [
            w.sedcp_m / k
            for s in range(len(kfs) - k + 1)
            if (w := judge_window(arrays.window(s, s + k), self._det)).judged and w.sedcp_m is not None
        ]
        return (float(np.mean(per_point)) if len(per_point) >= 3 else float("nan")), len(per_point)
