"""The turn CUSUM against its GPS noise: a rendered flight's keyframes (its VO kept) with the GPS drawn
again from the flight's true (or spoofed) track with fresh noise, many times: how far a clean flight's
largest turn_cusum, or a turning spoof's delay, is one draw's luck (docs/beyond.md, Turns).

A flight's own result is one draw of its GPS noise; the beyond.py targets and the campaign's margins are
each judged on one. Here the noise is drawn as the simulator draws it (`sim/simulate.py`: the scenario's
Gauss-Markov and white error at its fix rate, interpolated linearly at each keyframe's time, as the
pipeline interpolates fixes), `--draws` times with seeds 1, 7920, ...; with `--scale 0` the GPS is the
truth, which leaves VO's and the alignment's own part.

Flights: `--beyond ROW:SEED ...` from a beyond.py cache (`--cache DIR`, as `benchmarks/beyond.py --cache`
writes it), `--campaign ID ...` flown again from the campaign's plan (`--hours 45 --attacks 6 --seed 1`:
a rendered one takes about 20 s of CPU). `--set KEY=VALUE` changes the detector's config.

Run: python benchmarks/turn_noise.py --cache DIR --beyond corridor_turns_shrunk:1 corridor_timed:1
         --campaign clean-video-00092 [--draws 200] [--set detector.turn.allowance_pair_m=0]
Last line: JSON, per flight its value as flown and the draws' median, p90 and share declared (clean;
the largest turn_cusum as a share of its threshold) or within beyond's 25 s (turning; delay in s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np
from vospoof_companion.bench.campaign import Plan, rendered_keyframes, scenario
from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.gps_noise import gauss_markov_noise
from vospoof_companion.sim.scenario import load_scenario, spoofed_track
from vospoof_companion.sim.simulate import true_motion

sys.path.insert(0, str(Path(__file__).resolve().parent))
import beyond  # its rows, cache keys and judging

DEADLINE_S = beyond.TURN_DEADLINE_S


class Redraw:
    """A flight's keyframes with their GPS drawn again: the track the GPS follows (spoofed after the
    onset) at each keyframe's time, plus the scenario's noise drawn with a seed."""

    def __init__(self, sc: dict[str, Any], kfs: list[Keyframe]) -> None:
        m, self.gps = true_motion(sc), sc["gps"]
        east, north = spoofed_track(m.time_s, m.east, m.north, sc["spoof"], float(m.time_s[0]))
        self.plane = LocalTangentPlane(float(sc["home"][0]), float(sc["home"][1]), float(sc["home_alt_m"]))
        self.t_fix = np.arange(m.time_s[0], m.time_s[-1], 1.0 / float(self.gps["rate_hz"]))
        self.t_kf = np.array([k.time_s for k in kfs])
        self.track = np.interp(self.t_kf, m.time_s, east) + 1j * np.interp(self.t_kf, m.time_s, north)
        self.kfs = kfs

    def draw(self, seed: int, scale: float) -> list[Keyframe]:
        g = self.gps
        err = gauss_markov_noise(
            self.t_fix, scale * float(g["sigma_m"]), float(g["tau_s"]), scale * float(g["white_m"]), seed
        )
        at = (
            self.track
            + np.interp(self.t_kf, self.t_fix, err.real)
            + 1j * np.interp(self.t_kf, self.t_fix, err.imag)
        )
        lat, lon, _ = self.plane.to_geodetic(at.real, at.imag)
        return [
            k
            if k.gps is None
            else dataclasses.replace(k, gps=dataclasses.replace(k.gps, lat_deg=a, lon_deg=b))
            for k, a, b in zip(self.kfs, lat.tolist(), lon.tolist(), strict=True)
        ]


def clean_peak(kfs: list[Keyframe], p: DetectorParams) -> float:
    """The largest turn_cusum over the flight, as a share of its threshold."""
    outs = detect_flight(kfs, p)
    top = max(
        (o.window.measures.get("turn_cusum", 0.0) for o in outs if o.window and o.window.judged), default=0.0
    )
    return top / p.thresholds["turn_cusum"]


def delay(kfs: list[Keyframe], onset: float, p: DetectorParams) -> float:
    d = beyond.judge(kfs, onset, p)["delay_s"]
    return float("inf") if d is None else float(d)


def outcome(kfs: list[Keyframe], onset: float | None, p: DetectorParams) -> float:
    """A clean flight's largest turn_cusum (share), a turning spoof's delay (s)."""
    return clean_peak(kfs, p) if onset is None else delay(kfs, onset, p)


def summary(as_flown: float, draws: list[float], onset: float | None) -> dict[str, Any]:
    x = np.array(draws)
    hit = x >= 1.0 if onset is None else x <= DEADLINE_S
    return {
        "as_flown": round(as_flown, 3),
        "median": round(float(np.median(x)), 3),
        "p90": round(float(np.quantile(x, 0.9)), 3),
        "declared_share" if onset is None else f"within_{DEADLINE_S:g}_s_share": round(float(hit.mean()), 3),
    }


def flights(a: argparse.Namespace) -> list[tuple[str, dict[str, Any], list[Keyframe], float | None]]:
    """(name, scenario, keyframes, onset) of each flight asked for."""
    out = []
    for item in a.beyond:
        row, seed = item.split(":")
        key, kfs, onset = pickle.loads((a.cache / f"{row}-{seed}.pkl").read_bytes())
        name, overrides = {**beyond.SURVEYS, **beyond.TURNS}.get(row, (row, {}))
        sc = load_scenario(name, {**overrides, "seed": int(seed), "ground.seed": int(seed)})
        out.append((key, sc, kfs, onset))
    plan = {f.flight_id: f for f in Plan(a.hours, a.attacks, 0.2, a.seed).flights(str(a.work), ())}
    for fid in a.campaign:
        f = plan[fid]
        if not f.video:
            raise SystemExit(f"--campaign: {fid} is a point flight (its noise is its seed: clean_turns.py)")
        sc = scenario(f)
        kfs, start, _ = rendered_keyframes(f, sc)
        out.append((fid, sc, kfs, None if f.attack is None else start + f.attack.onset_s))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--beyond", nargs="*", default=[], metavar="ROW:SEED", help="rows of a beyond.py cache")
    ap.add_argument("--cache", type=Path, help="the beyond.py cache (--cache DIR) the rows are read from")
    ap.add_argument("--campaign", nargs="*", default=[], metavar="ID", help="rendered flights of the plan")
    ap.add_argument("--hours", type=float, default=45.0)
    ap.add_argument("--attacks", type=int, default=6)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--work", type=Path, default=Path("out/turn_noise"), help="where a flight is rendered")
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--scale", type=float, default=1.0, help="the noise's scale (0: the GPS is the truth)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a config override")
    a = ap.parse_args()
    if a.beyond and a.cache is None:
        ap.error("--beyond needs --cache")
    over = dict(s.split("=", 1) for s in a.set)
    p = detector_params(load_config(None, {k: float(v) for k, v in over.items()}), "defaults")
    fig: dict[str, Any] = {"draws": a.draws, "scale": a.scale, "set": over}
    for name, sc, kfs, onset in flights(a):
        r = Redraw(sc, kfs)
        draws = [outcome(r.draw(1 + 7919 * s, a.scale), onset, p) for s in range(a.draws)]
        fig[name] = summary(outcome(kfs, onset, p), draws, onset)
        print(name, fig[name], flush=True)
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
