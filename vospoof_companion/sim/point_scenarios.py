"""The paper's scenarios, run on point trajectories through the detection core, counted as the paper
counts them (fake GPS positions whose window is flagged, per measure and window size)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.calibration import thresholds_from_clean
from vospoof_companion.detection.params import PAPER_MEASURES as MEASURES
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario

# the names `simulate` gives the same attacks (sim/scenarios/*.yaml)
SCENARIOS: Mapping[str, Callable[[], tr.PointScenario]] = {
    "clean": tr.straight,
    "redirection": lambda: tr.redirection(20.0),
    "bends": tr.bends,
    "incremental": lambda: tr.incremental(1.0),
    "velocity_1_1": lambda: tr.velocity(1.1),
    "velocity_1_2": lambda: tr.velocity(1.2),
    "velocity_1_3": lambda: tr.velocity(1.3),
    **{f"drift_{a}": functools.partial(tr.redirection, float(a)) for a in range(1, 6)},
}


@dataclass(frozen=True)
class ScenarioCount:
    scenario: str
    window: int
    fake: int
    detected: Mapping[str, int]
    flagged_genuine: Mapping[str, int]
    declared_at: int | None  # keyframe index of the first declaration's window centre


def count_scenario(
    sc: tr.PointScenario, params: DetectorParams, noise: NoiseModel, seed: int
) -> ScenarioCount:
    fake = sc.fake()
    out = detect_flight(keyframes_from_scenario(sc, noise, seed=seed), params)
    detected = dict.fromkeys(MEASURES, 0)
    genuine = dict.fromkeys(MEASURES, 0)
    for o in out:
        w = o.window
        assert w is not None
        for m, flagged in w.flags.items():
            if flagged:
                (detected if fake[w.center_index] else genuine)[m] += 1
    declared = next(
        (o.change.center_index for o in out if o.change and o.change.kind == "spoofing_declared"), None
    )
    return ScenarioCount(sc.name, params.window, int(fake.sum()), detected, genuine, declared)


def format_counts(rows: list[ScenarioCount]) -> str:
    lines = [
        f"{'scenario':18s} {'k':>3s} {'fake':>5s}  "
        + "  ".join(f"{m:>12s}" for m in MEASURES)
        + "  declared@"
    ]
    for r in rows:
        cells = []
        for m in MEASURES:
            pct = 100.0 * r.detected[m] / r.fake if r.fake else 0.0
            cells.append(f"{r.detected[m]:4d} ({pct:3.0f}%)".rjust(12))
        lines.append(
            f"{r.scenario:18s} {r.window:3d} {r.fake:5d}  "
            + "  ".join(cells)
            + f"  {'-' if r.declared_at is None else r.declared_at}"
        )
    return "\n".join(lines)


def calibrate_points(
    params: DetectorParams,
    noise: NoiseModel,
    seeds: range = range(10),
    headings: tuple[float, ...] = (0.0, 20.0, 45.0, 70.0),
    margin: float = 1.25,
) -> Mapping[str, float]:
    """Thresholds for the point simulator's noise: `margin` x the peak over clean straight flights."""
    windows = [
        o.window
        for s in seeds
        for h in headings
        for o in detect_flight(keyframes_from_scenario(tr.straight(heading_deg=h), noise, seed=s), params)
        if o.window is not None
    ]
    return thresholds_from_clean(windows, margin)
