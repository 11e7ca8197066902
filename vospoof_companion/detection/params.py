"""Detector parameters, validated once so the core never sees a bad value.

Built from the `detector` section of the configuration (see `vospoof_companion/config/default.yaml`,
which documents every key). Errors name the key and the value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

PAPER_MEASURES = ("sedcp", "hod_ad", "hod_td")
# course and speed against references GPS does not control (compass, altitude), per window and
# accumulated by a CUSUM: see detection/course_speed.py
ABSOLUTE_MEASURES = ("course", "course_cusum", "speed", "speed_cusum")
MEASURES = PAPER_MEASURES + ABSOLUTE_MEASURES
# the GNSS receiver's own spoofing flag, the worst GNSS_INTEGRITY.spoofing_state over the window's
# keyframes (detection/receiver.py): a vote, not a measure of ours, so never calibrated
RECEIVER_MEASURES = ("gnss_spoofing",)
PAPER_THRESHOLDS = {"sedcp": 0.31, "hod_ad": 0.002, "hod_td": 0.13}


class ParamError(ValueError):
    """A detector parameter is out of range; the message names the key and the value."""


@dataclass(frozen=True)
class DetectorParams:
    window: int = 9
    bins: int = 8
    fit: str = "endpoints"  # "endpoints" (the paper) | "least_squares"
    units: str = "first_step"  # "first_step" (the paper, Eq. 4) | "mean_step"
    thresholds: Mapping[str, float] = field(default_factory=lambda: dict(PAPER_THRESHOLDS))
    declare_measures: tuple[str, ...] = ("sedcp",)
    declare_combine: str = "any"  # a window votes when any / all of declare_measures flag it
    declare_votes: int = 0  # 0: ceil(window / 2)
    declare_history: int = 0  # 0: window
    clear_after: int = 0  # 0: window consecutive clean windows
    min_gps_span_m: float = 5.0
    min_vo_span: float = 0.5  # in first-step units
    min_first_step: float = 0.01  # normalised (pixels / focal length), i.e. 1 % of the height
    distance_floor_m: float = 0.0  # SEDCP/HOD_TD flag only above this mean deviation per point (0: the paper)
    declare_immediate: tuple[str, ...] = ()  # any of these flags declares at once (the sequential tests)
    course_offset_deg: float | None = None  # the genuine GPS-to-camera course offset; None: learned
    course_allowance_deg: float = 0.5  # CUSUM drift allowance
    max_turn_deg: float = 30.0  # course is judged only where the camera's track turns less than this
    speed_log_scale: float | None = None  # the genuine log(GPS distance / VO distance); None: learned
    speed_allowance: float = 0.03
    max_level_mismatch: float = 0.03  # speed is judged only over level ground (see WindowResult)
    reference_span_m: float = 100.0  # windows spanning less weigh proportionally less
    learn_s: float = 30.0  # the trusted period after the first judged window, for learned references
    learn_min_windows: int = 8

    def __post_init__(self) -> None:
        _check(
            self.window >= 3 and self.window % 2 == 1, "detector.window", self.window, "an odd integer >= 3"
        )
        _check(2 <= self.bins <= 360, "detector.bins", self.bins, "an integer in [2, 360]")
        _check(
            self.fit in ("endpoints", "least_squares"),
            "detector.fit",
            self.fit,
            "'endpoints' or 'least_squares'",
        )
        _check(
            self.units in ("first_step", "mean_step"),
            "detector.units",
            self.units,
            "'first_step' or 'mean_step'",
        )
        for name, value in self.thresholds.items():
            known = MEASURES + RECEIVER_MEASURES
            _check(name in known, f"detector.thresholds.{name}", value, f"one of {', '.join(known)}")
            _check(
                isinstance(value, (int, float)) and math.isfinite(value) and value >= 0,
                f"detector.thresholds.{name}",
                value,
                "a finite number >= 0",
            )
        _check(
            len(self.declare_measures) > 0 and all(m in self.thresholds for m in self.declare_measures),
            "detector.declare.measures",
            list(self.declare_measures),
            f"a non-empty list of measures that have thresholds ({', '.join(self.thresholds)})",
        )
        _check(
            all(m in self.thresholds for m in self.declare_immediate),
            "detector.declare.immediate",
            list(self.declare_immediate),
            f"a list of measures that have thresholds ({', '.join(self.thresholds)})",
        )
        for key in ("course_offset_deg", "speed_log_scale"):
            v = getattr(self, key)
            _check(
                v is None or (isinstance(v, (int, float)) and math.isfinite(v)),
                _KEYS[key],
                v,
                "null (learned in flight) or a number",
            )
        for key in ("course_allowance_deg", "max_turn_deg", "speed_allowance", "max_level_mismatch"):
            v = getattr(self, key)
            _check(math.isfinite(v) and v >= 0, _KEYS[key], v, "a number >= 0")
        learn = self.learn_s
        _check(math.isfinite(learn) and learn >= 0, _KEYS["learn_s"], learn, "a number >= 0")
        _check(
            self.learn_min_windows >= 1, _KEYS["learn_min_windows"], self.learn_min_windows, "an integer >= 1"
        )
        _check(
            self.declare_combine in ("any", "all"),
            "detector.declare.combine",
            self.declare_combine,
            "'any' or 'all'",
        )
        _check(
            0 <= self.declare_votes <= self.history,
            "detector.declare.votes",
            self.declare_votes,
            f"0 (ceil(window/2)) or 1..{self.history}",
        )
        _check(self.declare_history >= 0, "detector.declare.history", self.declare_history, "an integer >= 0")
        _check(self.clear_after >= 0, "detector.declare.clear_after", self.clear_after, "an integer >= 0")
        _check(
            math.isfinite(self.distance_floor_m) and self.distance_floor_m >= 0,
            "detector.distance_floor_m",
            self.distance_floor_m,
            "a number >= 0",
        )
        for key in ("min_gps_span_m", "min_vo_span", "min_first_step", "reference_span_m"):
            v = getattr(self, key)
            _check(math.isfinite(v) and v > 0, f"detector.{key}", v, "a number > 0")

    @property
    def half(self) -> int:
        return self.window // 2

    @property
    def votes(self) -> int:
        return self.declare_votes or math.ceil(self.window / 2)

    @property
    def history(self) -> int:
        return self.declare_history or self.window

    @property
    def clear_run(self) -> int:
        return self.clear_after or self.window

    @classmethod
    def from_mapping(cls, section: Mapping[str, Any]) -> DetectorParams:
        """Build from the config's `detector` section (already checked for unknown keys)."""
        declare = dict(section.get("declare", {}))
        course, speed, learn = (dict(section.get(k, {})) for k in ("course", "speed", "learn"))
        thresholds = {
            k: float(v) for k, v in dict(section.get("thresholds", PAPER_THRESHOLDS)).items() if v is not None
        }
        return cls(
            window=int(section.get("window", 9)),
            bins=int(section.get("bins", 8)),
            fit=str(section.get("fit", "endpoints")),
            units=str(section.get("units", "first_step")),
            thresholds=thresholds,
            declare_measures=tuple(declare.get("measures", ["sedcp"])),
            declare_combine=str(declare.get("combine", "any")),
            declare_votes=int(declare.get("votes", 0) or 0),
            declare_history=int(declare.get("history", 0) or 0),
            clear_after=int(declare.get("clear_after", 0) or 0),
            min_gps_span_m=float(section.get("min_gps_span_m", 5.0)),
            min_vo_span=float(section.get("min_vo_span", 0.5)),
            min_first_step=float(section.get("min_first_step", 0.01)),
            distance_floor_m=float(section.get("distance_floor_m", 0.0)),
            declare_immediate=tuple(declare.get("immediate", [])),
            course_offset_deg=_opt_float(course.get("offset_deg"), _KEYS["course_offset_deg"]),
            course_allowance_deg=float(course.get("allowance_deg", 0.5)),
            max_turn_deg=float(course.get("max_turn_deg", 30.0)),
            speed_log_scale=_opt_float(speed.get("log_scale"), _KEYS["speed_log_scale"]),
            speed_allowance=float(speed.get("allowance", 0.03)),
            max_level_mismatch=float(speed.get("max_level_mismatch", 0.03)),
            reference_span_m=float(section.get("reference_span_m", 100.0)),
            learn_s=float(learn.get("trusted_s", 30.0)),
            learn_min_windows=int(learn.get("min_windows", 8)),
        )


_KEYS = {
    "course_offset_deg": "detector.course.offset_deg",
    "course_allowance_deg": "detector.course.allowance_deg",
    "max_turn_deg": "detector.course.max_turn_deg",
    "speed_log_scale": "detector.speed.log_scale",
    "speed_allowance": "detector.speed.allowance",
    "max_level_mismatch": "detector.speed.max_level_mismatch",
    "learn_s": "detector.learn.trusted_s",
    "learn_min_windows": "detector.learn.min_windows",
}


def _opt_float(v: Any, key: str) -> float | None:
    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
        raise ParamError(f"{key}: got {v!r}, expected null (learned in flight) or a number")
    return None if v is None else float(v)


def _check(ok: bool, key: str, value: object, expected: str) -> None:
    if not ok:
        raise ParamError(f"{key}: got {value!r}, expected {expected}")
