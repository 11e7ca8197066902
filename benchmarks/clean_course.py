"""The campaign's clean point flights under the shipped defaults, with the course CUSUM's settings and
the simulated GPS error changed: what declares, and how close course_cusum comes to its threshold.

Minutes where the campaign takes an hour (no rendered flights, no configs/paper.yaml): for sweeping the
course CUSUM's allowance, threshold and trusted distance against GPS wander
(docs/operating_curve.md). Prints one line per flight that declared or came over 60 %, then JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import Counter

import numpy as np
from vospoof_companion.bench.campaign import Plan, config_params, point_keyframes, scenario
from vospoof_companion.detection.detector import detect_flight
from vospoof_companion.sim.point_flight import NoiseModel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=45.0, help="the campaign plan's --hours (default 45)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--flights", type=int, default=0, help="only the first N clean point flights (0: all)")
    ap.add_argument("--gps-sigma", type=float, help="Gauss-Markov GPS error per axis, m (sim: 0.75)")
    ap.add_argument("--gps-tau", type=float, help="its correlation time, s (sim: 60)")
    ap.add_argument("--threshold", type=float, help="course_cusum's threshold, m")
    ap.add_argument("--allowance-deg", type=float, help="detector.course.allowance_deg")
    ap.add_argument("--allowance-mps", type=float, help="detector.course.allowance_mps")
    ap.add_argument("--allowance-run", type=float, help="detector.course.allowance_run_m")
    ap.add_argument("--course-m", type=float, help="detector.learn.course_m")
    a = ap.parse_args()
    p = config_params(
        None,
        {
            "detector.thresholds.course_cusum": a.threshold,
            "detector.course.allowance_deg": a.allowance_deg,
            "detector.course.allowance_mps": a.allowance_mps,
            "detector.course.allowance_run_m": a.allowance_run,
            "detector.learn.course_m": a.course_m,
        },
    )
    noise = NoiseModel()
    if a.gps_sigma is not None:
        noise = dataclasses.replace(noise, gps_sigma_m=a.gps_sigma)
    if a.gps_tau is not None:
        noise = dataclasses.replace(noise, gps_tau_s=a.gps_tau)
    flights = [f for f in Plan(a.hours, 0, 0.2, a.seed).flights("", ()) if not f.video and f.attack is None]
    flights = flights[: a.flights or None]
    threshold = p.thresholds["course_cusum"]
    peaks, refs, by, hours = [], [], Counter[str](), 0.0
    for f in flights:
        kfs, start, end = point_keyframes(f, scenario(f), noise)
        hours += (end - start) / 3600.0
        outs = detect_flight(kfs, p)
        decl = [o.change for o in outs if o.change is not None and o.change.kind == "spoofing_declared"]
        peak = max((o.window.measures.get("course_cusum", 0.0) for o in outs if o.window), default=0.0)
        ref = next(
            (o.learned["course_offset_deg"] for o in outs if o.learned and "course_offset_deg" in o.learned),
            None,
        )
        peaks.append(peak / threshold)
        if ref is not None:
            refs.append(abs(ref))  # the true offset is 0: the reference's error
        by.update("/".join(c.measures) for c in decl)
        if decl or peak > 0.6 * threshold:
            print(f"{f.flight_id} ({f.condition.label()}): {len(decl)} declared, course_cusum {peak:.2f} m")
    fig = {
        "flights": len(flights),
        "hours": round(hours, 2),
        "declarations": sum(by.values()),
        "by": dict(by),
        "course_cusum_peak_pct": {
            q: round(100 * float(np.quantile(peaks, x)), 1)
            for q, x in (("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0))
        },
        "reference_error_deg": {
            q: round(float(np.quantile(refs, x)), 2) for q, x in (("p50", 0.5), ("p90", 0.9), ("max", 1.0))
        }
        if refs
        else None,
    }
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
