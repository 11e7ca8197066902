"""The command line's one table from flags to config keys: each flag sets its own key, parsed, and
every key it names exists (a renamed key fails here, not in a flight)."""

from __future__ import annotations

import pytest
from vospoof_companion.cli import (
    CHECK_FLAGS,
    REPLAY_FLAGS,
    RUN_FLAGS,
    SIMULATE_FLAGS,
    Flag,
    build_parser,
    overrides,
)
from vospoof_companion.config.loader import defaults
from vospoof_companion.sim.scenario import load_scenario

VALUES = {str: "udp:127.0.0.1:14551", int: "7", float: "1.5"}


def value_for(f: Flag) -> str:
    return f.choices[-1] if f.choices else VALUES[f.parse]  # type: ignore[index]


def lookup(tree: dict, dotted: str) -> object:
    for part in dotted.split("."):
        tree = tree[part]
    return tree


@pytest.mark.parametrize(
    "command,flags",
    [([], RUN_FLAGS), (["run"], RUN_FLAGS), (["check"], CHECK_FLAGS)],
)
def test_each_flag_sets_its_config_key(command, flags):
    argv = [*command, "--set", "log.statustext_rate_hz=2"]
    for f in flags:
        argv += [f.flag, value_for(f)]
    got = overrides(build_parser().parse_args(argv), flags)
    assert got == {"log.statustext_rate_hz": 2, **{f.key: f.parse(value_for(f)) for f in flags}}
    for f in flags:
        lookup(defaults(), f.key)  # the key exists in config/default.yaml


def test_replay_flags():
    argv = ["replay", "x.tlog", *(a for f in REPLAY_FLAGS for a in (f.flag, value_for(f)))]
    assert overrides(build_parser().parse_args(argv), REPLAY_FLAGS) == {"camera.clock_offset_s": 1.5}
    assert lookup(defaults(), "camera.clock_offset_s") is None  # estimated unless given


SIMULATED = {  # a plausible value of its own for each
    "spoof.rotation_deg": "30",
    "spoof.speed_ratio": "1.25",
    "spoof.onset_s": "60",
    "flight.speed_mps": "8",
    "flight.agl_m": "50",
    "gps.sigma_m": "0.5",
    "camera.clock_offset_s": "0.1",
    "seed": "7",
    "autopilot": "px4",
}


def test_simulate_flags_set_their_scenario_keys():
    assert {f.key for f in SIMULATE_FLAGS} == set(SIMULATED)
    argv = ["simulate", "clean", "--out", "o"]
    for f in SIMULATE_FLAGS:
        argv += [f.flag, SIMULATED[f.key]]
    got = overrides(build_parser().parse_args(argv), SIMULATE_FLAGS)
    assert got == {f.key: f.parse(SIMULATED[f.key]) for f in SIMULATE_FLAGS}
    sc = load_scenario("clean", got)
    for f in SIMULATE_FLAGS:
        assert lookup(sc, f.key) == f.parse(SIMULATED[f.key]), f.key


def test_a_flag_wins_over_a_set_of_its_own_key_and_an_absent_flag_sets_nothing():
    args = build_parser().parse_args(
        ["--set", "mavlink.connect=tcp:1.2.3.4:5760", "--connect", "udp:0.0.0.0:1"]
    )
    assert overrides(args, RUN_FLAGS) == {"mavlink.connect": "udp:0.0.0.0:1"}
    assert overrides(build_parser().parse_args([]), RUN_FLAGS) == {}
