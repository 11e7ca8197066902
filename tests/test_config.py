"""Configuration files are real YAML files; errors name the file, the key and the value."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
from vospoof_companion.config import ConfigError, load_config
from vospoof_companion.config.build import detector_params, pipeline_params, settings
from vospoof_companion.detection.params import PAPER_MEASURES

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def write(tmp_path, text, name="config.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_are_the_papers_method_plus_course_speed_and_turn():
    cfg = load_config()
    p = detector_params(cfg, "defaults")
    assert p.window == 9 and p.bins == 8 and p.fit == "endpoints" and p.votes == 5
    assert {m: p.thresholds[m] for m in PAPER_MEASURES} == {"sedcp": 0.31, "hod_ad": 0.002, "hod_td": 0.13}
    assert p.declare_measures == ("sedcp", "course", "speed", "turn")
    assert p.declare_immediate == ("course_cusum", "speed_cusum", "turn_cusum")
    assert p.course_offset_deg is None and p.speed_log_scale is None  # learned in flight


def test_paper_config_is_the_paper_exactly():
    p = detector_params(load_config("configs/paper.yaml"), "configs/paper.yaml")
    assert dict(p.thresholds) == {"sedcp": 0.31, "hod_ad": 0.002, "hod_td": 0.13}
    assert p.declare_measures == ("sedcp",) and p.declare_immediate == ()
    assert not pipeline_params(load_config("configs/paper.yaml")).lag.enabled


@pytest.mark.parametrize(
    "text,message",
    [
        ("detector:\n  course:\n    offset_deg: east\n", "detector.course.offset_deg: got 'east'"),
        ("detector:\n  speed:\n    allowance: -1\n", "detector.speed.allowance: got -1"),
        ("detector:\n  learn:\n    min_windows: 0\n", "detector.learn.min_windows: got 0"),
        ("detector:\n  declare:\n    immediate: [bogus]\n", "detector.declare.immediate: got ['bogus']"),
        ("gps:\n  estimate_latency:\n    max_s: -1\n", "gps.estimate_latency"),
        ("vo:\n  max_fps: 0.5\n", "'vo.max_fps' must be 0 (every frame) or in [1, 1000], got 0.5"),
        ("vo:\n  max_fps: .nan\n", "'vo.max_fps' must be 0 (every frame) or in [1, 1000], got nan"),
    ],
)
def test_beyond_the_paper_keys_are_checked(tmp_path, text, message):
    f = write(tmp_path, text)
    with pytest.raises(ConfigError, match=re.escape(message)):
        settings(load_config(f), str(f))


def test_file_overrides_defaults_and_flags_override_the_file(tmp_path):
    f = write(tmp_path, "detector:\n  window: 15\n  thresholds:\n    hod_ad: null\n")
    cfg = load_config(f, {"detector.window": 21})
    p = detector_params(cfg, str(f))
    assert p.window == 21
    assert "hod_ad" not in p.thresholds and p.thresholds["sedcp"] == 0.31


@pytest.mark.parametrize(
    "text,needle",
    [
        ("detector:\n  windw: 9\n", "unknown key 'detector.windw'"),
        ("detecter:\n  window: 9\n", "unknown key 'detecter'"),
        ("detector:\n  window: nine\n", "'detector.window' must be a number, got 'nine'"),
        ("detector:\n  window: 9.5\n", "'detector.window' must be a whole number, got 9.5"),
        ("detector:\n  declare: [sedcp]\n", "'detector.declare' must be a section"),
        ("detector:\n  declare:\n    measures: sedcp\n", "'detector.declare.measures' must be a list"),
        ("- a\n- b\n", "expected a mapping"),
        ("detector: {window: [\n", "not valid YAML"),
    ],
)
def test_bad_files_name_the_file_key_and_value(tmp_path, text, needle):
    f = write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert str(f) in str(e.value) and needle in str(e.value)


def test_out_of_range_values_name_the_file_key_and_value(tmp_path):
    f = write(tmp_path, "detector:\n  window: 8\n")
    with pytest.raises(ConfigError, match=r"config\.yaml: detector\.window: got 8, expected an odd integer"):
        detector_params(load_config(f), str(f))


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")


def test_cli_reports_config_errors_and_exits_2(tmp_path):
    """What the operator sees: exit status 2 and, on stderr, the file and the key at fault."""
    f = write(tmp_path, "detector:\n  bogus: 1\n")
    cli = [sys.executable, "-m", "vospoof_companion", "scenarios", "clean", "--windows", "9"]
    r = subprocess.run([*cli, "--config", str(f)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert f"configuration: {f}: unknown key 'detector.bogus'" in r.stderr


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_example_configs_are_valid_in_every_section(path):
    settings(load_config(path), str(path))


def test_the_example_configs_are_there_to_check():
    assert list(CONFIGS.glob("*.yaml"))
