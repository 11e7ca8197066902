"""Course and speed against references a GPS spoofer does not control: the compass and the altitude.

The paper's measures compare shapes after a conformal fit, which absorbs any rotation and scale constant
inside the window: a sustained redirection or speed change is invisible once its onset has left the
window. But the fit's rotation, less the compass yaw, is the angle between the GPS course and the
camera's (`WindowResult.course_offset_deg`), and its scale, with the height above ground, is GPS distance
over camera distance (`WindowResult.log_scale`). Both are constant while GPS is genuine (camera mounting,
declination, altitude bias), so each is compared with a reference learned over a trusted period after the
first judged window (or configured), per window ("course", "speed") and accumulated by a CUSUM
("course_cusum", "speed_cusum") so that a 1 deg redirection adds up and stays flagged while it lasts.

A window spanning less than `reference_span_m` weighs proportionally less: its angle and scale are
noisier (GPS noise over a shorter chord), which at stops and turns on the spot would otherwise look like
departures; below `MIN_WEIGHT` a window is not judged for course and speed at all. Course is judged only
where the camera's track is nearly straight (`track_turn_deg`): in a turn, a residual GPS-to-camera time
offset turns the GPS course by the turn rate times the offset. Speed is judged only over level ground
(`level_mismatch`), where the altitude is the height of the ground the camera sees.
"""

from __future__ import annotations

import dataclasses
import math
import statistics

from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.sequential import Cusum
from vospoof_companion.detection.types import WindowResult

# windows spanning less than this fraction of `reference_span_m` (hover, slow flight) are not judged for
# course and speed, nor learned from: their angle and scale are mostly GPS noise
MIN_WEIGHT = 0.3
PROVISIONAL = 3  # windows before a reference being learned is used


class Reference:
    """A genuine-GPS constant: configured, or learned as the median over the trusted period's windows.

    While it is being learned, the median so far (from `PROVISIONAL` windows on) is the reference, so a
    spoof that starts soon after take-off is judged too; a window departing from it by more than `accept`
    is judged but not learned from. Angles (`angle`) are taken relative to the first sample, so a camera
    mounted backwards (+-180) is fine.
    """

    def __init__(
        self, fixed: float | None, learn_s: float, min_windows: int, accept: float, angle: bool = False
    ) -> None:
        self.value = fixed
        self._learn_s, self._min, self._accept, self._angle = learn_s, min_windows, accept, angle
        self._samples: list[float] = []

    def departure(self, t0: float, t: float, x: float) -> tuple[float | None, bool]:
        """x less the reference (None: too early to tell) at window time t (t0: the first judged
        window's), and whether the reference has just become final."""
        if self.value is not None:
            return self._less(x, self.value), False
        ref = self._median() if len(self._samples) >= PROVISIONAL else None
        dev = None if ref is None else self._less(x, ref)
        if dev is None or abs(dev) <= self._accept:
            self._samples.append(x)
        if t - t0 > self._learn_s and len(self._samples) >= self._min:
            self.value = self._median()
            return dev, True
        return dev, False

    def _median(self) -> float:
        return median(self._samples, self._angle)

    def _less(self, x: float, ref: float) -> float:
        return _wrap(x - ref) if self._angle else x - ref


class CourseSpeed:
    """Adds the course and speed measures to judged windows, fed in order (state: references, CUSUMs)."""

    def __init__(self, params: DetectorParams) -> None:
        p = self.p = params
        t = p.thresholds
        self.course = Reference(
            p.course_offset_deg, p.learn_s, p.learn_min_windows, t.get("course", 2.0), angle=True
        )
        self.speed = Reference(p.speed_log_scale, p.learn_s, p.learn_min_windows, t.get("speed", 0.05))
        # one window adds less than the CUSUM's threshold: an outlier cannot declare alone, two can
        self._course_cusum = Cusum(p.course_allowance_deg, p.thresholds.get("course_cusum", math.inf))
        self._speed_cusum = Cusum(p.speed_allowance, p.thresholds.get("speed_cusum", math.inf))
        self._t0: float | None = None
        self._use_course = bool({"course", "course_cusum"} & set(p.thresholds))
        self._use_speed = bool({"speed", "speed_cusum"} & set(p.thresholds))
        self.just_learned: dict[str, float] = {}

    def update(self, w: WindowResult) -> WindowResult:
        self.just_learned = {}
        if not w.judged or not (self._use_course or self._use_speed):
            return w
        if self._t0 is None:
            self._t0 = w.center_time_s
        weight = min(1.0, (w.gps_span_m or 0.0) / self.p.reference_span_m)
        extra: dict[str, float] = {}
        if weight < MIN_WEIGHT:
            return w
        if self._use_course and w.course_offset_deg is not None and _straight(w, self.p.max_turn_deg):
            dev = self._departure(self.course, "course_offset_deg", w, w.course_offset_deg)
            if dev is not None:
                extra["course"] = abs(dev * weight)
                extra["course_cusum"] = self._course_cusum.update(dev * weight)
        if self._use_speed and w.log_scale is not None and _level(w, self.p.max_level_mismatch):
            dev = self._departure(self.speed, "speed_log_scale", w, w.log_scale)
            if dev is not None:
                extra["speed"] = abs(dev * weight)
                extra["speed_cusum"] = self._speed_cusum.update(dev * weight)
        if not extra:
            return w
        flags = {m: v > self.p.thresholds[m] for m, v in extra.items() if m in self.p.thresholds}
        return dataclasses.replace(w, measures={**w.measures, **extra}, flags={**w.flags, **flags})

    def _departure(self, ref: Reference, name: str, w: WindowResult, x: float) -> float | None:
        """x less its reference, or None while too few windows have been seen to tell."""
        dev, final = ref.departure(self._t0 or 0.0, w.center_time_s, x)
        if final:
            self.just_learned[name] = float(ref.value)  # type: ignore[arg-type]
        return dev


def median(values: list[float], angle: bool = False) -> float:
    """The median; of angles (degrees), taken relative to the first so that +-180 does not split them."""
    if not angle:
        return statistics.median(values)
    first = values[0]
    return _wrap(first + statistics.median(_wrap(v - first) for v in values))


def _straight(w: WindowResult, max_turn_deg: float) -> bool:
    return w.track_turn_deg is not None and w.track_turn_deg <= max_turn_deg


def _level(w: WindowResult, max_mismatch: float) -> bool:
    return w.level_mismatch is not None and abs(w.level_mismatch) <= max_mismatch


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0
