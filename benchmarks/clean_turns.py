"""The turn CUSUM on the campaign's point flights under the shipped defaults, its settings changed: how
close it comes to its threshold on the clean flights whose turns are judged (those with the GPS latency
configured, 30 % of the plan's), and how soon it declares the turning spoofs (the plan's turn family).

Seconds where the campaign takes an hour (point flights only, no configs/paper.yaml): for sweeping the
turn CUSUM's allowance and threshold against GPS noise (docs/beyond.md, Turns). `--all-configured`
flies every clean point flight of the plan with its latency configured (the turn check on), for more
turning hours; `--configured-only` only those with the latency configured (the others are judged
pair by pair, their timing bound by the latency's search range: `--max-timing-share`); `--shapes
orbit,corridor` only those. Prints one line per clean flight that declared or
came over 60 % and per turning spoof, then JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections import Counter

import numpy as np
from vospoof_companion.bench.campaign import Plan, config_params, judge, point_keyframes, scenario
from vospoof_companion.detection.detector import detect_flight


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=45.0, help="the campaign plan's --hours (default 45)")
    ap.add_argument("--attacks", type=int, default=6, help="the plan's --attacks (default 6)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--all-configured", action="store_true", help="every clean flight flown timed")
    ap.add_argument(
        "--configured-only",
        action="store_true",
        help="only the flights with the latency configured (before the per-pair gate, the only ones judged)",
    )
    ap.add_argument("--shapes", default="", help="only these shapes, comma-separated (default: all)")
    ap.add_argument("--threshold", type=float, help="turn_cusum's threshold, m")
    ap.add_argument("--allowance-deg", type=float, help="detector.turn.allowance_deg")
    ap.add_argument("--max-timing-share", type=float, help="detector.turn.max_timing_share (0: gate off)")
    ap.add_argument("--allowance-run", type=float, help="detector.turn.allowance_run_m")
    ap.add_argument("--allowance-pair", type=float, help="detector.turn.allowance_pair_m")
    a = ap.parse_args()
    p = config_params(
        None,
        {
            "detector.thresholds.turn_cusum": a.threshold,
            "detector.turn.allowance_deg": a.allowance_deg,
            "detector.turn.allowance_run_m": a.allowance_run,
            "detector.turn.allowance_pair_m": a.allowance_pair,
            "detector.turn.max_timing_share": a.max_timing_share,
        },
    )
    threshold = p.thresholds["turn_cusum"]
    plan = Plan(a.hours, a.attacks, 0.2, a.seed).flights("", ())
    shapes = set(a.shapes.split(",")) if a.shapes else None
    clean = [
        f
        for f in plan
        if not f.video and f.attack is None and (shapes is None or f.condition.shape in shapes)
    ]
    if a.all_configured:
        clean = [
            dataclasses.replace(f, condition=dataclasses.replace(f.condition, latency_configured=True))
            for f in clean
        ]
    if a.configured_only:
        clean = [f for f in clean if f.condition.latency_configured]
    peaks, by, hours = [], Counter[str](), 0.0
    for f in clean:
        kfs, start, end = point_keyframes(f, scenario(f))
        hours += (end - start) / 3600.0
        outs = detect_flight(kfs, p)
        decl = [o.change for o in outs if o.change is not None and o.change.kind == "spoofing_declared"]
        peak = max((o.window.measures.get("turn_cusum", 0.0) for o in outs if o.window), default=0.0)
        peaks.append(peak / threshold)
        by.update("/".join(c.measures) for c in decl)
        if decl or peak > 0.6 * threshold:
            print(
                f"{f.flight_id} ({f.condition.label()}): {len(decl)} declared, "
                f"turn_cusum {peak / threshold:.0%}"
            )
    delays: dict[str, list[float | None]] = {}
    for f in plan:
        if f.video or f.attack is None or f.attack.family != "turn":
            continue
        if a.configured_only and not f.condition.latency_configured:
            continue
        kfs, start, _ = point_keyframes(f, scenario(f))
        j = judge(detect_flight(kfs, p), p, start, start + f.attack.onset_s)
        delays.setdefault(f"{f.attack.size:g}", []).append(j.delay_s)
        print(
            f"{f.flight_id} ({f.condition.label()}): declared after {j.delay_s} s "
            f"by {'/'.join(j.by)}, early {j.early}"
        )
    fig = {
        "clean_flights": len(clean),
        "clean_hours": round(hours, 2),
        "declarations": sum(by.values()),
        "by": dict(by),
        "turn_cusum_peak_pct": {
            q: round(100 * float(np.quantile(peaks, x)), 1) if peaks else None
            for q, x in (("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0))
        },
        "turn_attacks_timed": {s: d for s, d in sorted(delays.items())},
    }
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
