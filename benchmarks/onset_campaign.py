"""How far the reported onset is from the true one on the campaign's attacked point flights
(`vospoof_companion/bench/campaign.py`, the plan of `benchmarks/campaign.py --hours H --attacks N
--seed S`), under the shipped defaults: by attack family and by what declared first.

Minutes where the campaign takes an hour (no rendered flights, no configs/paper.yaml). For each
attacked point flight, its first declaration after the onset: what declared (`by`), the reported
onset less the configured one (`onset_error_s`, + late) and less the first moment the spoofed GPS
departs from the truth (`departure_error_s`: on a corridor the turning spoofs' GPS is exactly true
until the next bend). `--save FILE` writes every flight's declarations (times, what declared, the
reported onset); `--compare FILE` checks that the declarations and their times are the same as the
saved ones, and prints the onset errors before and after, flight by flight where they moved.

Run: python benchmarks/onset_campaign.py [--hours 45] [--attacks 6] [--seed 1] [--families redirection,turn]
         [--save FILE | --compare FILE]
Last line: one JSON object: per family and per family/declaring measure, flights, within 2 s, median.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from vospoof_companion.bench.campaign import (
    FAMILIES,
    Plan,
    config_params,
    first_departure,
    judge,
    point_keyframes,
    scenario,
)
from vospoof_companion.detection.detector import detect_flight

GOAL_S = 2.0


def fly(plan: Plan, families: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Each attacked point flight of the plan in `families`: its family, its declarations and
    clears (window end time, kind, what declared, the reported onset) and its first declaration's
    judgement."""
    p = config_params(None)
    out = {}
    for f in plan.flights("", ()):
        if f.video or f.attack is None or f.attack.family not in families:
            continue
        sc = scenario(f)
        kfs, start, _ = point_keyframes(f, sc)
        outs = detect_flight(kfs, p)
        onset = start + f.attack.onset_s
        departed = first_departure(sc)
        j = judge(outs, p, start, onset, departed)
        out[f.flight_id] = {
            "family": f.attack.family,
            "shape": f.condition.shape,
            "changes": [
                [round(o.window.end_time_s - start, 3), o.change.kind, list(o.change.measures)]
                for o in outs
                if o.change is not None and o.window is not None
            ],
            "by": "/".join(j.by),
            "onset_error_s": j.onset_error_s,
            "departure_error_s": j.departure_error_s,
            "departure_after_onset_s": None if departed is None else round(departed - onset, 2),
        }
    return out


def summary(flights: dict[str, dict[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    """Per family and per family/what declared: flights declared, within GOAL_S, median and largest."""
    groups: dict[str, list[float]] = defaultdict(list)
    for r in flights.values():
        if r[key] is None:
            continue
        groups[r["family"]].append(r[key])
        groups[f"{r['family']} by {r['by']}"].append(r[key])
    return {
        g: {
            "flights": len(xs),
            "within": sum(abs(x) <= GOAL_S for x in xs),
            "median_s": round(statistics.median(xs), 2),
            "largest_s": max(xs, key=abs),
        }
        for g, xs in sorted(groups.items())
    }


def compare(old: dict[str, dict[str, Any]], new: dict[str, dict[str, Any]]) -> int:
    """Flights whose declarations (times, kinds, what declared) differ from the saved run's; prints
    each flight whose reported onset moved."""
    differ = 0
    for fid, r in new.items():
        o = old.get(fid)
        if o is None:
            continue
        if o["changes"] != r["changes"]:
            differ += 1
            print(f"DECLARATIONS DIFFER {fid}: {o['changes']} -> {r['changes']}")
        if o["onset_error_s"] != r["onset_error_s"]:
            print(f"  {fid:40s} {r['by']:32s} onset error {o['onset_error_s']} -> {r['onset_error_s']} s")
    return differ


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=45.0, help="the campaign plan's --hours (default 45)")
    ap.add_argument("--attacks", type=int, default=6, help="the plan's --attacks (default 6)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--families", default=",".join(FAMILIES), help="attack families (default all)")
    ap.add_argument("--save", type=Path, help="write every flight's declarations and onsets here")
    ap.add_argument("--compare", type=Path, help="a --save file: check the declarations are the same")
    a = ap.parse_args()
    t0 = time.time()
    families = tuple(x for x in a.families.split(",") if x)
    flights = fly(Plan(a.hours, a.attacks, 0.2, a.seed), families)
    fig: dict[str, Any] = {"flights": len(flights)}
    for key in ("onset_error_s", "departure_error_s"):
        fig[key] = summary(flights, key)
        print(
            f"\n{key} (reported onset less the {'configured onset' if key[0] == 'o' else 'first departure'}):"
        )
        for g, s in fig[key].items():
            print(
                f"  {g:60s} {s['flights']:3d} flights, {s['within']:3d} within {GOAL_S:g} s, "
                f"median {s['median_s']:+7.2f} s, largest {s['largest_s']:+7.2f} s"
            )
    if a.save:
        a.save.write_text(json.dumps(flights))
    if a.compare:
        fig["declarations_differ"] = compare(json.loads(a.compare.read_text()), flights)
        print(f"flights whose declarations differ from {a.compare}: {fig['declarations_differ']}")
    fig["seconds"] = round(time.time() - t0, 1)
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
