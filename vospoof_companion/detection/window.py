"""One window: build CT (Eq. 4) and GT, map GT onto CT (Eq. 5), and compute the measures.

Each keyframe is flattened once into a row of numbers (`keyframe_row`); a window is then k rows of
parallel arrays (`FlightArrays`). The live detector keeps them in a ring (`RingArrays`), the batch path
slices one array of the whole flight, and both judge through `judge_window`, so they cannot differ.
The window runs tens of thousands of times a second, so it is written with few numpy calls: on arrays
this small the per-call overhead is most of the cost.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.detection.measures import hod_ad, hod_from_polar, hod_td
from vospoof_companion.detection.params import DetectorParams, shipped
from vospoof_companion.detection.types import Keyframe, Onset, SpeedSteps, WindowResult
from vospoof_companion.geometry.conformal import fit_least_squares
from vospoof_companion.geometry.geodesy import WGS84_A, WGS84_E2

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class FlightArrays:
    """Keyframes as parallel arrays; row j describes keyframe j and the VO step into it."""

    index: NDArray[np.int64]
    time_s: FloatArray
    lat: FloatArray  # NaN where there is no fix at all
    lon: FloatArray
    ecef: FloatArray  # (n, 3) metres, on the ellipsoid
    decef: FloatArray  # (n, 3) ecef less the previous keyframe's (0 unless both have a 3D fix)
    en_row: ComplexArray  # (n, 3): east + i*north row of the ECEF -> ENU rotation at this fix
    step_t: ComplexArray  # normalised translation into keyframe j (0 where absent)
    step_frame: ComplexArray  # scale * exp(i rotation) of the step into keyframe j
    # why keyframe j cannot be judged (`FAULTS`, the worst of its step's and its fix's), and its fix's
    # alone: a window's first step is not its own, so only the fix counts there
    fault: NDArray[np.int8]
    gps_fault: NDArray[np.int8]
    agl: FloatArray  # NaN where unknown
    # VO's rotation since the flight's first keyframe (a unit complex, counter-clockwise), and exp(i x
    # compass yaw) carried back to that keyframe by it (0 where unknown): see `_first_yaw`
    rot: ComplexArray
    yaw_back: ComplexArray
    # between the step into keyframe j and the step before it (the same in every window, so computed
    # once per keyframe, `straight_pair`): whether the camera's track turns by at most
    # `max_step_turn_deg` there at steady speed, and whether the pair before did too (the step into
    # keyframe j - 1 is then straight on both sides). See `_straight_steps`.
    straight: NDArray[np.bool_]
    straight_both: NDArray[np.bool_]
    # the turn check's weight of that pair (`turn_weight`): its GPS length in metres, signed as the
    # camera turns (+ clockwise), 0 where the pair is not judged for turn
    turn_w: FloatArray
    # the same weight whatever the timing (steady, turning, both GPS steps long enough), the camera's
    # turn there (radians, counter-clockwise; pi where undefined) and the keyframe's timing bound
    # (seconds, inf where unknown): what the per-pair timing gate needs (`_timing_error_deg`)
    turn_g: FloatArray
    turn_rad: FloatArray
    timing: FloatArray
    # running sums since the flight's first keyframe, so that a window's sum is a difference of two:
    # yaw_back, the keyframes with a yaw, turn and |turn_w|
    yaw_sum: ComplexArray
    yaw_count: NDArray[np.int64]
    turn_sum: FloatArray
    turn_w_sum: FloatArray
    # the GPS step into keyframe j (metres, horizontal; 0 without two fixes), and how many keyframes in a
    # row up to j had a camera-to-GPS time offset known to within `max_timing_s`
    gps_step_m: FloatArray
    timed_run: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.time_s)

    def window(self, start: int, stop: int) -> FlightArrays:
        return FlightArrays(*(getattr(self, f)[start:stop] for f in _FIELDS))


_FIELDS = tuple(FlightArrays.__dataclass_fields__)
(
    _TIME,
    _ECEF,
    _T,
    _FRAME,
    _GPS_FAULT,
    _ROT,
    _YAW_SUM,
    _YAW_COUNT,
    _TURN_SUM,
    _TURN_W_SUM,
    _GPS_STEP,
    _TIMED,
    _STRAIGHT,
) = (
    _FIELDS.index(f)
    for f in (
        "time_s",
        "ecef",
        "step_t",
        "step_frame",
        "gps_fault",
        "rot",
        "yaw_sum",
        "yaw_count",
        "turn_sum",
        "turn_w_sum",
        "gps_step_m",
        "timed_run",
        "straight",
    )
)
# one keyframe's row, as a record: a row is written with one assignment, and each field of an array of
# them is a (strided) column, which numpy's calls take as they take contiguous ones
_ROW = np.dtype(
    [
        ("index", np.int64),
        ("time_s", np.float64),
        ("lat", np.float64),
        ("lon", np.float64),
        ("ecef", np.float64, (3,)),
        ("decef", np.float64, (3,)),
        ("en_row", np.complex128, (3,)),
        ("step_t", np.complex128),
        ("step_frame", np.complex128),
        ("fault", np.int8),
        ("gps_fault", np.int8),
        ("agl", np.float64),
        ("rot", np.complex128),
        ("yaw_back", np.complex128),
        ("straight", np.bool_),
        ("straight_both", np.bool_),
        ("turn_w", np.float64),
        ("turn_g", np.float64),
        ("turn_rad", np.float64),
        ("timing", np.float64),
        ("yaw_sum", np.complex128),
        ("yaw_count", np.int64),
        ("turn_sum", np.float64),
        ("turn_w_sum", np.float64),
        ("gps_step_m", np.float64),
        ("timed_run", np.int64),
    ],
    align=True,
)
assert _ROW.names == _FIELDS
_NO_FIX_ROW: tuple[tuple[float, float, float], tuple[complex, complex, complex]] = (
    (0.0, 0.0, 0.0),
    (0j, 0j, 0j),
)
# a step's scale is the height ratio of two consecutive keyframes (80 % overlap): one beyond this factor
# either way (or 0) is a broken step, not flight, and is judged as degraded VO rather than as a track
MAX_STEP_SCALE = 1000.0
# ...and a translation of this many heights (keyframes are a fraction of the footprint apart)
MAX_STEP_LENGTH = 100.0
# why a window cannot be judged, by `FlightArrays.fault` code: the worst of its keyframes' is the reason
# (VO blindness before GPS trouble); 0 is none
FAULTS = ("", "no_3d_fix", "no_gps", "vo_degraded", "no_vo")
GPS_OK, GPS_NO_3D, GPS_ABSENT, STEP_DEGRADED, STEP_ABSENT = range(5)


def keyframe_row(
    kf: Keyframe, p: DetectorParams, prev: tuple[Any, ...] | None = None, prev2_time: float | None = None
) -> tuple[Any, ...]:
    """One keyframe's fields in `FlightArrays` order, computed once with scalar math (one keyframe at a
    time is the live case; the batch path uses this same function so both agree to the last bit).
    `prev` is the previous keyframe's row and `prev2_time` the time of the one before it."""
    if kf.gps is None:
        lat = lon = math.nan
        ecef, en_row = _NO_FIX_ROW
        gps_fault = GPS_ABSENT
    else:
        lat, lon = kf.gps.lat_deg, kf.gps.lon_deg
        ok = kf.gps.fix_type >= 3 and math.isfinite(lat + lon)
        ecef, en_row = _ecef_and_en_row(lat, lon) if ok else _NO_FIX_ROW
        gps_fault = GPS_OK if ok else GPS_NO_3D
    decef = _NO_FIX_ROW[0]
    if gps_fault == GPS_OK and prev is not None and prev[_GPS_FAULT] == GPS_OK:
        decef = (ecef[0] - prev[_ECEF][0], ecef[1] - prev[_ECEF][1], ecef[2] - prev[_ECEF][2])
    if kf.step is None:
        t, frame, step_fault = 0j, 1 + 0j, STEP_ABSENT
    else:
        t = kf.step.translation
        frame = kf.step.scale * cmath.exp(1j * kf.step.rotation_rad)
        step_fault = STEP_DEGRADED if kf.step.quality.degraded else GPS_OK
        if not (
            cmath.isfinite(t)
            and cmath.isfinite(frame)
            and 1 / MAX_STEP_SCALE < kf.step.scale < MAX_STEP_SCALE
            and abs(t) < MAX_STEP_LENGTH
        ):
            t, frame, step_fault = 0j, 1 + 0j, STEP_DEGRADED
    agl = math.nan if kf.agl_m is None else kf.agl_m
    rot = 1 + 0j
    if prev is not None:
        rot = prev[_ROT] * frame if frame else prev[_ROT]
        rot /= abs(rot)  # a unit complex: a long flight's product must not drift off the circle
    yaw = kf.yaw_deg
    yaw_back = cmath.exp(1j * math.radians(yaw)) * rot if yaw is not None and math.isfinite(yaw) else 0j
    turn, speed_change = pair_row(t, kf.time_s, prev, prev2_time)
    gps_step = abs(decef[0] * en_row[0] + decef[1] * en_row[1] + decef[2] * en_row[2])
    timed = kf.timing_s is not None and kf.timing_s <= p.max_timing_s
    timed_run = (1 + (0 if prev is None else prev[_TIMED])) if timed else 0
    # a pair of steps is steady at an even speed, and then straight, or turning (judged for turn)
    steady, turn_abs = speed_change <= p.max_speed_change, abs(turn)
    straight = steady and turn_abs <= p.max_step_turn_rad
    turn_g = turn_weight(turn, steady, gps_step, prev, p)
    turn_w = turn_g if timed_run >= 3 else 0.0
    timing = math.inf if kf.timing_s is None or not math.isfinite(kf.timing_s) else kf.timing_s
    sums = (
        (0j, 0, 0.0, 0.0)
        if prev is None
        else (prev[_YAW_SUM], prev[_YAW_COUNT], prev[_TURN_SUM], prev[_TURN_W_SUM])
    )
    fault = max(gps_fault, step_fault)
    row = (kf.index, kf.time_s, lat, lon, ecef, decef, en_row, t, frame, fault, gps_fault, agl, rot, yaw_back)
    return (
        *row,
        straight,
        straight and prev is not None and bool(prev[_STRAIGHT]),
        turn_w,
        turn_g,
        turn,
        timing,
        sums[0] + yaw_back,
        sums[1] + (yaw_back != 0),
        sums[2] + turn_abs,
        sums[3] + abs(turn_w),
        gps_step,
        timed_run,
    )


def pair_row(
    t: complex, time_s: float, prev: tuple[Any, ...] | None, prev2_time: float | None
) -> tuple[float, float]:
    """How the camera's track turns (radians, counter-clockwise; pi where undefined) and its speed
    changes (|log|, inf where undefined) from the previous step to this one. In any window's
    first-keyframe frame the ratio of the two steps is this step's translation times the previous
    keyframe's frame change over the previous translation, so it is computed once here instead of in
    each of the k - 2 windows that hold both steps."""
    if prev is None or prev2_time is None or t == 0 or prev[_T] == 0:
        return math.pi, math.inf
    q = t * prev[_FRAME] / prev[_T]
    if not (q and cmath.isfinite(q)):  # a frame change of scale 0, or one that overflows: no direction
        return math.pi, math.inf
    dt, dt_prev = time_s - prev[_TIME], prev[_TIME] - prev2_time
    if not (dt > 0 and dt_prev > 0):
        return cmath.phase(q), math.inf
    return cmath.phase(q), abs(math.log(abs(q) * dt_prev / dt))


def turn_weight(
    turn: float,
    steady: bool,
    gps_step_m: float,
    prev: tuple[Any, ...] | None,
    p: DetectorParams,
) -> float:
    """The turn check's weight of the pair of steps into this keyframe, once per keyframe: the shorter
    GPS step's length in metres (a step's heading noise is GPS noise over its length), signed as the
    camera turns (+ clockwise, so that a turn's excess has one sign whichever way it turns); 0 where the
    pair is not judged. Judged pairs turn (the course check's straight steps are the rest) at steady
    speed and both GPS steps are at least `turn_min_step_m`. Timing is the caller's: `turn_w` keeps
    the weight where the three keyframes' camera-to-GPS time offset is known to within `max_timing_s`
    (an offset of dt turns the GPS course by the turn rate times dt, and where the rate or the speed
    changes the heading change per step too); elsewhere the window's news pair may still be judged
    pair by pair (`_timing_error_deg`)."""
    if prev is None or not (p.max_step_turn_rad < abs(turn) < math.pi):
        return 0.0
    length = min(gps_step_m, prev[_GPS_STEP])
    if not steady or length < p.turn_min_step_m:
        return 0.0
    return -length if turn > 0 else length


def to_arrays(keyframes: Sequence[Keyframe], params: DetectorParams | None = None) -> FlightArrays:
    """Flatten keyframes once, so each window costs only slicing and arithmetic."""
    p = params or shipped()
    rows: list[tuple[Any, ...]] = []
    for i, kf in enumerate(keyframes):
        rows.append(keyframe_row(kf, p, rows[-1] if rows else None, rows[-2][_TIME] if i >= 2 else None))
    return _columns(np.array(rows, dtype=_ROW))


def _columns(records: NDArray[np.void]) -> FlightArrays:
    return FlightArrays(*(records[f] for f in _FIELDS))


class RingArrays:
    """The last `k` keyframes as `FlightArrays` views, without copying per window: rows are appended to a
    buffer of `RING_WINDOWS` x k records, and when it is full the newest k - 1 move to its front (one
    copy every few k keyframes), so the newest k rows are always one slice, made once per position."""

    def __init__(self, k: int, params: DetectorParams | None = None) -> None:
        self.k = k
        self.params = params or shipped()
        self.count = 0
        self._buf = np.zeros(RING_WINDOWS * k, dtype=_ROW)
        self._end = 0  # rows in use: the window is the k before this
        self._cols = _columns(self._buf)
        self._views: list[FlightArrays | None] = [None] * (
            len(self._buf) + 1
        )  # by end, made when first asked
        self._prev: tuple[Any, ...] | None = None
        self._prev2_time: float | None = None

    def push(self, kf: Keyframe) -> None:
        row = keyframe_row(kf, self.params, self._prev, self._prev2_time)
        if self._end == len(self._buf):
            keep = self.k - 1
            self._buf[:keep] = self._buf[self._end - keep : self._end]
            self._end = keep
        self._buf[self._end] = row
        self._end += 1
        self._prev2_time = None if self._prev is None else self._prev[_TIME]
        self._prev = row
        self.count += 1

    def full(self) -> bool:
        return self.count >= self.k

    def window(self) -> FlightArrays:
        view = self._views[self._end]
        if view is None:
            if not self.full():
                raise IndexError(f"a window needs {self.k} keyframes; {self.count} so far")
            view = self._views[self._end] = self._cols.window(self._end - self.k, self._end)
        return view


RING_WINDOWS = 4


def _ecef_and_en_row(
    lat_deg: float, lon_deg: float
) -> tuple[tuple[float, float, float], tuple[complex, complex, complex]]:
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sl * sl)
    ecef = (n * cl * co, n * cl * so, n * (1.0 - WGS84_E2) * sl)
    # east row (-so, co, 0) + i * north row (-sl co, -sl so, cl)
    return ecef, (complex(-so, -sl * co), complex(co, -sl * so), complex(0.0, cl))


def camera_trajectory(step_t: ComplexArray, step_frame: ComplexArray) -> ComplexArray:
    """Chain the window's VO steps into CT in the first keyframe's camera frame (Eq. 4).

    Element 0 (the step into the window's first keyframe) is ignored. Step j is in keyframe j-1's frame
    and units (its height); it is carried into the first frame by the product of the frame changes
    before it: M_{p,j-1} (rotations) times S_{p,j-1} (height ratios), one complex factor per step. The
    result is in units of the first keyframe's height.
    """
    out = np.zeros(len(step_t), dtype=np.complex128)
    np.cumsum(camera_increments(step_t, step_frame), out=out[1:])
    return out


def camera_increments(step_t: ComplexArray, step_frame: ComplexArray) -> ComplexArray:
    """The displacements of `camera_trajectory` (k-1 of them), which is what the measures need."""
    carry = np.empty(len(step_t) - 1, dtype=np.complex128)
    carry[0] = 1.0
    np.cumprod(step_frame[1:-1], out=carry[1:])
    return step_t[1:] * carry


def judge_window(w: FlightArrays, params: DetectorParams) -> WindowResult:
    """Compare the window's camera and GPS trajectories; never raises on degenerate input.

    Works on displacements: CT and GT both start at 0 (GT in the plane tangent at the window's first
    fix), so the endpoint fit has no translation, TGT - CT is a cumulative sum of displacement
    differences, and HOD needs only the displacements. Each array is computed once and shared by the
    paper's measures, the course and speed spans and the level check. CT stays in units of the first
    keyframe's height, not of the first step: the fit absorbs the factor, and the distances are divided
    by it at the end (scalars, not arrays).
    """
    k = len(w.time_s)
    fault = max(int(np.maximum.reduce(w.fault[1:])), int(w.gps_fault[0]))
    if fault:
        return _unjudged(w, FAULTS[fault])
    # keyframe j's frame (rotation and height) relative to the first: CT, course and level all need it
    chain = cast(ComplexArray, w.step_frame[1:].cumprod())  # the method: np.cumprod is a Python wrapper
    n = k - 1
    d = np.empty((2, n), dtype=np.complex128)  # row 0: CT's displacements, row 1: GT's, then TGT's
    d[0, 0] = w.step_t[1]
    np.multiply(w.step_t[2:], chain[:-1], out=d[0, 1:])  # units: the first keyframe's height
    first = abs(complex(d[0, 0]))
    if first < params.min_first_step:
        return _unjudged(w, "first_step_too_short")
    unit = first if params.units == "first_step" else float(np.add.reduce(np.abs(d[0]))) / n
    # row 1: GT's displacements, exact east + i*north in the plane tangent at the first fix
    np.matmul(w.decef[1:], w.en_row[0], out=d[1])
    cum = d.cumsum(axis=1)  # CT and GT from their first points: ends and SEDCP need them
    ct_end, gt_end = cum[:, -1].tolist()
    if abs(ct_end) < params.min_vo_span * unit:
        return _unjudged(w, "vo_span_too_short")
    if params.fit == "endpoints":  # similarity_from_pairs from (0, 0), inline: no translation
        a, translation = _endpoint_fit(gt_end, ct_end, params.min_gps_span_m), 0j
    else:
        fit = fit_least_squares(_points(d[1]), _points(d[0]), params.min_gps_span_m)
        a, translation = (0j, 0j) if fit is None else (fit.a, fit.translation)
    if not a:
        return _unjudged(w, "gps_span_too_short")
    if not cmath.isfinite(a):  # VO's chained frame changes overflowed (a broken step's scale)
        return _unjudged(w, "vo_degraded")
    residual = cum[1] * a  # TGT - CT at each point, but for the translation
    residual -= cum[0]
    if translation:  # the endpoint fit has none
        residual += translation
    sedcp = (abs(translation) + float(np.add.reduce(np.abs(residual)))) / unit
    d[1] *= a  # now TGT's displacements
    length = np.abs(d)  # (2, n): |CT| and |TGT| per step
    azimuth = np.arctan2(d.real, d.imag)  # (2, n): clockwise from the frame's top edge
    h_ct, h_tg = hod_from_polar(azimuth, length, params.bins).tolist()  # both `unit` times the paper's
    values = {"sedcp": sedcp, "hod_ad": hod_ad(h_ct, h_tg), "hod_td": hod_td(h_ct, h_tg) / unit}
    agl0 = float(w.agl[0])
    fit_scale = abs(a) / unit
    unit_m, unit_source = (1.0 / fit_scale, "gps") if math.isnan(agl0) else (unit * agl0, "altitude")
    metric = unit_source == "altitude" and agl0 > 0
    # distance measures flag only when the mean deviation per point is also physically significant:
    # more than the floor, which is the endpoint fit's noise on a straight window, scaled by its lever
    floor_units = params.distance_floor_m * k / unit_m
    lever = fit_lever(cum[1], gt_end)
    if params.floor_by_lever and params.fit == "endpoints":
        floor_units *= floor_factor(lever)
    flags = {
        m: values[m] > thr and (m == "hod_ad" or values[m] > floor_units)
        for m, thr in params.paper_thresholds
    }
    course_dot, course_m, step_dot, step_m = _straight_steps(w, d, length, a)
    turn_m = float(w.turn_w_sum[-1] - w.turn_w_sum[1])  # the window's pairs: into keyframes 2 .. k-1
    turn_excess = _turn_excess(w, azimuth, turn_m) if turn_m > 0 else None
    pair_m = float(w.turn_w[-2])  # the news pair's weight (into keyframe k-2), signed as the turn
    pair_deg = _pair_excess(w, azimuth, pair_m, w.turn_w) if pair_m else None
    gate = params.turn_max_timing_deg
    if not pair_m and gate and w.turn_g[-2] and _timing_error_deg(w) <= gate:
        pair_m = float(w.turn_g[-2])  # the offset is loosely known, but the turn rate steady here
        pair_deg = _pair_excess(w, azimuth, pair_m, w.turn_g)
    bridge_m = _bridge_m(w, params) if not pair_m else 0.0
    bridge_deg = _pair_excess(w, azimuth, bridge_m, w.turn_g) if bridge_m else None
    news_pair_s = (float(w.time_s[-4]), float(w.time_s[-3]), float(w.time_s[-2]))  # its three keyframes
    yaw0 = _first_yaw(w)
    steps_vo = np.abs(w.step_t[1:]) * w.agl[:-1] if metric else None
    c = k // 2
    return WindowResult(
        center_index=int(w.index[c]),
        center_time_s=float(w.time_s[c]),
        start_time_s=float(w.time_s[0]),
        end_time_s=float(w.time_s[-1]),
        lat_deg=float(w.lat[c]),
        lon_deg=float(w.lon[c]),
        newest=Onset(int(w.index[-1]), float(w.time_s[-1]), float(w.lat[-1]), float(w.lon[-1])),
        judged=True,
        measures=values,
        flags=flags,
        sedcp_m=sedcp * unit_m,
        unit_m=unit_m,
        unit_source=unit_source,
        fit_scale=fit_scale,
        fit_rotation_deg=math.degrees(cmath.phase(a)),
        fit_lever=lever,
        course_offset_deg=None if math.isnan(yaw0) else _course_offset(course_dot, yaw0),
        gps_span_m=abs(gt_end),
        track_turn_deg=math.degrees(w.turn_sum[-1] - w.turn_sum[1]),
        course_span_m=course_m,
        step_offset_deg=None if math.isnan(yaw0) else _course_offset(step_dot, yaw0),
        step_span_m=step_m if step_dot else None,
        step_time_s=(float(w.time_s[-3]), float(w.time_s[-2])),
        turn_excess_deg=turn_excess,
        turn_span_m=turn_m if turn_excess is not None else None,
        turn_pair_deg=pair_deg,
        turn_pair_m=pair_m if pair_deg is not None else None,
        turn_pair_time_s=None if pair_deg is None else news_pair_s,
        turn_bridge_deg=bridge_deg,
        turn_bridge_m=bridge_m if bridge_deg is not None else None,
        turn_bridge_time_s=None if bridge_deg is None else news_pair_s,
        log_scale=-math.log(fit_scale * unit_m) if metric else None,
        speed_steps=None
        if steps_vo is None
        else SpeedSteps(tuple(w.time_s.tolist()), _along(d, length, a), tuple(steps_vo.tolist())),
        level_mismatch=_level_mismatch(w, chain) if metric else None,
    )


def _along(d: ComplexArray, length: FloatArray, a: complex) -> tuple[float, ...]:
    """Each GPS step's length along the camera's step, metres (the speed CUSUM's, `SpeedSteps`): the
    projection is linear in the fixes' errors, so along a run they telescope, where a step's length
    is biased long by its cross-track error (by metres over a corner turned on the spot, at steps of
    a metre against 0.3 m of GPS noise). `d` is (CT, TGT) in the window's first camera frame."""
    dot = (d[1] * d[0].conjugate()).real
    return tuple(np.divide(dot, length[0] * abs(a), out=np.zeros_like(dot), where=length[0] > 0).tolist())


def floor_factor(lever: float) -> float:
    """What the distance floor is multiplied by at this lever (`detector.floor_by_lever`): the mean
    deviation per point is GPS error at each point, the same at any lever, plus the fit's, which
    grows as the lever. On a straight window (lever 1/2, where the floor was set) the two are taken
    equal, so the floor goes as (1/2 + lever), never below itself: as the clean point flights' median
    deviation per point does (0.31 m at lever 1/2, 0.45 m at 0.9-1.1, 0.53 m at 1.1-1.4: docs/beyond.md)."""
    return max(1.0, 0.5 + lever)


def fit_lever(gt: ComplexArray, gt_end: complex) -> float:
    """The endpoint fit's lever: the mean distance of the window's GPS points from its first (`gt`: the
    points after the first, which is 0) over the chord between its ends. A GPS error e at the ends
    turns and scales the fit by about e / chord, moving a point r from the first by about r x e / chord,
    so the fit's share of SEDCP's mean deviation per point is e x lever: 1/2 on a straight window at
    even speed, about 1 in a U-turn whose ends are as far apart as its width, more on a loop. A chord
    of 0 has no fit (`_endpoint_fit`): inf."""
    chord = abs(gt_end)
    return float(np.add.reduce(np.abs(gt))) / (len(gt) + 1) / chord if chord > 0 else math.inf


def _endpoint_fit(gt_end: complex, ct_end: complex, min_span: float) -> complex:
    """`similarity_from_pairs(0, gt_end, 0, ct_end, min_span).a` without the object (the window's hot
    path): 0 where the fit is undetermined."""
    if not (abs(gt_end) > min_span and abs(ct_end) > 0.0) or not math.isfinite(abs(gt_end) + abs(ct_end)):
        return 0j
    return ct_end / gt_end


def _unjudged(w: FlightArrays, reason: str) -> WindowResult:
    """A window that cannot be judged, and why: its time and place only."""
    c = len(w.time_s) // 2
    lat, lon = float(w.lat[c]), float(w.lon[c])
    return WindowResult(
        center_index=int(w.index[c]),
        center_time_s=float(w.time_s[c]),
        start_time_s=float(w.time_s[0]),
        end_time_s=float(w.time_s[-1]),
        lat_deg=None if math.isnan(lat) else lat,
        lon_deg=None if math.isnan(lon) else lon,
        judged=False,
        reason=reason,
    )


def _straight_steps(
    w: FlightArrays, d: ComplexArray, length: FloatArray, a: complex
) -> tuple[complex, float, complex, float]:
    """Course is judged on the window's straight, steady steps. A step is *steady* when its speed
    (camera length over time) is within `max_speed_change` (log) of both neighbours' in the window:
    accelerations, stops and the steps into and out of them are not. It is *straight* when the
    camera's track turns by at most `max_step_turn_deg` into it and out of it. In a turn, or while the
    speed changes, a GPS-to-camera time offset turns the GPS course; a window holding a turn keeps its
    straight legs. Whether each pair of steps is straight and steady comes with the keyframes (`pair_row`).

    Returns the sum of conj(GPS step) x camera step over those steps, and their GPS length in metres;
    then the same for the second newest step alone (0 where it is not straight), the window's news for
    the course CUSUM. `d` and `length` are the window's (CT, TGT) displacements and their lengths; TGT
    is GT times the fit's `a`, which is divided back out."""
    # step m of the window (m = 1 .. k-1, into keyframe m) is straight when the pairs on both its sides
    # in the window are: the first and last steps have one side only
    straight = np.empty(len(w.straight) - 1, dtype=np.bool_)
    straight[1:-1] = w.straight_both[3:]
    straight[0], straight[-1] = w.straight[2], w.straight[-1]
    course_dot = complex(np.vdot(d[1] * straight, d[0])) / a.conjugate()
    # the news step counts within a straight run only (the step before it straight too): GPS error
    # telescopes along a run (its sum is the error at the run's ends), where an isolated straight step
    # between turning ones (an orbit at about max_step_turn_deg a step) is one step of white noise
    news = len(straight) - 2
    run = bool(straight[news]) and (news == 0 or bool(straight[news - 1]))
    step_dot = complex(d[1, news].conjugate() * d[0, news]) / a.conjugate() if run else 0j
    return course_dot, float(length[1] @ straight) / abs(a), step_dot, float(length[1, news]) / abs(a)


def _turn_excess(w: FlightArrays, azimuth: FloatArray, turn_m: float) -> float:
    """How much more the GPS track turns than the camera's per step, in the direction of each turn,
    degrees: the weighted mean over the window's turning pairs (`turn_weight`). The angle from each
    camera step to its GPS step (clockwise; the fit's rotation, the mounting and the compass cancel in
    its change from one step to the next) changes by the GPS turn less the camera's. Its sine is taken
    (the difference to 0.5 % below 10 deg) so that azimuths either side of +-180 need no unwrapping:
    two numpy calls on the (2, n) azimuths the window already has, and one on the weights."""
    e = azimuth[1] - azimuth[0]
    return math.degrees(float(np.sin(e[1:] - e[:-1]) @ w.turn_w[2:]) / turn_m)


def _pair_excess(w: FlightArrays, azimuth: FloatArray, signed_m: float, weights: FloatArray) -> float:
    """The turn excess of the window's news pair (into its second newest keyframe, the newest with a
    step after it), degrees, signed as the turn (`signed_m`: the pair's `turn_w`), measured between
    two-step chords: the change from the steps into keyframes k-4 and k-3 to those into k-2 and k-1
    of the angle from the camera's track to the GPS's, where each neighbouring pair is steady (straight
    or turning; else that side is the single step). A two-step chord's heading has half the GPS
    noise of a step's, which a turn's excess does not share: (x_before + 2 x + x_after) / 2 of the
    three pairs' excesses, whose GPS noise telescopes to the chords' ends (`CourseSpeed._pair_across`).
    `weights`: the pairs' turn weights that say which neighbours turn steadily (`turn_w`, or
    `turn_g` where the pair is judged by the per-pair timing gate)."""
    e = azimuth[1] - azimuth[0]
    x = np.sin(e[-3:] - e[-4:-1])  # the pairs into keyframes k-3, k-2 and k-1
    steady = _chord_sides(w, weights)
    excess = float(x[1]) + 0.5 * (float(x[0]) * steady[0] + float(x[2]) * steady[1])
    return math.degrees(excess) * (1.0 if signed_m > 0 else -1.0)


def _bridge_m(w: FlightArrays, p: DetectorParams) -> float:
    """The news pair's length (its shorter GPS step, metres) where a run of turning pairs may go on
    through it (`CourseSpeed._hold_bridge`): it goes straight at steady speed, the camera turning by
    at most half `max_step_turn_deg` there, both GPS steps are at least `turn_min_step_m` and the
    timing is known as for `turn_w`; else 0. Half: a pair near the straight limit is straight or
    turning by the same noise that is in its excess (on a clean orbit of 4 deg a step, the straight
    ones' excess is biased one way, the turning ones' the other), so only a pair clearly straight is
    a bridge. Its excess is measured between chords chosen as its neighbours' are (`turn_g`: steady,
    whatever the timing), so that the sum through it telescopes."""
    if len(w.time_s) < 4 or not (w.straight[-2] and w.timed_run[-2] >= 3):
        return 0.0
    if abs(w.turn_rad[-2]) > 0.5 * p.max_step_turn_rad:
        return 0.0
    length = float(min(w.gps_step_m[-2], w.gps_step_m[-3]))
    return length if length >= p.turn_min_step_m else 0.0


def _chord_sides(w: FlightArrays, weights: FloatArray) -> tuple[bool, bool]:
    """Whether the news pair's excess is measured from a two-step chord before it and after it (the
    neighbouring pair steady: straight, or turning with a weight), else from the single step."""
    return (bool(w.straight[-3] or weights[-3] != 0), bool(w.straight[-1] or weights[-1] != 0))


def _timing_error_deg(w: FlightArrays) -> float:
    """How far the news pair's excess (`_pair_excess`, judged by the per-pair gate) may be moved by the
    camera-to-GPS time offset's error, degrees: its bound (the largest of the keyframes' the chords
    span) times the change of the camera's turn rate from the chord before the pair to the chord after.

    Why. An offset error dt takes each GPS position dt along the track, so a step's GPS heading is off
    the camera's by dt times the mean turn rate across it (the speed enters only at second order), a
    chord's by the mean of its steps', and the pair's excess, the change of that angle from chord to
    chord, by dt times the change of that rate. In a steady turn both chords turn alike and the offset
    cancels; entering or leaving a turn it does not. The rate at a vertex is its turn over the time
    between the middles of its two steps (keyframes are not evenly spaced in time: a turn per step
    varies with them, a rate does not), and a step's mean rate that of its two end vertices. The last
    step's end vertex is the newest keyframe, whose turn waits for the next step: its rate is taken as
    the one before it (the rate carried on), so a turn that ends there adds up to a quarter of dt x
    the rate to this pair, uncounted (about 0.3 deg at 0.3 s and 5 deg/s: 0.1 m at 20 m steps, once a
    turn). inf where a bound is unknown, a turn undefined, or the window too short."""
    if len(w.time_s) < 6:
        return math.inf
    dt = float(np.maximum.reduce(w.timing[-5:]))  # keyframes k-5 .. k-1: the chords' ends
    turn = w.turn_rad[-4:].tolist()  # rows k-4 .. k-1: the turns at the vertices k-5 .. k-2
    if not math.isfinite(dt) or max(abs(v) for v in turn) >= math.pi:
        return math.inf
    t = w.time_s[-6:].tolist()  # keyframes k-6 .. k-1
    if not t[0] < t[1] < t[2] < t[3] < t[4] < t[5]:
        return math.inf
    # the rate at each vertex: the turn over the time between its steps' middles, (t[i+2] - t[i]) / 2
    rate = [2 * turn[i] / (t[i + 2] - t[i]) for i in range(4)]
    before_chord, after_chord = _chord_sides(w, w.turn_g)
    # each side's mean rate: over a chord of two steps where its neighbouring pair is steady, else over
    # the single step (as `_pair_excess` measures it)
    # before: the steps into keyframes k-4 and k-3, or k-3 alone; after: those into k-2 and k-1 (the
    # newest vertex's rate carried on), or k-2 alone
    before = (rate[0] + 2 * rate[1] + rate[2]) / 4 if before_chord else (rate[1] + rate[2]) / 2
    after = (rate[2] + 3 * rate[3]) / 4 if after_chord else (rate[2] + rate[3]) / 2
    err = math.degrees(dt * abs(after - before))
    return err if math.isfinite(err) else math.inf


def _course_offset(course_dot: complex, yaw0_deg: float) -> float | None:
    """The angle from the GPS course to the camera's, degrees clockwise: the least-squares rotation of
    the straight steps' GPS displacements onto the camera's (each step compared with its own, so a turn
    between two legs does not tilt a chord), less the first camera's compass yaw, since CT is in that
    camera's frame, whose top edge points at `yaw0`. Constant while GPS is genuine (mounting,
    declination); None without a straight, steady step."""
    if course_dot == 0:
        return None
    rotation_deg = math.degrees(cmath.phase(course_dot))
    return (rotation_deg - yaw0_deg + 180.0) % 360.0 - 180.0


def _first_yaw(w: FlightArrays) -> float:
    """The first camera's compass heading, from every keyframe's yaw carried back to the first through
    VO's rotations (VO is good to hundredths of a degree between keyframes; one yaw sample interpolated
    in a turn may be degrees off, or missing). NaN when fewer than half the keyframes have a yaw.
    Carrying back adds VO's counter-clockwise turn since the first keyframe: each keyframe's yaw comes
    carried back to the flight's first (`yaw_back`), and the window's first `rot` brings the sum
    forward to its own first. The window's sums are differences of the running ones."""
    first = w.yaw_back[0]
    if 2 * (w.yaw_count[-1] - w.yaw_count[0] + (first != 0)) < len(w.time_s):
        return math.nan
    return math.degrees(cmath.phase(complex(w.yaw_sum[-1] - w.yaw_sum[0] + first) / complex(w.rot[0])))


def _level_mismatch(w: FlightArrays, chain: ComplexArray) -> float | None:
    """log(h_last / h_first) as VO saw it (the product of the steps' height ratios) less the same from the
    altitude source. Near 0 over level ground; a slope or a ridge under the drone shows here, and there
    the altitude is not the height above the ground the camera sees."""
    h0, h1 = float(w.agl[0]), float(w.agl[-1])
    vo = abs(complex(chain[-1]))
    if not (h0 > 0 and h1 > 0 and vo > 0):
        return None
    return math.log(vo) - math.log(h1 / h0)


def _points(d: ComplexArray) -> ComplexArray:
    out = np.zeros(len(d) + 1, dtype=np.complex128)
    np.cumsum(d, out=out[1:])
    return out
