"""SEDCP's distance floor with and without the endpoint fit's lever (`detector.floor_by_lever`) over the
campaign's point flights: the clean ones (declarations by measure, SEDCP's votes, the share of windows
whose floor the lever raises) and attacked ones of every family and size (the delay, which must not grow).

The point flights of `benchmarks/campaign.py`'s plan (no rendered ones: those are
`campaign.py --flights ID`), flown once each and judged under both settings. Prints one line per
flight whose declarations or delay differ, then JSON (docs/beyond.md, The endpoint fit's conditioning).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import time
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
from vospoof_companion.bench.campaign import (
    CampaignFlight,
    Plan,
    config_params,
    judge,
    point_keyframes,
    scenario,
)
from vospoof_companion.detection.detector import DetectorOutput, detect_flight
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import WindowResult
from vospoof_companion.detection.window import floor_factor

SETTINGS = (False, True)


def _clean(flights: Sequence[CampaignFlight], params: dict[bool, DetectorParams]) -> dict[str, Any]:
    fig: dict[str, Any] = {"flights": len(flights), "hours": 0.0}
    for lever in SETTINGS:
        fig[f"lever_{lever}"] = {"declarations": 0, "by": Counter[str](), "sedcp_votes": 0, "flights": 0}
    factors: list[float] = []
    noise: list[tuple[float, float]] = []  # (lever, mean deviation per point, m) of each judged window
    for f in flights:
        kfs, start, end = point_keyframes(f, scenario(f))
        fig["hours"] += (end - start) / 3600.0
        line = []
        for lever in SETTINGS:
            outs = detect_flight(kfs, params[lever])
            ws = [o.window for o in outs if o.window is not None and o.window.judged]
            decl = _declared(outs)
            g = fig[f"lever_{lever}"]
            g["declarations"] += len(decl)
            g["flights"] += bool(decl)
            g["by"].update("/".join(c) for c in decl)
            g["sedcp_votes"] += sum(w.flags.get("sedcp", False) for w in ws)
            line.append(f"{len(decl)} declared, {sum(w.flags.get('sedcp', False) for w in ws)} sedcp votes")
            if lever:
                factors += [floor_factor(w.fit_lever) for w in ws if w.fit_lever is not None]
                noise += [m for w in ws if (m := _deviation(w, params[lever].window))]
        if line[0] != line[1]:
            print(f"{f.flight_id} ({f.condition.label()}): without the lever {line[0]}; with it {line[1]}")
    fig["hours"] = round(fig["hours"], 2)
    # how much the lever raises the floor: its factor's quantiles, and the share raised by half or more
    fig["judged_windows"] = len(factors)
    q = np.quantile(factors, [0.5, 0.9, 0.99, 1.0]) if factors else [math.nan] * 4
    fig["floor_factor"] = dict(
        zip(("p50", "p90", "p99", "max"), (round(float(x), 2) for x in q), strict=True)
    )
    fig["floor_raised_1_5x_pct"] = round(100.0 * sum(x >= 1.5 for x in factors) / max(len(factors), 1), 2)
    fig["deviation_by_lever"] = _by_lever(noise)
    for lever in SETTINGS:
        fig[f"lever_{lever}"]["by"] = dict(fig[f"lever_{lever}"]["by"])
    return fig


LEVER_BINS = (0.0, 0.45, 0.55, 0.65, 0.75, 0.9, 1.1, 1.4, math.inf)


def _deviation(w: WindowResult, k: int) -> tuple[float, float] | None:
    """(lever, mean deviation per point in metres) of a window judged in metres (a known height)."""
    if w.fit_lever is None or w.sedcp_m is None or w.unit_source != "altitude":
        return None
    return w.fit_lever, w.sedcp_m / k


def _by_lever(noise: Sequence[tuple[float, float]]) -> dict[str, dict[str, float]]:
    """The clean windows' mean deviation per point (metres) by the fit's lever: its median and p99 grow
    as the lever does, which is what `floor_factor` models."""
    out = {}
    lv, dev = np.array([n[0] for n in noise]), np.array([n[1] for n in noise])
    for lo, hi in itertools.pairwise(LEVER_BINS):
        d = dev[(lv >= lo) & (lv < hi)]
        if len(d):
            q = np.quantile(d, [0.5, 0.99])
            out[f"{lo:g}-{hi:g}"] = {
                "windows": len(d),
                "p50": round(float(q[0]), 2),
                "p99": round(float(q[1]), 2),
            }
    return out


def _declared(outs: Sequence[DetectorOutput]) -> list[tuple[str, ...]]:
    return [o.change.measures for o in outs if o.change is not None and o.change.kind == "spoofing_declared"]


def _attacked(flights: Sequence[CampaignFlight], params: dict[bool, DetectorParams]) -> dict[str, Any]:
    """Per family: flights, missed and the summed delay under each setting, and the flights whose delay
    grew."""
    fig: dict[str, Any] = {}
    for f in flights:
        assert f.attack is not None
        kfs, start, _ = point_keyframes(f, scenario(f))
        onset = start + f.attack.onset_s
        js = [judge(detect_flight(kfs, params[lever]), params[lever], start, onset) for lever in SETTINGS]
        fam = fig.setdefault(
            f.attack.family, {"flights": 0, "missed": [0, 0], "delay_s": [0.0, 0.0], "grew": []}
        )
        fam["flights"] += 1
        for i, j in enumerate(js):
            if j.delay_s is None:
                fam["missed"][i] += 1
            else:
                fam["delay_s"][i] = round(fam["delay_s"][i] + j.delay_s, 2)
        before, after = js[0].delay_s, js[1].delay_s
        if before != after:
            print(
                f"{f.flight_id} ({f.condition.label()}): delay {before} s without the lever, {after} s with"
            )
            if after is None or (before is not None and after > before):
                fam["grew"].append(f.flight_id)
    return fig


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=45.0, help="the campaign plan's --hours (default 45)")
    ap.add_argument("--attacks", type=int, default=6, help="the plan's --attacks (default 6)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clean", type=int, default=0, help="only the first N clean point flights (0: all)")
    ap.add_argument("--attacked", type=int, default=2, help="attacked point flights per family and size")
    a = ap.parse_args(argv)
    t0 = time.time()
    base = config_params(None)
    params = {lever: dataclasses.replace(base, floor_by_lever=lever) for lever in SETTINGS}
    plan = Plan(a.hours, a.attacks, 0.2, a.seed).flights("", ())
    clean = [f for f in plan if not f.video and f.attack is None][: a.clean or None]
    per: Counter[tuple[str, float]] = Counter()
    attacked = []
    for f in plan:
        if f.video or f.attack is None or per[(f.attack.family, f.attack.size)] >= a.attacked:
            continue
        per[(f.attack.family, f.attack.size)] += 1
        attacked.append(f)
    fig: dict[str, Any] = {"clean": _clean(clean, params), "attacked": _attacked(attacked, params)}
    fig["seconds"] = round(time.time() - t0, 1)
    print(json.dumps(fig))
    return fig


if __name__ == "__main__":
    main()
