"""How far the declared onset is from the true one: the simulator's scenarios flown as point flights
(`keyframes_from_motion`: the scenario files' true motion, VO and GPS noise, no images) over several
seeds, judged with the shipped defaults.

Rows: a straight line at 100 m (redirections of 1-20 deg, velocity x1.05-x1.3, an incremental turn),
the 120 m surveys whose legs are shorter than a window (redirections of 1, 3 and 5 deg, velocity x1.05
and x1.1), and a GPS jump (50 m east, the GPS positions offset from the onset on) on the line and on the
survey. For
each flight's first declaration: the declared onset less the true one (seconds, + late), how far the
onset's place (the last fix before it) is from the true position at the true onset (metres), whether
the fix camera_nav rebases on (the last keyframe at or before `onset_earliest_s`) is before the true
onset, and the delay (the declaring window's last keyframe less the onset). A first declaration before
the onset (a false one) is counted apart.

Run: python benchmarks/onset.py [--seeds 1,2,3] [--only ROW,ROW]
Last line: one JSON object, with onset_error_s p50 and max over every declared flight.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import time
from typing import Any

import numpy as np
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.params import shipped
from vospoof_companion.detection.types import GpsFix, Keyframe, StateChange
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.point_flight import keyframes_from_motion
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import true_motion

# row -> (scenario, overrides, GPS jump east in metres at the onset)
ROWS: dict[str, tuple[str, dict[str, Any], float]] = {
    "line_redirection_1": ("drift_1", {}, 0.0),
    "line_redirection_2": ("drift_2", {}, 0.0),
    "line_redirection_3": ("drift_3", {}, 0.0),
    "line_redirection_5": ("drift_5", {}, 0.0),
    "line_redirection_20": ("redirection", {}, 0.0),
    "line_velocity_1_1": ("velocity_1_1", {}, 0.0),
    "line_velocity_1_2": ("velocity_1_2", {}, 0.0),
    "line_velocity_1_3": ("velocity_1_3", {}, 0.0),
    "line_incremental": ("incremental", {}, 0.0),
    "line_jump_50": ("drift_1", {"spoof.rotation_deg": 0.0}, 50.0),
    "survey_redirection_3": ("survey_redirection", {"spoof.rotation_deg": 3.0}, 0.0),
    "survey_redirection_5": ("survey_redirection", {}, 0.0),
    "survey_velocity_1_1": ("survey_velocity", {}, 0.0),
    "survey_jump_50": ("survey_redirection", {"spoof.rotation_deg": 0.0}, 50.0),
    # the goals: x1.05 and 1 deg declared within 10 s on a line and on the 120 m survey
    "line_velocity_1_05": ("velocity_1_1", {"spoof.speed_ratio": 1.05}, 0.0),
    "survey_velocity_1_05": ("survey_velocity", {"spoof.speed_ratio": 1.05}, 0.0),
    "survey_redirection_1": ("survey_redirection", {"spoof.rotation_deg": 1.0}, 0.0),
}
GOAL_ROWS = ("line_velocity_1_05", "survey_velocity_1_05", "line_redirection_1", "survey_redirection_1")
SEEDS = (1, 2, 3, 4, 5)
GOAL_S = 2.0


def flight(row: str, seed: int) -> tuple[list[Keyframe], float, dict[str, Any]]:
    """The row's keyframes and its true onset (Unix seconds)."""
    name, overrides, jump_m = ROWS[row]
    sc = load_scenario(name, {**overrides, "seed": seed})
    onset = float(sc["start_unix_s"]) + float(sc["spoof"]["onset_s"])
    kfs = keyframes_from_motion(sc, seed=seed)
    if jump_m:
        kfs = [_jumped(kf, jump_m, sc) if kf.time_s >= onset else kf for kf in kfs]
    return kfs, onset, sc


def _jumped(kf: Keyframe, east_m: float, sc: dict[str, Any]) -> Keyframe:
    assert kf.gps is not None
    plane = LocalTangentPlane(float(sc["home"][0]), float(sc["home"][1]))
    e, n = plane.to_en(kf.gps.lat_deg, kf.gps.lon_deg)
    lat, lon, _ = plane.to_geodetic(float(e) + east_m, float(n))
    return dataclasses.replace(kf, gps=GpsFix(float(lat), float(lon), kf.gps.alt_m, kf.gps.fix_type))


def true_place(sc: dict[str, Any], onset: float) -> tuple[float, float]:
    """Where the drone truly was at the onset: east, north (m)."""
    at = true_motion(sc).at(np.array([onset]))
    return float(at["east"][0]), float(at["north"][0])


def measure(row: str, seed: int) -> dict[str, Any]:
    kfs, onset, sc = flight(row, seed)
    outs = detect_flight(kfs, shipped())
    decl = next((o for o in outs if o.change and o.change.kind == "spoofing_declared"), None)
    if decl is None or decl.change is None or decl.window is None:
        return {"row": row, "seed": seed, "declared": False, "early": False}
    c: StateChange = decl.change
    if decl.window.end_time_s < onset:  # a false declaration before the attack: no onset to judge
        return {"row": row, "seed": seed, "declared": False, "early": True}
    place_m = math.nan
    if c.onset_lat_deg is not None and c.onset_lon_deg is not None:
        plane = LocalTangentPlane(float(sc["home"][0]), float(sc["home"][1]))
        e, n = plane.to_en(c.onset_lat_deg, c.onset_lon_deg)
        te, tn = true_place(sc, onset)
        place_m = math.hypot(float(e) - te, float(n) - tn)
    return {
        "row": row,
        "seed": seed,
        "declared": True,
        "early": False,
        "delay_s": decl.window.end_time_s - onset,
        "onset_error_s": (c.onset_time_s or math.nan) - onset,
        "place_error_m": place_m,
        "anchor_genuine": _anchor(kfs, c.onset_earliest_s) < onset,
        "by": "/".join(c.measures),
        "source": c.onset_source,
    }


def _delays(results: list[dict[str, Any]], row: str) -> list[float]:
    return [x["delay_s"] for x in results if x["row"] == row and x["declared"]]


def _anchor(kfs: list[Keyframe], until_s: float | None) -> float:
    """The time of the fix camera_nav rebases on: the last keyframe at or before `until_s`."""
    if until_s is None:
        return math.inf
    return max((k.time_s for k in kfs if k.time_s <= until_s), default=-math.inf)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", help="comma-separated seeds (default 1-5)")
    ap.add_argument("--only", help="comma-separated rows")
    args = ap.parse_args()
    t0 = time.time()
    seeds = tuple(int(s) for s in args.seeds.split(",")) if args.seeds else SEEDS
    rows = args.only.split(",") if args.only else list(ROWS)
    results = [measure(r, s) for r in rows for s in seeds]
    print(
        "| row | declared (early) | delay s (median) | onset error s (median, worst) "
        "| place error m (worst) | camera_nav rebased on a genuine fix | by |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        got = [x for x in results if x["row"] == r and x["declared"]]
        early = sum(x["early"] for x in results if x["row"] == r)
        if not got:
            print(f"| {r} | 0 of {len(seeds)} ({early}) | - | - | - | - | - |")
            continue
        err = [x["onset_error_s"] for x in got]
        worst = max(err, key=abs)
        print(
            f"| {r} | {len(got)} of {len(seeds)} ({early}) "
            f"| {statistics.median(x['delay_s'] for x in got):.1f} "
            f"| {statistics.median(err):+.1f}, {worst:+.1f} | {max(x['place_error_m'] for x in got):.0f} "
            f"| {sum(x['anchor_genuine'] for x in got)} of {len(got)} "
            f"| {', '.join(sorted({x['by'] for x in got}))} |"
        )
    declared = [x for x in results if x["declared"]]
    # the headline leaves out the incremental turn (its GPS turns by whole degrees every 21 m, so its
    # first 21 m after the onset are not turned at all) and the goals' rows, at the edge of what is
    # declared at all: their errors are in the table
    errors = sorted(
        abs(x["onset_error_s"])
        for x in declared
        if x["row"] != "line_incremental" and (x["row"] not in GOAL_ROWS or x["row"] == "line_redirection_1")
    )
    fig = {
        "flights": len(results),
        "declared": len(declared),
        "onset_error_rows": len(errors),
        "declared_before_the_onset": sum(x["early"] for x in results),
        "onset_error_s_p50": round(statistics.median(errors), 2) if errors else None,
        "onset_error_s_max": round(errors[-1], 2) if errors else None,
        "onset_within_2s": sum(e <= GOAL_S for e in errors),
        "place_error_m_max": round(max(x["place_error_m"] for x in declared), 1) if declared else None,
        "camera_nav_anchor_genuine": sum(x["anchor_genuine"] for x in declared),
        # the goals' rows: the median delay and how many of the flights were declared within 10 s
        **{
            f"{r}_delay_s_p50": round(statistics.median(d), 1) if (d := _delays(results, r)) else None
            for r in GOAL_ROWS
            if r in rows
        },
        **{f"{r}_within_10s": sum(x <= 10.0 for x in _delays(results, r)) for r in GOAL_ROWS if r in rows},
        "seconds": round(time.time() - t0, 1),
    }
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
