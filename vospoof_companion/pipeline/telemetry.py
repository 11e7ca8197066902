"""Telemetry samples on the Unix time base of the data, and short time series to interpolate them."""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from vospoof_companion.detection.types import GpsFix
from vospoof_companion.geometry.angles import wrap_deg


@dataclass(frozen=True)
class GpsSample:
    """A GPS fix (GPS_RAW_INT) as received: `time_s` is its time stamp on the data's time base; the
    moment it describes is the receiver's latency earlier (the pipeline applies that when it looks up)."""

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    fix_type: int
    eph_m: float | None = None


@dataclass(frozen=True)
class AttitudeSample:
    time_s: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float


@dataclass(frozen=True)
class AltitudeSample:
    """Height above the ground (or home) from a source the spoofer does not control (baro, rangefinder)."""

    time_s: float
    agl_m: float


@dataclass(frozen=True)
class RangeSample(AltitudeSample):
    """A downward rangefinder in range (DISTANCE_SENSOR): the slant range along the airframe's down
    axis in `agl_m`, which the pipeline levels with the attitude and prefers while fresh."""


@dataclass(frozen=True)
class ArmedSample:
    """Whether the vehicle's motors are armed (its autopilot's HEARTBEAT; no time field: stamped at
    arrival). Disarmed, it is on the ground or carried: its attitude estimator may still be settling."""

    time_s: float
    armed: bool


@dataclass(frozen=True)
class IntegritySample:
    """GNSS_INTEGRITY: the receiver's own view of its signal (no time field: stamped at arrival)."""

    time_s: float
    receiver: int  # GNSS_INTEGRITY.id
    spoofing_state: int  # GPS_SPOOFING_STATE: UNKNOWN 0, NOT_SPOOFED 1, MITIGATED 2, DETECTED 3
    jamming_state: int  # GPS_JAMMING_STATE: UNKNOWN 0, NOT_JAMMED 1, MITIGATED 2, DETECTED 3


# what the vehicle's telemetry gives the pipeline: `Pipeline.add` takes each by its type
TelemetrySample = GpsSample | AttitudeSample | AltitudeSample | RangeSample | IntegritySample | ArmedSample

S = TypeVar("S", GpsSample, AttitudeSample, AltitudeSample)


class Series(Generic[S]):
    """The last `span_s` seconds of samples, kept in time order (late arrivals are inserted in place)."""

    def __init__(self, span_s: float = 30.0) -> None:
        self.span_s = span_s
        self._times: deque[float] = deque()
        self._items: deque[S] = deque()

    def add(self, s: S) -> None:
        if self._times and s.time_s <= self._times[-1]:
            if s.time_s == self._times[-1]:
                self._items[-1] = s
                return
            i = bisect.bisect_left(list(self._times), s.time_s)
            if i < len(self._times) and self._times[i] == s.time_s:
                return
            self._times.insert(i, s.time_s)
            self._items.insert(i, s)
        else:
            self._times.append(s.time_s)
            self._items.append(s)
        while self._times and self._times[0] < self._times[-1] - self.span_s:
            self._times.popleft()
            self._items.popleft()

    @property
    def latest(self) -> S | None:
        return self._items[-1] if self._items else None

    @property
    def items(self) -> list[S]:
        """Every sample kept, in time order."""
        return list(self._items)

    def bracket(self, t: float, max_gap_s: float) -> tuple[S, S, float] | None:
        """The samples either side of `t` (no further apart than `max_gap_s`) and the fraction of the way
        from the first to the second; None when `t` is not covered."""
        times = self._times
        if not times or t < times[0] or t > times[-1]:
            return None
        i = bisect.bisect_left(times, t)
        if times[i] == t:
            return self._items[i], self._items[i], 0.0
        t0, t1 = times[i - 1], times[i]
        if t1 - t0 > max_gap_s:
            return None
        return self._items[i - 1], self._items[i], (t - t0) / (t1 - t0)


def interpolate_gps(series: Series[GpsSample], t: float, max_gap_s: float) -> GpsFix | None:
    """The fix at stamp time `t`, between the fixes either side."""
    b = series.bracket(t, max_gap_s)
    if b is None:
        return None
    a, c, f = b
    return GpsFix(
        a.lat_deg + f * (c.lat_deg - a.lat_deg),
        a.lon_deg + f * (c.lon_deg - a.lon_deg),
        a.alt_m + f * (c.alt_m - a.alt_m),
        min(a.fix_type, c.fix_type),
    )


def extrapolate_gps(
    series: Series[GpsSample], t: float, max_gap_s: float, fit_s: float = 1.0
) -> GpsFix | None:
    """The track carried forward to `t` (just after the newest fix) by a straight line fitted to the
    fixes of the last `fit_s` seconds: a fitted velocity, not the difference of two noisy fixes."""
    latest = series.latest
    if latest is None or latest.fix_type < 3 or not 0 <= t - latest.time_s <= max_gap_s:
        return None
    recent = [s for s in series._items if s.time_s >= latest.time_s - fit_s and s.fix_type >= 3]
    if len(recent) < 3:
        return None
    ts = np.array([s.time_s for s in recent]) - latest.time_s
    out = []
    for values in ([s.lat_deg for s in recent], [s.lon_deg for s in recent], [s.alt_m for s in recent]):
        slope, intercept = np.polyfit(ts, np.array(values), 1)
        out.append(float(intercept + slope * (t - latest.time_s)))
    return GpsFix(out[0], out[1], out[2], latest.fix_type)


def interpolate_attitude(series: Series[AttitudeSample], t: float, max_gap_s: float) -> AttitudeSample | None:
    b = series.bracket(t, max_gap_s)
    if b is None:
        return None
    a, c, f = b
    dyaw = wrap_deg(c.yaw_deg - a.yaw_deg)
    return AttitudeSample(
        t,
        a.roll_deg + f * (c.roll_deg - a.roll_deg),
        a.pitch_deg + f * (c.pitch_deg - a.pitch_deg),
        (a.yaw_deg + f * dyaw) % 360.0,
    )


def interpolate_altitude(series: Series[AltitudeSample], t: float, max_gap_s: float) -> float | None:
    b = series.bracket(t, max_gap_s)
    if b is None:
        latest = series.latest
        # late or sparse altitude: the newest value, if recent, is better than none
        return latest.agl_m if latest is not None and abs(latest.time_s - t) <= max_gap_s else None
    a, c, f = b
    v = a.agl_m + f * (c.agl_m - a.agl_m)
    return v if math.isfinite(v) else None
