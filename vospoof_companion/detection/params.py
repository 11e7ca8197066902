"""Detector parameters, validated once so the core never sees a bad value.

Built from the `detector` section of the configuration (see `vospoof_companion/config/default.yaml`,
which documents every key). Errors name the key and the value.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

import yaml

PAPER_MEASURES = ("sedcp", "hod_ad", "hod_td")
# course and speed against references GPS does not control (compass, altitude), per window and
# accumulated by a CUSUM: see detection/course_speed.py
# and, through turns, each step's heading change on the GPS track against the camera's ("turn")
ABSOLUTE_MEASURES = ("course", "course_cusum", "speed", "speed_cusum", "turn", "turn_cusum")
MEASURES = PAPER_MEASURES + ABSOLUTE_MEASURES
# the GNSS receiver's own spoofing flag, the worst GNSS_INTEGRITY.spoofing_state over the window's
# keyframes (detection/receiver.py): a vote, not a measure of ours, so never calibrated
RECEIVER_MEASURES = ("gnss_spoofing",)


class ParamError(ValueError):
    """A detector parameter is out of range; the message names the key and the value."""


@dataclass(frozen=True)
class DetectorParams:
    """Every field is a key of the `detector` section of `vospoof_companion/config/default.yaml`, which
    holds the one set of defaults and says what each means: build with `from_mapping`, or start from
    `shipped()` and change fields."""

    window: int
    bins: int
    fit: str  # "endpoints" (the paper) | "least_squares"
    units: str  # "first_step" (the paper, Eq. 4) | "mean_step"
    thresholds: Mapping[str, float]
    declare_measures: tuple[str, ...]
    declare_combine: str  # a window votes when any / all of declare_measures flag it
    declare_votes: int  # 0: ceil(window / 2)
    declare_history: int  # 0: window
    clear_after: int  # 0: window consecutive clean windows
    min_gps_span_m: float
    min_vo_span: float  # in first-step units
    min_first_step: float  # normalised (pixels / focal length), i.e. a fraction of the height
    distance_floor_m: float  # SEDCP/HOD_TD flag only above this mean deviation per point
    floor_by_lever: bool  # ... that floor times window.floor_factor of the endpoint fit's lever
    declare_immediate: tuple[str, ...]  # any of these flags declares at once (the sequential tests)
    course_offset_deg: float | None  # the genuine GPS-to-camera course offset; None: learned
    course_allowance_deg: float  # CUSUM drift allowance, per metre of track
    course_allowance_mps: float  # ... and per second
    course_allowance_run_m: float  # ... and once per straight run
    max_step_turn_deg: float  # a step is straight when the track turns less than this into and out of it
    speed_log_scale: float | None  # the genuine log(GPS distance / VO distance); None: learned
    speed_allowance: float  # the speed CUSUM's drift allowance, per metre of track (a fraction)
    speed_allowance_mps: float  # ... and per second
    speed_allowance_run_m: float  # ... and once per run of contiguous steps
    speed_allowance_latency_s: float  # ... and this times the camera's speed change (a latency error)
    max_level_mismatch: float  # speed is judged only over level ground (see WindowResult)
    max_speed_change: float  # a step is steady when its speed is within this (log) of its neighbours'
    reference_span_m: float  # windows whose judged steps span less weigh proportionally less
    turn_allowance_deg: float  # the turn CUSUM's drift allowance, per metre of a pair (an angle)
    turn_allowance_pair_m: float  # ... but at least this a pair (its GPS noise is metres, whatever L)
    turn_allowance_run_m: float  # ... and once per run of consecutive pairs turning one way
    turn_min_step_m: float  # a pair of steps is judged for turn when both GPS steps are this long
    max_timing_s: float  # ... and the camera-to-GPS time offset is known to within this
    # ... or, pair by pair, where that bound times the change of the turn rate across the pair is at
    # most this share of turn_allowance_deg (0: only the flight-wide max_timing_s)
    turn_max_timing_share: float
    learn_s: float  # the trusted period after the first judged window, for learned references
    learn_min_windows: int
    learn_course_m: float  # ... and, for the course reference, this much straight track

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
        for key in (
            "course_allowance_deg",
            "course_allowance_mps",
            "course_allowance_run_m",
            "max_step_turn_deg",
            "speed_allowance",
            "speed_allowance_mps",
            "speed_allowance_run_m",
            "speed_allowance_latency_s",
            "max_level_mismatch",
            "max_speed_change",
            "turn_allowance_deg",
            "turn_allowance_pair_m",
            "turn_allowance_run_m",
            "turn_min_step_m",
            "max_timing_s",
            "turn_max_timing_share",
        ):
            v = getattr(self, key)
            _check(math.isfinite(v) and v >= 0, _KEYS[key], v, "a number >= 0")
        for key in ("learn_s", "learn_course_m"):
            v = getattr(self, key)
            _check(math.isfinite(v) and v >= 0, _KEYS[key], v, "a number >= 0")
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

    @functools.cached_property
    def paper_thresholds(self) -> tuple[tuple[str, float], ...]:
        """(measure, threshold) of the paper's measures in use: what each window flags itself."""
        return tuple((m, t) for m, t in self.thresholds.items() if m in PAPER_MEASURES)

    @functools.cached_property
    def turn_max_timing_deg(self) -> float:
        """The per-pair timing gate's limit: how far the offset's error may move a pair's excess."""
        return self.turn_max_timing_share * self.turn_allowance_deg

    @functools.cached_property
    def max_step_turn_rad(self) -> float:
        return math.radians(self.max_step_turn_deg)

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
        """Build from a complete `detector` section: the shipped one, with a user's file merged over
        it (the loader checks for unknown keys and types). A missing key is an error, not a default."""
        declare, course, speed, turn, learn = (
            section[k] for k in ("declare", "course", "speed", "turn", "learn")
        )
        return cls(
            window=int(section["window"]),
            bins=int(section["bins"]),
            fit=str(section["fit"]),
            units=str(section["units"]),
            thresholds={k: float(v) for k, v in section["thresholds"].items() if v is not None},
            declare_measures=tuple(declare["measures"]),
            declare_combine=str(declare["combine"]),
            declare_votes=int(declare["votes"]),
            declare_history=int(declare["history"]),
            clear_after=int(declare["clear_after"]),
            min_gps_span_m=float(section["min_gps_span_m"]),
            min_vo_span=float(section["min_vo_span"]),
            min_first_step=float(section["min_first_step"]),
            distance_floor_m=float(section["distance_floor_m"]),
            floor_by_lever=bool(section["floor_by_lever"]),
            declare_immediate=tuple(declare["immediate"]),
            course_offset_deg=_opt_float(course["offset_deg"], _KEYS["course_offset_deg"]),
            course_allowance_deg=float(course["allowance_deg"]),
            course_allowance_mps=float(course["allowance_mps"]),
            course_allowance_run_m=float(course["allowance_run_m"]),
            max_step_turn_deg=float(course["max_step_turn_deg"]),
            speed_log_scale=_opt_float(speed["log_scale"], _KEYS["speed_log_scale"]),
            speed_allowance=float(speed["allowance"]),
            speed_allowance_mps=float(speed["allowance_mps"]),
            speed_allowance_run_m=float(speed["allowance_run_m"]),
            speed_allowance_latency_s=float(speed["allowance_latency_s"]),
            max_level_mismatch=float(speed["max_level_mismatch"]),
            max_speed_change=float(section["max_speed_change"]),
            reference_span_m=float(section["reference_span_m"]),
            turn_allowance_deg=float(turn["allowance_deg"]),
            turn_allowance_pair_m=float(turn["allowance_pair_m"]),
            turn_allowance_run_m=float(turn["allowance_run_m"]),
            turn_min_step_m=float(turn["min_step_m"]),
            max_timing_s=float(turn["max_timing_s"]),
            turn_max_timing_share=float(turn["max_timing_share"]),
            learn_s=float(learn["trusted_s"]),
            learn_min_windows=int(learn["min_windows"]),
            learn_course_m=float(learn["course_m"]),
        )


def shipped(**changes: Any) -> DetectorParams:
    """The shipped defaults (`Detector()` uses them), with `changes` (field names) applied."""
    return dataclasses.replace(_shipped(), **changes) if changes else _shipped()


@functools.cache
def _shipped() -> DetectorParams:
    text = resources.files("vospoof_companion.config").joinpath("default.yaml").read_text()
    return DetectorParams.from_mapping(yaml.safe_load(text)["detector"])


_KEYS = {
    "course_offset_deg": "detector.course.offset_deg",
    "course_allowance_deg": "detector.course.allowance_deg",
    "course_allowance_mps": "detector.course.allowance_mps",
    "course_allowance_run_m": "detector.course.allowance_run_m",
    "max_step_turn_deg": "detector.course.max_step_turn_deg",
    "speed_log_scale": "detector.speed.log_scale",
    "speed_allowance": "detector.speed.allowance",
    "speed_allowance_mps": "detector.speed.allowance_mps",
    "speed_allowance_run_m": "detector.speed.allowance_run_m",
    "speed_allowance_latency_s": "detector.speed.allowance_latency_s",
    "max_level_mismatch": "detector.speed.max_level_mismatch",
    "max_speed_change": "detector.max_speed_change",
    "turn_allowance_deg": "detector.turn.allowance_deg",
    "turn_allowance_pair_m": "detector.turn.allowance_pair_m",
    "turn_allowance_run_m": "detector.turn.allowance_run_m",
    "turn_min_step_m": "detector.turn.min_step_m",
    "max_timing_s": "detector.turn.max_timing_s",
    "turn_max_timing_share": "detector.turn.max_timing_share",
    "learn_s": "detector.learn.trusted_s",
    "learn_min_windows": "detector.learn.min_windows",
    "learn_course_m": "detector.learn.course_m",
}


def _opt_float(v: Any, key: str) -> float | None:
    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
        raise ParamError(f"{key}: got {v!r}, expected null (learned in flight) or a number")
    return None if v is None else float(v)


def _check(ok: bool, key: str, value: object, expected: str) -> None:
    if not ok:
        raise ParamError(f"{key}: got {value!r}, expected {expected}")
