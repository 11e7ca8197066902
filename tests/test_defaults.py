"""Every default is in config/default.yaml, and only there: the parameter classes built from a section
give no default of their own to a key the YAML has (one would silently differ from it one day)."""

from __future__ import annotations

import dataclasses
import math

from vospoof_companion.config.build import detector_params, shipped_settings
from vospoof_companion.config.loader import defaults, load_config
from vospoof_companion.config.sections import FailsafeConfig, RecordSettings
from vospoof_companion.detection.course_speed import CourseSpeed
from vospoof_companion.pipeline.lag import LagParams
from vospoof_companion.pipeline.pipeline import PipelineParams
from vospoof_companion.vo.odometry import VoParams


def defaulted(cls: type) -> set[str]:
    return {
        f.name
        for f in dataclasses.fields(cls)
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    }


def test_no_class_repeats_a_default_of_the_yaml():
    y = defaults()
    gps = {f"gps_{k}" for k in y["gps"]}  # gps.latency_s -> PipelineParams.gps_latency_s
    sections = {
        VoParams: set(y["vo"]),
        PipelineParams: set(y["pipeline"]) | gps | {"stabilized", "lag"},
        LagParams: set(y["gps"]["estimate_latency"]),
        FailsafeConfig: set(y["failsafe"]),
        RecordSettings: set(y["record"]),
    }
    for cls, keys in sections.items():
        assert not defaulted(cls) & keys, (cls.__name__, defaulted(cls) & keys)


def test_the_shipped_settings_are_the_yaml():
    s = shipped_settings()
    y = defaults()
    assert (s.vo.work_width, s.vo.keyframe_overlap) == (y["vo"]["work_width"], y["vo"]["keyframe_overlap"])
    assert s.pipeline.gps_latency_s == y["gps"]["latency_s"]
    assert s.pipeline.lag.trusted_s == y["gps"]["estimate_latency"]["trusted_s"]


def test_course_and_speed_learn_against_the_yaml_thresholds_and_without_one_against_none():
    """The window a reference is not learned from departs from it by more than the measure's own
    threshold (1.2 degrees, 0.04 as shipped: it was 2.0 and 0.05 in the code); a dropped measure (null)
    learns from every window."""
    shipped = CourseSpeed(detector_params(defaults()))
    y = defaults()["detector"]["thresholds"]
    assert (shipped.course._accept, shipped.speed._accept) == (y["course"], y["speed"])
    dropped = {"thresholds": {"course": None, "speed": None}, "declare": {"measures": ["sedcp", "turn"]}}
    none = CourseSpeed(detector_params(load_config(overrides={"detector": dropped})))
    assert none.course._accept == none.speed._accept == math.inf
