"""The operating-characteristic campaign's flights (benchmarks/campaign.py): a seeded grid of conditions,
each flight a scenario of the simulator's (`sim/scenario.py`), flown as a point flight (the true motion
as keyframes, no images: `sim/point_flight.py`) or rendered and replayed (`sim/simulate.py`, then the
`replay` command's function), and judged under the shipped defaults and `configs/paper.yaml`.

A `CampaignFlight` is a task of the audit's runners (`audit/runners.py`: the local pool or a Dask
cluster), so it lives in the package, where a Dask worker can import it: picklable, it reads and writes
only its own folder, and a flight that cannot be flown is a result with the reason, never an exception.
Flight `i` of a kind is drawn from its own generator (seed, kind, i), so that a larger campaign (more
hours) holds the smaller one's flights unchanged and a resumed run flies only the new ones.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import shutil
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.config.loader import describe_source
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import DetectorOutput, Keyframe
from vospoof_companion.pipeline.timing import search_range_known
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_motion
from vospoof_companion.sim.scenario import load_scenario, spoofed_track
from vospoof_companion.sim.simulate import true_motion

CUSUMS = ("course_cusum", "speed_cusum", "turn_cusum")
SHAPES = ("line", "survey", "orbit", "corridor", "stops")
# the attack families, the sizes flown (the x axis of their curves) and the flight shapes they are
# flown on: the turning spoofs need turns; the others are flown where course and speed are judged
FAMILIES: Mapping[str, tuple[tuple[float, ...], str, tuple[str, ...]]] = {
    "redirection": ((0.5, 1.0, 2.0, 3.0, 5.0, 10.0), "deg", ("line", "survey", "stops", "corridor")),
    "velocity": ((1.02, 1.05, 1.1, 1.2, 1.3), "x", ("line", "survey", "stops", "corridor")),
    "drift": ((0.1, 0.3, 0.5, 1.0, 2.0, 3.0), "m/s", ("line", "survey", "stops", "corridor")),
    "jump": ((5.0, 10.0, 20.0, 50.0, 100.0), "m", ("line", "survey", "stops", "corridor")),
    "turn": ((0.8, 0.9, 0.95, 1.05, 1.1, 1.2), "x turn", ("orbit", "corridor")),
}
# the delays the detector must meet, each on flights of its own (the grid's are spread over shapes,
# heights and speeds): (family, size, shape, height, speed, leg length range, seconds)
GOALS: Mapping[str, tuple[str, float, str, float, float, tuple[float, float], float]] = {
    "x1.05 velocity on a line": ("velocity", 1.05, "line", 100.0, 10.0, (1400.0, 1400.0), 10.0),
    "x1.05 velocity on a 120 m survey": ("velocity", 1.05, "survey", 120.0, 10.0, (150.0, 250.0), 10.0),
    "1 deg redirection on a line": ("redirection", 1.0, "line", 100.0, 10.0, (1400.0, 1400.0), 10.0),
    "1 deg redirection on a 120 m survey": ("redirection", 1.0, "survey", 120.0, 10.0, (150.0, 250.0), 10.0),
}
OBSERVE_S = 180.0  # an attacked flight goes on this long after the onset; not declared by then: missed
DEPARTED_M = 0.01  # the spoofed GPS track is this far from the true one: it has departed from the truth
VIDEO_EXTENT_M = 500.0  # a rendered flight stays within about this (the ground is drawn at 0.25 m)
# the rendered camera: small and slow enough for hours of video on two cores (docs/operating_curve.md)
VIDEO_CAMERA = {"camera.width": 320, "camera.height": 240, "camera.fps": 5.0}


@dataclass(frozen=True)
class Condition:
    """What a flight is flown in: its route, height and speed, and the sensors' timing and texture."""

    shape: str
    agl_m: float
    speed_mps: float
    heading_deg: float
    duration_s: float  # the route is made this long (at cruise speed)
    leg_m: float  # survey legs, stops' legs, the line's length, the corridor's bend spacing, orbit radius
    hover_s: float  # at each waypoint (stops and surveys)
    sway_deg: float  # wind sway of the airframe; > 0 on a rendered flight: a strapdown camera
    ground_seed: int
    water: bool  # a textureless lake across the route (rendered flights)
    clock_offset_s: float  # the camera's clock against the autopilot's (rendered flights)
    gps_latency_s: float
    latency_configured: bool  # the receiver's latency given in the config (else estimated in flight)
    rangefinder: bool  # a downward rangefinder in the tlog (rendered flights)

    def label(self) -> str:
        return (
            f"{self.shape} {self.agl_m:.0f} m {self.speed_mps:.0f} m/s"
            f"{' sway' if self.sway_deg else ''}{' water' if self.water else ''}"
            f" latency {self.gps_latency_s:.2f} s{' (configured)' if self.latency_configured else ''}"
        )


@dataclass(frozen=True)
class Attack:
    family: str
    size: float  # in the family's unit (FAMILIES)
    onset_s: float  # after the start of the flight
    sign: float = 1.0  # redirection: clockwise (+1) or not
    bearing_deg: float = 90.0  # jump and drift: where the GPS is moved to

    def spoof(self) -> dict[str, Any]:
        """The scenario's `spoof` overrides for this attack."""
        s: dict[str, Any] = {"spoof.onset_s": self.onset_s}
        if self.family == "redirection":
            s["spoof.rotation_deg"] = self.sign * self.size
        elif self.family == "velocity":
            s["spoof.speed_ratio"] = self.size
        elif self.family == "drift":
            s.update({"spoof.drift_mps": self.size, "spoof.offset_bearing_deg": self.bearing_deg})
        elif self.family == "jump":
            s.update({"spoof.jump_m": self.size, "spoof.offset_bearing_deg": self.bearing_deg})
        elif self.family == "turn":
            s["spoof.turn_ratio"] = self.size
        else:
            raise ValueError(f"unknown attack family {self.family!r}")
        return s


@dataclass(frozen=True)
class Judgement:
    """One flight under one config."""

    declarations: int
    early: int  # declarations before the onset (on a clean flight: every declaration)
    delay_s: float | None  # from the onset to the first declaration after it (its window's last keyframe)
    by: tuple[str, ...] = ()  # what declared first (after the onset on an attacked flight)
    onset_error_s: float | None = None  # the declaration's reported onset less the true one
    # ... less the first moment the spoofed GPS departs from the truth (`first_departure`)
    departure_error_s: float | None = None
    cusum_peak: Mapping[str, float] = field(default_factory=dict)  # largest value / threshold, clean part
    first_false_s: float | None = None  # a false declaration's time after the start (to find its cause)
    first_false_by: tuple[str, ...] = ()


@dataclass(frozen=True)
class FlightResult:
    flight_id: str
    video: bool
    condition: Condition
    attack: Attack | None
    clean_s: float  # seconds flown clean: the whole flight, or up to the onset
    windows: int = 0
    judged: int = 0
    judgements: Mapping[str, Judgement] = field(default_factory=dict)  # by config name
    error: str = ""
    cpu_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> FlightResult:
        d = dict(d)
        d["condition"] = Condition(**d["condition"])
        d["attack"] = Attack(**d["attack"]) if d["attack"] else None
        d["judgements"] = {
            k: Judgement(**{**j, "by": tuple(j["by"]), "first_false_by": tuple(j["first_false_by"])})
            for k, j in d["judgements"].items()
        }
        return cls(**d)


@dataclass(frozen=True)
class CampaignFlight:
    """One flight of the campaign: a task of the audit's runners (`audit.runners.Task`)."""

    flight_id: str
    video: bool
    condition: Condition
    attack: Attack | None
    seed: int
    work_dir: str  # a rendered flight is simulated and replayed here, then deleted
    configs: tuple[tuple[str, str | None], ...]  # (name, config file or None for the shipped defaults)
    time_limit_s: float = 1800.0

    @property
    def key(self) -> str:
        return self.flight_id

    def run(self) -> FlightResult:
        t0 = time.process_time()
        try:
            result = _fly(self)
        except Exception as e:  # one flight that cannot be flown never stops the campaign
            result = self.failed(f"{type(e).__name__}: {e}", ran=True)
        return dataclasses.replace(result, cpu_s=round(time.process_time() - t0, 2))

    def failed(self, reason: str, ran: bool) -> FlightResult:
        return FlightResult(self.flight_id, self.video, self.condition, self.attack, 0.0, error=reason)


def scenario(flight: CampaignFlight) -> dict[str, Any]:
    """The flight as a scenario of the simulator (sim/scenarios/defaults.yaml's keys)."""
    c, start, legs, through = flight.condition, *route(flight.condition, flight.video)
    overrides: dict[str, Any] = {
        "name": flight.flight_id,
        "seed": flight.seed,
        "flight.agl_m": c.agl_m,
        "flight.speed_mps": c.speed_mps,
        "flight.start": list(start),
        "flight.legs": [list(p) for p in legs],
        "flight.pass_through": through,
        "flight.hover_s": c.hover_s,
        "ground.seed": c.ground_seed,
        "gps.latency_s": c.gps_latency_s,
        "gps.latency_configured": c.latency_configured,
    }
    if flight.video:
        overrides.update(VIDEO_CAMERA)
        overrides.update(
            {
                "flight.sway_deg": c.sway_deg,
                "camera.stabilized": c.sway_deg == 0.0,
                "camera.clock_offset_s": c.clock_offset_s,
                "rangefinder.rate_hz": 10.0 if c.rangefinder else 0.0,
            }
        )
        if c.water:
            overrides["ground.water"] = [_lake(legs, start)]
    if flight.attack is not None:
        overrides.update(flight.attack.spoof())
    return load_scenario("clean", overrides)


def route(c: Condition, video: bool) -> tuple[tuple[float, float], list[tuple[float, float]], bool]:
    """(start, waypoints, pass through) of the condition's shape, about `duration_s` long at cruise
    speed; a rendered flight's route folds back on itself to stay within VIDEO_EXTENT_M."""
    length = c.speed_mps * c.duration_s
    h = math.radians(c.heading_deg)
    rot = complex(math.sin(h), math.cos(h))  # the route's "north" turned to the heading

    def placed(pts: Sequence[complex]) -> list[tuple[float, float]]:
        return [(round((p * rot).real, 2), round((p * rot).imag, 2)) for p in pts]

    if c.shape == "orbit":
        r, n = c.leg_m, max(1, math.ceil(length / (2 * math.pi * c.leg_m)))
        ring = [
            complex(r * math.sin(a), r - r * math.cos(a)) for a in np.radians(np.arange(15, 360 * n + 1, 15))
        ]
        return (0.0, 0.0), placed(ring), True
    if c.shape == "corridor":  # a bend of 10-40 deg every leg_m, flown through, out and back
        rng = np.random.default_rng(c.ground_seed)
        out, p, course = [], 0j, 0.0
        for _ in range(max(2, math.ceil(min(length, 800.0 if video else 3000.0) / c.leg_m))):
            b = float(rng.uniform(10.0, 40.0)) * float(rng.choice([-1.0, 1.0]))
            course += -b if abs(course + b) > 60.0 else b
            p += c.leg_m * complex(math.sin(math.radians(course)), math.cos(math.radians(course)))
            out.append(p)
        return (0.0, 0.0), placed(_folded([0j, *out], length)), True
    if c.shape == "survey":  # a lawn-mower: legs of leg_m, 60 m apart, stopping and turning at each end
        across = max(2, int(VIDEO_EXTENT_M // 60)) if video else 10**9
        cols = [*range(min(across, 10**4)), *range(min(across, 10**4) - 2, 0, -1)]
        pts: list[complex] = []
        for k in range(math.ceil(length / (c.leg_m + 60.0))):
            y = c.leg_m if k % 2 == 0 else 0.0
            pts += [complex(60.0 * cols[k % len(cols)], y), complex(60.0 * cols[(k + 1) % len(cols)], y)]
        return (0.0, 0.0), placed(pts), False
    if c.shape == "stops":  # legs of leg_m at +-40 deg, a stop (and hover) at each waypoint
        pts, p, ahead = [], 0j, 1.0
        for j in range(max(1, math.ceil(length / c.leg_m))):
            p += c.leg_m * complex(
                math.sin(math.radians(40.0 if j % 2 else -40.0)), ahead * math.cos(math.radians(40.0))
            )
            if video and not 0.0 <= p.imag <= VIDEO_EXTENT_M:
                ahead = -ahead
            pts.append(p)
        return (0.0, 0.0), placed(pts), False
    if c.shape == "line":  # out and back along one line of leg_m (a stop and a turn at each end)
        return (0.0, 0.0), placed(_folded([0j, complex(0.0, c.leg_m)], length)), False
    raise ValueError(f"unknown shape {c.shape!r}")


def _folded(path: list[complex], length: float) -> list[complex]:
    """`path` (from its start) flown out and back until `length` is flown: its waypoints after the start."""
    step = sum(abs(b - a) for a, b in itertools.pairwise(path))
    out: list[complex] = []
    leg = path[1:]
    for j in range(max(1, math.ceil(length / step))):
        out += leg if j % 2 == 0 else path[-2::-1]
    return out


def _lake(legs: Sequence[tuple[float, float]], start: tuple[float, float]) -> list[list[float]]:
    """A 60 m lake across the route, a third of the way along its first leg."""
    e, n = start[0] + (legs[0][0] - start[0]) / 3.0, start[1] + (legs[0][1] - start[1]) / 3.0
    return [[e - 200.0, n - 30.0], [e + 200.0, n - 30.0], [e + 200.0, n + 30.0], [e - 200.0, n + 30.0]]


def _fly(flight: CampaignFlight) -> FlightResult:
    sc = scenario(flight)
    if flight.video:
        kfs, start, end = rendered_keyframes(flight, sc)
    else:
        kfs, start, end = point_keyframes(flight, sc)
    onset = None if flight.attack is None else start + flight.attack.onset_s
    departed = None if onset is None else first_departure(sc)
    base = FlightResult(
        flight.flight_id,
        flight.video,
        flight.condition,
        flight.attack,
        clean_s=round((end if onset is None else min(onset, end)) - start, 2),
    )
    judgements: dict[str, Judgement] = {}
    windows = judged = 0
    for name, path in flight.configs:
        outs = detect_flight(kfs, config_params(path))
        ws = [o.window for o in outs if o.window is not None]
        windows, judged = max(windows, len(ws)), max(judged, sum(w.judged for w in ws))
        judgements[name] = judge(outs, config_params(path), start, onset, departed)
    return dataclasses.replace(base, windows=windows, judged=judged, judgements=judgements)


def config_params(path: str | None, overrides: Mapping[str, Any] | None = None) -> DetectorParams:
    """The detector's parameters of the config at `path` (None: the shipped defaults), as each flight
    is judged under them; the benchmarks beside the campaign judge with the same. `overrides`: dotted
    config keys, as `--set` takes them (a None value, a benchmark's flag not given, is left out)."""
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    return detector_params(load_config(Path(path) if path else None, given), describe_source(path, given))


def point_keyframes(
    flight: CampaignFlight, sc: dict[str, Any], noise: NoiseModel | None = None, lag: bool = True
) -> tuple[list[Keyframe], float, float]:
    """The flight as keyframes without images. The camera's clock is the autopilot's here; the GPS
    latency the detector is not told is the part of it the config gets wrong (the shipped 0.1 s). Every
    turn is judged where the latency is configured (the timing then known: no error left); elsewhere
    the timing is bound by the latency estimator's search range, as the pipeline's is where the flight
    cannot tell the latency (`pipeline/timing.py`, `search_range_known`), and steady turns are judged
    pair by pair."""
    c = flight.condition
    config = load_config()
    told = c.gps_latency_s if c.latency_configured else float(config["gps"]["latency_s"])
    lag_s = c.gps_latency_s - told if lag else 0.0
    kfs = keyframes_from_motion(sc, noise, seed=flight.seed, gps_lag_s=lag_s)
    search = config["gps"]["estimate_latency"]
    bound = (
        0.0
        if c.latency_configured
        else search_range_known(told, search["min_s"], search["max_s"]).uncertainty_s
    )
    kfs = [dataclasses.replace(k, timing_s=bound) for k in kfs]
    start = float(sc["start_unix_s"])
    return kfs, start, kfs[-1].time_s if kfs else start


def rendered_keyframes(flight: CampaignFlight, sc: dict[str, Any]) -> tuple[list[Keyframe], float, float]:
    """Simulated (tlog and video) and replayed as `vospoof-companion replay` would, under the shipped
    defaults and the flight's replay.yaml (its camera; its latency where configured); its files are
    deleted after (hours of video would fill the disk)."""
    from vospoof_companion.replay.replay import replay
    from vospoof_companion.sim.simulate import simulate

    folder = Path(flight.work_dir) / flight.flight_id
    try:
        sim = simulate(sc, folder / "flight")
        r = replay(
            sim.tlog,
            load_config(sim.out_dir / "replay.yaml"),
            folder / "replay",
            video=sim.video,
            show_progress=False,
            plots=False,
        )
        if r.status != "ok":
            raise ValueError(f"replay: {r.message}")
        start = float(sc["start_unix_s"])
        return r.keyframes, start, start + sim.duration_s
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def why(flight: CampaignFlight) -> dict[str, int]:
    """A point flight's declarations under the shipped defaults as flown, and again with each part of
    its error left out in turn: which part makes a clean flight fire."""
    sc, full = scenario(flight), NoiseModel()
    variants = {
        "as flown": (full, True),
        "no uncompensated GPS latency": (full, False),
        "no Gauss-Markov GPS error": (dataclasses.replace(full, gps_sigma_m=0.0), True),
        "no white GPS error": (dataclasses.replace(full, gps_white_m=0.0), True),
        "no VO error": (dataclasses.replace(full, vo_heading_deg=0.0, vo_length_pct=0.0), True),
        "no error at all": (NoiseModel.none(), False),
    }
    out = {}
    for name, (noise, lag) in variants.items():
        kfs, _, _ = point_keyframes(flight, sc, noise, lag)
        outs = detect_flight(kfs, config_params(None))
        out[name] = sum(1 for o in outs if o.change is not None and o.change.kind == "spoofing_declared")
    return out


def first_departure(sc: dict[str, Any]) -> float | None:
    """When the spoofed GPS track (noiseless) first departs from the true one by `DEPARTED_M`: the
    configured onset for a jump or a drift, the first movement after it for a redirection or a velocity
    spoof (a hovering drone's GPS is not moved), and the first turn after it for a turning spoof (on a
    corridor's straight the GPS is exactly true until the next bend). None: it never departs."""
    m = true_motion(sc)  # sampled densely, as the point flights' GPS is made from it
    east, north = spoofed_track(m.time_s, m.east, m.north, sc["spoof"], float(m.time_s[0]))
    off = np.hypot(east - m.east, north - m.north) > DEPARTED_M
    return float(m.time_s[np.argmax(off)]) if off.any() else None


def judge(
    outs: Sequence[DetectorOutput],
    p: DetectorParams,
    start: float,
    onset: float | None,
    departed: float | None = None,
) -> Judgement:
    """Declarations, the first one's delay after the onset, its reported onset less the configured one
    and less the GPS's first departure from the truth (`departed`), and each CUSUM's largest value over
    the clean part of the flight as a share of its threshold."""
    decl = [o for o in outs if o.change is not None and o.change.kind == "spoofing_declared" and o.window]
    early = [o for o in decl if onset is None or (o.window is not None and o.window.end_time_s < onset)]
    after = [o for o in decl if o not in early]
    first = after[0] if after else None
    clean_windows = [o.window for o in outs if o.window and (onset is None or o.window.end_time_s < onset)]
    peak = {
        m: round(max((w.measures.get(m, 0.0) for w in clean_windows if w.judged), default=0.0) / t, 4)
        for m in CUSUMS
        if (t := p.thresholds.get(m))
    }
    delay = onset_error = departure_error = None
    by: tuple[str, ...] = ()
    if first is not None and first.window is not None and first.change is not None and onset is not None:
        delay = round(first.window.end_time_s - onset, 2)
        by = first.change.measures
        if first.change.onset_time_s is not None:
            onset_error = round(first.change.onset_time_s - onset, 2)
            if departed is not None:
                departure_error = round(first.change.onset_time_s - departed, 2)
    f = early[0] if early else None
    return Judgement(
        declarations=len(decl),
        early=len(early),
        delay_s=delay,
        by=by,
        onset_error_s=onset_error,
        departure_error_s=departure_error,
        cusum_peak=peak,
        first_false_s=None if f is None or f.window is None else round(f.window.end_time_s - start, 1),
        first_false_by=() if f is None or f.change is None else f.change.measures,
    )


def draw_condition(
    rng: np.random.Generator, shapes: Sequence[str], video: bool, duration_s: float
) -> Condition:
    """One draw from the grid: altitude 20-120 m, speed 3-15 m/s, the route's shape and size, hovers,
    wind sway, ground, camera clock offset 0-3 s, GPS latency 0.05-0.3 s, a rangefinder or not."""
    shape = str(rng.choice(list(shapes)))
    speed = float(rng.uniform(3.0, 15.0))
    leg = {
        "line": float(rng.uniform(200.0, VIDEO_EXTENT_M if video else 2000.0)),
        "survey": float(rng.uniform(80.0, 250.0)),
        "orbit": float(max(rng.uniform(50.0, 200.0), speed**2 / 3.0)),  # at most 3 m/s^2 sideways
        "corridor": float(rng.uniform(40.0, 80.0)),
        "stops": float(rng.uniform(50.0, 150.0)),
    }[shape]
    return Condition(
        shape=shape,
        agl_m=round(float(rng.uniform(20.0, 120.0)), 1),
        speed_mps=round(speed, 2),
        heading_deg=round(float(rng.uniform(0.0, 360.0)), 1),
        duration_s=duration_s,
        leg_m=round(leg, 1),
        hover_s=round(float(rng.uniform(0.0, 10.0)), 1) if shape in ("stops", "survey") else 0.0,
        sway_deg=round(float(rng.uniform(1.0, 4.0)), 1) if video and rng.random() < 0.3 else 0.0,
        ground_seed=int(rng.integers(1, 10**6)),
        water=bool(video and rng.random() < 0.15),
        clock_offset_s=round(float(rng.uniform(0.0, 3.0)) * float(rng.choice([-1.0, 1.0])), 3),
        gps_latency_s=round(float(rng.uniform(0.05, 0.3)), 3),
        latency_configured=bool(rng.random() < 0.3),
        rangefinder=bool(rng.random() < 0.5),
    )


@dataclass(frozen=True)
class Plan:
    """The campaign's size: clean hours (a share of them rendered), attacked flights per family and size."""

    hours: float
    attacks: int  # flights per family and size
    video_share: float  # of the clean hours, and of the attacked flights
    seed: int
    clean_point_s: float = 1200.0  # a clean point flight's length
    clean_video_s: float = 300.0  # a rendered clean flight's
    families: tuple[str, ...] = tuple(FAMILIES)  # the attack families flown

    def flights(self, work_dir: str, configs: tuple[tuple[str, str | None], ...]) -> list[CampaignFlight]:
        video_s = self.hours * 3600.0 * self.video_share
        point_s = self.hours * 3600.0 - video_s
        out = [
            self._clean(i, False, work_dir, configs) for i in range(math.ceil(point_s / self.clean_point_s))
        ]
        out += [
            self._clean(i, True, work_dir, configs) for i in range(math.ceil(video_s / self.clean_video_s))
        ]
        for family in self.families:
            sizes, _, shapes = FAMILIES[family]
            for size in sizes:
                for i in range(self.attacks):
                    out.append(self._attacked(family, size, shapes, i, work_dir, configs))
        for g, goal in enumerate(GOALS):
            if GOALS[goal][0] in self.families:
                out += [self._goal(g, goal, i, work_dir, configs) for i in range(self.attacks)]
        return out

    def _goal(self, g: int, goal: str, i: int, work_dir: str, configs: Any) -> CampaignFlight:
        """A flight of GOALS[goal]: its shape, height and speed; the rest drawn from the grid."""
        family, size, shape, agl, speed, legs, _ = GOALS[goal]
        f = self._attacked(family, size, (shape,), i, work_dir, configs, key=(3, g))
        leg = round(float(self._rng(3, g, i, 1).uniform(*legs)), 1)
        c = dataclasses.replace(
            f.condition, agl_m=agl, speed_mps=speed, leg_m=min(leg, VIDEO_EXTENT_M) if f.video else leg
        )
        name = f"goal-{family}-{size:g}-{shape}-{'video' if f.video else 'point'}-{i:03d}"
        return dataclasses.replace(f, flight_id=name, condition=c)

    def _rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, *key])

    def _clean(self, i: int, video: bool, work_dir: str, configs: Any) -> CampaignFlight:
        rng = self._rng(1 if video else 0, i)
        c = draw_condition(rng, SHAPES, video, self.clean_video_s if video else self.clean_point_s)
        return CampaignFlight(
            f"clean-{'video' if video else 'point'}-{i:05d}",
            video,
            c,
            None,
            int(rng.integers(1, 10**6)),
            work_dir,
            configs,
        )

    def _attacked(
        self,
        family: str,
        size: float,
        shapes: Sequence[str],
        i: int,
        work_dir: str,
        configs: Any,
        key: tuple[int, ...] = (2,),
    ) -> CampaignFlight:
        fam = list(FAMILIES).index(family)
        rng = self._rng(*key, fam, int(round(size * 1000)), i)
        video = i < max(1 if self.video_share > 0 else 0, round(self.attacks * self.video_share))
        onset = round(float(rng.uniform(60.0, 120.0)), 1)
        c = draw_condition(rng, shapes, video, onset + OBSERVE_S)
        attack = Attack(
            family,
            size,
            onset,
            sign=float(rng.choice([-1.0, 1.0])),
            bearing_deg=round(float(rng.uniform(0.0, 360.0)), 1),
        )
        return CampaignFlight(
            f"{family}-{size:g}-{'video' if video else 'point'}-{i:03d}",
            video,
            c,
            attack,
            int(rng.integers(1, 10**6)),
            work_dir,
            configs,
        )
