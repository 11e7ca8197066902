"""Windows per second of the detection core (judge + decide), incremental path, k = 9, 15, 21, with the
shipped defaults (paper measures, course and speed) and with configs/paper.yaml (the paper's measures
only, what this benchmark measured before the defaults came from default.yaml); and, as "turns", the
shipped defaults on an orbit whose time offset is known, where every window is judged for turn too
(the paper's flight has no timing, so turns are not judged there).

Run: python benchmarks/core.py [--seconds S]
Prints a table, then, as its last line, one JSON object with the figures. The baseline in the same run
is the cost of taking the keyframes in alone (flattening them into the detector's ring), so the ratio
says what judging and deciding cost on top of receiving the data, whatever the machine's speed today.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import Detector
from vospoof_companion.detection.params import DetectorParams, shipped
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.detection.window import RingArrays
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario


def rate(fn, seconds: float) -> float:
    """Calls per second of fn(), best of 3 runs of about `seconds` / 3 each."""
    best = 0.0
    for _ in range(3):
        n = 0
        t0 = time.perf_counter()
        while (elapsed := time.perf_counter() - t0) < seconds / 3:
            n += fn()
        best = max(best, n / elapsed)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    args = ap.parse_args()
    bends = keyframes_from_scenario(tr.bends(n=400), NoiseModel(), seed=1)
    orbit = keyframes_from_scenario(tr.orbit(n=400, onset=None), NoiseModel(), seed=1)
    timed = [dataclasses.replace(kf, timing_s=0.0) for kf in orbit]
    figures: dict[str, float] = {}
    paper = detector_params(load_config(Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"))
    configs: dict[str, tuple[DetectorParams, list[Keyframe]]] = {
        "shipped": (shipped(), bends),
        "paper": (paper, bends),
        "turns": (shipped(), timed),
    }
    print(f"{'config':8s} {'k':>3s} {'windows/s':>12s} {'intake-only/s':>14s} {'judge share':>12s}")
    for name, (base, kfs) in configs.items():
        for k in (9, 15, 21):
            p = dataclasses.replace(base, window=k)

            def run(p: DetectorParams = p, kfs: list[Keyframe] = kfs) -> int:
                det = Detector(p)
                return sum(det.update(kf).window is not None for kf in kfs)

            def flatten(k: int = k, kfs: list[Keyframe] = kfs) -> int:
                ring = RingArrays(k)
                for kf in kfs:
                    ring.push(kf)
                return len(kfs) - k + 1

            w = rate(run, args.seconds)
            f = rate(flatten, args.seconds / 2)
            suffix = "" if name == "shipped" else f"_{name}"
            figures[f"windows_per_s_k{k}{suffix}"] = round(w, 1)
            figures[f"intake_only_per_s_k{k}{suffix}"] = round(f, 1)
            print(f"{name:8s} {k:3d} {w:12.0f} {f:14.0f} {1 - w / f:12.0%}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
