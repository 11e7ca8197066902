"""The detector's defaults exist once, in vospoof_companion/config/default.yaml."""

import dataclasses
from pathlib import Path

import pytest
from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.config.loader import ConfigError, defaults
from vospoof_companion.detection import Detector
from vospoof_companion.detection.params import DetectorParams, shipped

ROOT = Path(__file__).resolve().parents[1]


def test_the_parameters_have_no_defaults_of_their_own():
    missing = dataclasses.MISSING
    assert all(
        f.default is missing and f.default_factory is missing for f in dataclasses.fields(DetectorParams)
    )


def test_the_shipped_parameters_are_the_packaged_yaml():
    assert shipped() == detector_params(load_config(None))
    assert Detector().params == shipped()  # as README shows: no arguments, the shipped defaults
    assert shipped().declare_measures == tuple(defaults()["detector"]["declare"]["measures"])
    assert shipped(window=15).window == 15 and shipped(window=15).bins == shipped().bins


def test_the_paper_config_still_loads_and_turns_course_and_speed_off():
    p = detector_params(load_config(ROOT / "configs" / "paper.yaml"))
    assert set(p.thresholds) == {"sedcp", "hod_ad", "hod_td"} and p.declare_measures == ("sedcp",)
    assert p.distance_floor_m == 0.0


def test_a_section_missing_a_key_is_an_error_not_a_default():
    section = defaults()["detector"]
    del section["course"]["max_step_turn_deg"]
    with pytest.raises(ConfigError, match="max_step_turn_deg"):
        detector_params({"detector": section})
