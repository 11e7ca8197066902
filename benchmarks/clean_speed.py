"""The campaign's clean point flights and its x1.05 velocity goal flights under the shipped defaults,
with the speed CUSUM's settings changed: what declares on clean flight, how close speed_cusum comes to
its threshold, and how soon the goals' spoofs are declared.

Minutes where the campaign takes half an hour (point flights only unless `--video`, no
configs/paper.yaml): for sweeping the speed CUSUM's allowances and threshold (docs/beyond.md, Speed).
Prints one line per clean flight that declared or came over 60 % and one per goal flight, then JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from collections import Counter

import numpy as np
from vospoof_companion.bench.campaign import (
    GOALS,
    Plan,
    config_params,
    judge,
    point_keyframes,
    rendered_keyframes,
    scenario,
)
from vospoof_companion.detection.detector import detect_flight
from vospoof_companion.detection.params import DetectorParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=45.0, help="the campaign plan's --hours (default 45)")
    ap.add_argument("--attacks", type=int, default=6, help="the plan's --attacks: goal flights (default 6)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--flights", type=int, default=0, help="only the first N clean point flights (0: all)")
    ap.add_argument("--no-clean", action="store_true", help="the goal flights only")
    ap.add_argument("--video", action="store_true", help="the rendered goal flights too (minutes each)")
    ap.add_argument("--work", default="/tmp/clean_speed", help="where a rendered flight is made")
    ap.add_argument("--threshold", type=float, help="speed_cusum's threshold, m")
    ap.add_argument("--allowance", type=float, help="detector.speed.allowance (per metre)")
    ap.add_argument("--allowance-mps", type=float, help="detector.speed.allowance_mps")
    ap.add_argument("--allowance-run", type=float, help="detector.speed.allowance_run_m")
    ap.add_argument("--allowance-latency", type=float, help="detector.speed.allowance_latency_s")
    a = ap.parse_args()
    p = config_params(
        None,
        {
            "detector.thresholds.speed_cusum": a.threshold,
            "detector.speed.allowance": a.allowance,
            "detector.speed.allowance_mps": a.allowance_mps,
            "detector.speed.allowance_run_m": a.allowance_run,
            "detector.speed.allowance_latency_s": a.allowance_latency,
        },
    )
    plan = Plan(a.hours, a.attacks, 0.2, a.seed)
    fig: dict[str, object] = {} if a.no_clean else clean(plan, p, a.flights)
    fig["goals"] = goals(plan, p, a.video, a.work)
    print(json.dumps(fig))


def clean(plan: Plan, p: DetectorParams, first: int) -> dict[str, object]:
    flights = [f for f in plan.flights("", ()) if not f.video and f.attack is None][: first or None]
    threshold = p.thresholds["speed_cusum"]
    peaks, refs, by, hours = [], [], Counter[str](), 0.0
    for f in flights:
        kfs, start, end = point_keyframes(f, scenario(f))
        hours += (end - start) / 3600.0
        outs = detect_flight(kfs, p)
        decl = [o.change for o in outs if o.change is not None and o.change.kind == "spoofing_declared"]
        peak = max((o.window.measures.get("speed_cusum", 0.0) for o in outs if o.window), default=0.0)
        ref = next(
            (o.learned["speed_log_scale"] for o in outs if o.learned and "speed_log_scale" in o.learned), None
        )
        peaks.append(peak / threshold)
        if ref is not None:
            refs.append(abs(ref))  # the true scale is 1 (log 0): the reference's error
        by.update("/".join(c.measures) for c in decl)
        if decl or peak > 0.6 * threshold:
            print(f"{f.flight_id} ({f.condition.label()}): {len(decl)} declared, speed_cusum {peak:.2f} m")
    return {
        "flights": len(flights),
        "hours": round(hours, 2),
        "declarations": sum(by.values()),
        "by": dict(by),
        "speed_cusum_peak_pct": {
            q: round(100 * float(np.quantile(peaks, x)), 1)
            for q, x in (("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0))
        },
        "reference_error_pct": {
            q: round(100 * float(np.quantile(refs, x)), 2)
            for q, x in (("p50", 0.5), ("p90", 0.9), ("max", 1.0))
        }
        if refs
        else None,
    }


def goals(plan: Plan, p: DetectorParams, video: bool, work: str) -> dict[str, object]:
    """The campaign's x1.05 velocity goal flights, as it builds them (`Plan._goal`): each one's delay
    and reported onset less the true one."""
    out: dict[str, object] = {}
    for g, goal in enumerate(GOALS):
        if GOALS[goal][0] != "velocity":
            continue
        delays, errors = [], []
        for i in range(plan.attacks):
            f = plan._goal(g, goal, i, work, ())
            if f.video and not video:
                continue
            f = dataclasses.replace(f, work_dir=work)
            kfs, start, _ = rendered_keyframes(f, scenario(f)) if f.video else point_keyframes(f, scenario(f))
            assert f.attack is not None
            j = judge(detect_flight(kfs, p), p, start, start + f.attack.onset_s)
            print(f"{f.flight_id}: delay {j.delay_s} s by {'/'.join(j.by)}, onset error {j.onset_error_s} s")
            delays.append(np.inf if j.delay_s is None else j.delay_s)
            if j.onset_error_s is not None:
                errors.append(j.onset_error_s)
        out[goal] = {
            "flights": len(delays),
            "median_delay_s": round(float(statistics.median(delays)), 1) if delays else None,
            "worst_delay_s": round(float(max(delays)), 1) if delays else None,
            "onset_error_s": [round(e, 1) for e in errors],
        }
    return out


if __name__ == "__main__":
    main()
