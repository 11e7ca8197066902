"""Simulated flights: scenario files (the shipped ones in `scenarios/`, or the user's), and the spoof
model that turns the true track into the GPS track."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from pymavlink.dialects.v20 import all as mav

from vospoof_companion.config.loader import ConfigError, load_layers

FloatArray = NDArray[np.float64]
AUTOPILOTS = ("ardupilot", "px4")
SPOOFING_STATES = {
    e.name for e in mav.enums["GPS_SPOOFING_STATE"].values() if not e.name.endswith("ENUM_END")
}


@cache
def _defaults() -> dict[str, Any]:
    data = yaml.safe_load(
        resources.files("vospoof_companion.sim.scenarios").joinpath("defaults.yaml").read_text()
    )
    assert isinstance(data, dict)
    return data


def shipped_scenarios() -> list[str]:
    return sorted(
        p.name[:-5]
        for p in resources.files("vospoof_companion.sim.scenarios").iterdir()
        if p.name.endswith(".yaml") and p.name != "defaults.yaml"
    )


def load_scenario(name_or_path: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A shipped scenario by name, or a YAML file by path, over the defaults, then `overrides`."""
    path = Path(name_or_path)
    if not path.is_file():
        if name_or_path not in shipped_scenarios():
            raise ConfigError(
                f"unknown scenario {name_or_path!r}: not a file, and not one of "
                f"{', '.join(shipped_scenarios())}"
            )
        path = Path(str(resources.files("vospoof_companion.sim.scenarios").joinpath(name_or_path + ".yaml")))
    sc = load_layers(copy.deepcopy(_defaults()), path, overrides)
    _validate(sc, str(path))
    return sc


def _validate(sc: dict[str, Any], source: str) -> None:
    def need(ok: bool, key: str, expected: str) -> None:
        if not ok:
            value = sc
            for part in key.split("."):
                value = value[part]
            raise ConfigError(f"{source}: '{key}' must be {expected}, got {value!r}")

    f, c, g, s = sc["flight"], sc["camera"], sc["gps"], sc["spoof"]
    need(f["agl_m"] > 5, "flight.agl_m", "> 5")
    need(f["speed_mps"] > 0, "flight.speed_mps", "> 0")
    need(len(f["legs"]) > 0 and all(len(p) == 2 for p in f["legs"]), "flight.legs", "a list of [east, north]")
    need(c["fps"] > 0, "camera.fps", "> 0")
    r = sc["rangefinder"]
    need(r["rate_hz"] >= 0, "rangefinder.rate_hz", ">= 0 (0: none)")
    need(r["max_m"] > 0.2, "rangefinder.max_m", "> 0.2")
    need(10 < c["hfov_deg"] < 170, "camera.hfov_deg", "between 10 and 170")
    need(g["rate_hz"] > 0, "gps.rate_hz", "> 0")
    need(0 <= g["latency_s"] < 2, "gps.latency_s", "in [0, 2)")
    need(s["onset_s"] is None or s["onset_s"] >= 0, "spoof.onset_s", "null or >= 0")
    need(s["speed_ratio"] > 0, "spoof.speed_ratio", "> 0")
    need(s["step_m"] > 0, "spoof.step_m", "> 0")
    need(s["turn_ratio"] > 0, "spoof.turn_ratio", "> 0")
    need(s["jump_m"] >= 0, "spoof.jump_m", ">= 0")
    need(s["drift_mps"] >= 0, "spoof.drift_mps", ">= 0")
    need(all(len(b) == 2 for b in s["bends"]), "spoof.bends", "a list of [seconds after onset, degrees]")
    need(sc["autopilot"] in AUTOPILOTS, "autopilot", f"one of {', '.join(AUTOPILOTS)}")
    need(
        all(len(e) == 2 and f"GPS_SPOOFING_STATE_{e[1]}" in SPOOFING_STATES for e in g["integrity"]),
        "gps.integrity",
        "a list of [seconds after the start, UNKNOWN | NOT_SPOOFED | MITIGATED | DETECTED]",
    )


def _turned_deg(d: NDArray[np.complex128], after: NDArray[np.bool_]) -> FloatArray:
    """How far the track's direction has turned (degrees, counter-clockwise) since the onset, sample by
    sample; where it does not move (a hover) its last direction holds."""
    moving = np.abs(d) > 1e-6
    last = np.maximum.accumulate(np.where(moving, np.arange(len(d)), 0))
    heading = np.degrees(np.unwrap(np.angle(d[last])))
    first = int(np.argmax(after & moving)) if (after & moving).any() else 0
    return heading - heading[first]


def spoofed_track(
    times: FloatArray, east: FloatArray, north: FloatArray, spoof: Mapping[str, Any], t_start: float
) -> tuple[FloatArray, FloatArray]:
    """The GPS track: the true one until the onset; after it each true displacement is turned clockwise
    by the spoof's angle at that moment and scaled by its speed ratio. Samples must be dense. The angle
    includes (turn_ratio - 1) x how far the true track has turned since the onset, so that the GPS track
    turns turn_ratio times as much as the true one (an exaggerated or shrunk turn). On top, a jump
    (`jump_m` at once) and a drift (`drift_mps` from the onset on), both towards `offset_bearing_deg`:
    a spoofer capturing the receiver with a step, or pulling it off slowly."""
    onset = spoof["onset_s"]
    if onset is None:
        return east.copy(), north.copy()
    t_on = t_start + float(onset)
    d = np.diff(east + 1j * north, prepend=east[0] + 1j * north[0])
    after = times >= t_on
    dist = np.cumsum(np.where(after, np.abs(d), 0.0))
    angle = np.full(len(times), float(spoof["rotation_deg"]))
    angle += float(spoof["rate_deg_per_step"]) * np.floor(dist / float(spoof["step_m"]))
    for t_b, deg in spoof["bends"]:
        angle[times >= t_on + float(t_b)] += float(deg)
    if float(spoof["turn_ratio"]) != 1.0:
        angle -= (float(spoof["turn_ratio"]) - 1.0) * np.where(after, _turned_deg(d, after), 0.0)
    turned = d * np.exp(-1j * np.radians(angle)) * float(spoof["speed_ratio"])
    track = east[0] + 1j * north[0] + np.cumsum(np.where(after, turned, d))
    since = np.where(after, times - t_on, 0.0)
    track = track + _towards(spoof) * np.where(after, float(spoof["drift_mps"]) * since, 0.0)
    track = track + jump_offset(times, spoof, t_start)
    return track.real, track.imag


def jump_offset(times: FloatArray, spoof: Mapping[str, Any], t_start: float) -> NDArray[np.complex128]:
    """The spoof's jump alone (east + i north, metres) at each time: a step, which a receiver's Doppler
    velocity and an EKF's velocity never show (the EKF resets its position to it)."""
    onset = spoof["onset_s"]
    if onset is None or not float(spoof["jump_m"]):
        return np.zeros(len(times), dtype=np.complex128)
    after = times >= t_start + float(onset)
    return _towards(spoof) * np.where(after, float(spoof["jump_m"]), 0.0)


def _towards(spoof: Mapping[str, Any]) -> complex:
    bearing = np.radians(float(spoof["offset_bearing_deg"]))
    return complex(np.sin(bearing), np.cos(bearing))  # east + i north
