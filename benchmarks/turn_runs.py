"""The turn CUSUM's runs on point flights of chosen shapes, many seeds of the simulator's GPS and VO
noise (`sim/point_flight.py` `NoiseModel`), the timing known: how close the clean ones come to the
threshold, and how soon the whole shipped detector declares a spoof shaped against runs through
straight pairs (docs/beyond.md, Runs through straight pairs).

Clean shapes (`sim/trajectories.py` `turning`, 120 steps): orbits of 4.0 deg a 20 m step (whose
vertices are straight or turning by VO's noise), 4.6, 6 and 12 deg (one run already), and a polygon
turning 20 deg one way every second 20 m step (runs a straight pair apart), and zigzags turning 20 deg
each way in turn every 2-5 steps (every second, the next run starts from the last one's end chord).
The spoof: 20 deg bends
one way every third 15 m step, the GPS turning d more at each bend from the onset and d/2 less at
each of the two straight vertices between (its heading unwound each period, its track drifting aside).

Each figure is the code on the path's: run it once per tree (`PYTHONPATH=TREE python
benchmarks/turn_runs.py`) to compare two. Seconds of CPU.

`--campaign ID ...`: also clean point flights of the campaign's plan (`--hours 45 --attacks 6 --seed 1`),
each flown `--draws` times with its noise drawn again (the flight's seed + 1000 x draw; its GPS and
VO noise), under the shipped defaults.

Run: python benchmarks/turn_runs.py [--seeds 200] [--attack-seeds 20] [--campaign ID ... --draws 100]
Last line: JSON, per clean shape the largest turn_cusum's median, p99 and largest share of the
threshold and the seeds over it; per spoof size the flights declared and the median keyframes after
the onset.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
from vospoof_companion.bench.campaign import Plan, config_params, point_keyframes, scenario
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.params import DetectorParams, shipped
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario

TURN_ONLY = shipped(declare_measures=("turn",), declare_immediate=("turn_cusum",))
KNOWN = 0.005  # s: the timing bound, as with the latency configured and the camera clock estimated


def flown(sc: tr.PointScenario, seed: int) -> list[Keyframe]:
    kfs = keyframes_from_scenario(sc, NoiseModel(), seed=seed, agl_m=100.0)
    return [dataclasses.replace(k, timing_s=KNOWN) for k in kfs]


def peak_share(kfs: list[Keyframe], p: DetectorParams) -> float:
    outs = detect_flight(kfs, p)
    peak = max((o.window.measures.get("turn_cusum", 0.0) for o in outs if o.window), default=0.0)
    return peak / p.thresholds["turn_cusum"]


def shares(m: np.ndarray) -> dict[str, float | int | None]:
    """The largest turn_cusum's shares of the threshold over seeds or draws: median, p90, p99, largest,
    and how many went over."""
    q = {k: round(float(np.quantile(m, x)), 3) for k, x in (("median", 0.5), ("p90", 0.9), ("p99", 0.99))}
    return {**q, "max": round(float(m.max()), 3), "over": int((m > 1.0).sum())}


def campaign_draws(flight_id: str, draws: int) -> np.ndarray:
    """A clean point flight of the campaign's plan flown `draws` times, its noise drawn again each."""
    plan = Plan(45.0, 6, 0.2, 1).flights("", ())
    flight = next(f for f in plan if f.flight_id == flight_id)
    p = config_params(None, {})
    out = []
    for d in range(draws):
        f = dataclasses.replace(flight, seed=flight.seed + 1000 * d)
        kfs, _, _ = point_keyframes(f, scenario(f))
        out.append(peak_share(kfs, p))
    return np.array(out)


def clean_shapes() -> dict[str, tr.PointScenario]:
    polygon = np.where(np.arange(120) % 2 == 0, 20.0, 0.0)
    shapes = {f"orbit {d:g} deg": tr.turning("orbit", np.full(120, d)) for d in (4.0, 4.6, 6.0, 12.0)}
    shapes["polygon 20 deg every 2nd step"] = tr.turning("polygon", polygon)
    for every in (2, 3, 4, 5):
        zigzag = np.zeros(120)
        at = np.arange(every, 120, every)
        zigzag[at] = 20.0 * np.resize([1.0, -1.0], len(at))
        shapes[f"zigzag 20 deg every {every} steps"] = tr.turning("zigzag", zigzag)
    return shapes


def unwinding(d_deg: float, n: int = 90, every: int = 3, onset: int = 12) -> tr.PointScenario:
    """Bends of 20 deg one way every `every` 15 m steps; from `onset` the GPS turns d more at each bend
    and d/2 less at each of the two straight vertices between."""
    turn = np.zeros(n)
    turn[every::every] = 20.0
    bend, after = turn != 0, np.arange(n) >= onset
    gps = turn.copy()
    gps[after & bend] += d_deg
    gps[after & ~bend] -= d_deg / 2
    steps = np.full(n, 15.0)
    true, spoofed = 30 + np.cumsum(turn), 30 + np.cumsum(gps)
    return tr.PointScenario("unwinding", onset, true, steps, spoofed, steps.copy())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=200, help="seeds per clean shape (default 200)")
    ap.add_argument("--attack-seeds", type=int, default=20, help="seeds per spoof size (default 20)")
    ap.add_argument("--campaign", nargs="*", default=[], metavar="ID", help="clean point flights of the plan")
    ap.add_argument("--draws", type=int, default=100, help="noise draws per campaign flight (default 100)")
    a = ap.parse_args()
    fig: dict[str, dict[str, float | int | None]] = {}
    for flight_id in a.campaign:
        fig[flight_id] = shares(campaign_draws(flight_id, a.draws))
        print(f"{flight_id}: {fig[flight_id]}")
    for name, sc in clean_shapes().items():
        fig[name] = shares(np.array([peak_share(flown(sc, s), TURN_ONLY) for s in range(1, a.seeds + 1)]))
        print(f"{name}: {fig[name]}")
    p = shipped()
    for d in (2.0, 3.0, 4.0):
        sc = unwinding(d)
        after = []
        for s in range(1, a.attack_seeds + 1):
            outs = detect_flight(flown(sc, s), p)
            first = [
                o.window.center_index + p.window // 2
                for o in outs
                if o.window and o.change and o.change.kind == "spoofing_declared"
            ]
            if first:
                after.append(first[0] - sc.onset)
        fig[f"unwinding {d:g} deg"] = {
            "declared": len(after),
            "of": a.attack_seeds,
            "median_kf_after": float(np.median(after)) if after else None,
        }
        print(f"unwinding {d:g} deg: {fig[f'unwinding {d:g} deg']}")
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
