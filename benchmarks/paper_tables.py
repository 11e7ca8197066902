"""The paper's Tables 3-6 on simulated flights: fake GPS positions detected per measure and window size,
beside the paper's numbers, with the paper's thresholds and with thresholds calibrated on clean
simulated flights; the delay from onset to declaration; false declarations on the clean flights.

Each scenario is simulated (640x480, 100 m, 10 m/s) and replayed once through the daemon's pipeline; its
keyframes are then judged for every window size and threshold set by the same detector.

Run: python benchmarks/paper_tables.py [--markdown docs/paper_tables.md]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.calibration import thresholds_from_clean
from vospoof_companion.detection.params import MEASURES, DetectorParams
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

ATTACKS = {
    "Table 3: redirection (20 deg)": ["redirection"],
    "Table 4: several bends": ["bends"],
    "Table 5: incremental (1 deg per step)": ["incremental"],
    "Table 6: velocity only (k = 9)": ["velocity_1_1", "velocity_1_2", "velocity_1_3"],
    "Fig. 18: drift (k = 9)": ["drift_1", "drift_2", "drift_3", "drift_4", "drift_5"],
}
CLEAN = ["clean", "survey", "strapdown", "water"]
PAPER = {  # the paper's counts and percentages: (SEDCP, HOD_AD, HOD_TD)
    ("redirection", 9): ("33 (100%)", "13 (39%)", "13 (39%)"),
    ("redirection", 15): ("33 (100%)", "19 (57%)", "19 (57%)"),
    ("redirection", 21): ("33 (100%)", "25 (75%)", "25 (75%)"),
    ("bends", 9): ("54 (84%)", "44 (69%)", "50 (78%)"),
    ("bends", 15): ("64 (100%)", "55 (86%)", "59 (92%)"),
    ("bends", 21): ("64 (100%)", "62 (97%)", "64 (100%)"),
    ("incremental", 9): ("31 (97%)", "12 (38%)", "11 (34%)"),
    ("incremental", 15): ("31 (97%)", "26 (81%)", "29 (91%)"),
    ("incremental", 21): ("32 (100%)", "27 (84%)", "29 (91%)"),
    ("velocity_1_1", 9): ("6 (18%)", "0 (0%)", "0 (0%)"),
    ("velocity_1_2", 9): ("7 (21%)", "0 (0%)", "0 (0%)"),
    ("velocity_1_3", 9): ("7 (21%)", "0 (0%)", "0 (0%)"),
}
CAL_SEED = 11  # clean calibration flights use another seed than the attacks' (1)


def flight_keyframes(name: str, tmp: Path, seed: int | None = None) -> tuple[list[Keyframe], float | None]:
    sc = load_scenario(name, {} if seed is None else {"seed": seed, "ground.seed": seed})
    flight = simulate(sc, tmp / f"{name}-{seed}")
    cfg = load_config(flight.out_dir / "replay.yaml")
    r = replay(
        flight.tlog, cfg, tmp / f"{name}-{seed}-replay", video=flight.video, show_progress=False, plots=False
    )
    return r.keyframes, flight.onset_unix_s


def count(kfs: list[Keyframe], onset: float | None, params: DetectorParams) -> dict:
    outs = detect_flight(kfs, params)
    fake = [o.window for o in outs if o.window and onset is not None and o.window.center_time_s >= onset]
    detected = {m: sum(w.flags.get(m, False) for w in fake) for m in MEASURES}
    decl = [o for o in outs if o.change and o.change.kind == "spoofing_declared"]
    first = decl[0].window if decl else None
    delay_s = delay_kf = None
    if first is not None and onset is not None:
        t_decl = first.end_time_s  # when the declaration is known
        delay_s = t_decl - onset
        delay_kf = sum(1 for k in kfs if onset <= k.time_s <= t_decl)
    return {
        "fake": len(fake),
        "detected": detected,
        "declarations": len(decl),
        "delay_s": delay_s,
        "delay_kf": delay_kf,
        "early": first is not None and onset is not None and first.end_time_s < onset,
    }


def cell(n: int, total: int) -> str:
    return f"{n} ({100 * n / total:.0f}%)" if total else "-"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    args = ap.parse_args()
    t_start = time.time()
    paper_params = detector_params(load_config("configs/paper.yaml"), "configs/paper.yaml")
    lines: list[str] = []
    fig: dict[str, float | int | None] = {}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        clean = {n: flight_keyframes(n, tmp, CAL_SEED)[0] for n in CLEAN}
        calibrated = {}
        for k in (9, 15, 21):
            p = dataclasses.replace(paper_params, window=k)
            windows = [o.window for kfs in clean.values() for o in detect_flight(kfs, p) if o.window]
            calibrated[k] = dataclasses.replace(
                p, thresholds=thresholds_from_clean(windows, 1.25, quantile=0.95)
            )
        lines.append("Thresholds calibrated on the clean flights (1.25 x the 95th percentile, seed 11):\n")
        lines.append("| k | SEDCP | HOD_AD | HOD_TD |\n|---|---|---|---|")
        for k, p in calibrated.items():
            lines.append(f"| {k} | " + " | ".join(f"{p.thresholds[m]:.4g}" for m in MEASURES) + " |")
        attacks = {n: flight_keyframes(n, tmp) for names in ATTACKS.values() for n in names}
        # the same attacks with clean flights of the attack seed, for the false-declaration count
        clean_same_seed = {n: flight_keyframes(n, tmp)[0] for n in CLEAN}
    for title, names in ATTACKS.items():
        ks = (9,) if "k = 9" in title else (9, 15, 21)
        lines.append(f"\n### {title}\n")
        lines.append("| scenario | k | fake | thresholds | SEDCP | HOD_AD | HOD_TD | declared after |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for n in names:
            kfs, onset = attacks[n]
            for k in ks:
                for label, p in (
                    ("paper", dataclasses.replace(paper_params, window=k)),
                    ("calibrated", calibrated[k]),
                ):
                    c = count(kfs, onset, p)
                    delay = (
                        "not declared"
                        if c["delay_s"] is None
                        else f"{c['delay_s']:.1f} s / {c['delay_kf']} kf"
                    )
                    lines.append(
                        f"| {n} | {k} | {c['fake']} | {label} | "
                        + " | ".join(cell(c["detected"][m], c["fake"]) for m in MEASURES)
                        + f" | {delay} |"
                    )
                    fig[f"{n}_k{k}_{label}_sedcp_pct"] = round(
                        100 * c["detected"]["sedcp"] / max(1, c["fake"]), 1
                    )
                    fig[f"{n}_k{k}_{label}_delay_s"] = (
                        None if c["delay_s"] is None else round(c["delay_s"], 2)
                    )
                if (n, k) in PAPER:
                    lines.append(f"| {n} | {k} | | *paper* | " + " | ".join(PAPER[(n, k)]) + " | |")
    lines.append("\n### False declarations on clean flights\n")
    lines.append(
        "| flight | seed | windows judged (k = 9) | declarations, paper thresholds k = 9 / 15 / 21 "
        "| calibrated k = 9 / 15 / 21 |"
    )
    lines.append("|---|---|---|---|---|")
    false_paper = false_cal = 0
    for seed, flights in ((CAL_SEED, clean), (1, clean_same_seed)):
        for n, kfs in flights.items():
            judged = sum(
                o.window.judged
                for o in detect_flight(kfs, dataclasses.replace(paper_params, window=9))
                if o.window
            )
            a = [
                count(kfs, None, dataclasses.replace(paper_params, window=k))["declarations"]
                for k in (9, 15, 21)
            ]
            b = [count(kfs, None, calibrated[k])["declarations"] for k in (9, 15, 21)]
            false_paper += sum(a)
            false_cal += sum(b) if seed != CAL_SEED else 0
            lines.append(
                f"| {n} | {seed} | {judged} | {' / '.join(map(str, a))} | {' / '.join(map(str, b))}"
                + (" (calibration flight)" if seed == CAL_SEED else "")
                + " |"
            )
    fig["false_declarations_paper_thresholds"] = false_paper
    fig["false_declarations_calibrated_heldout"] = false_cal
    fig["seconds"] = round(time.time() - t_start, 1)
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(HEADER + text + "\n\n" + READING)
    print(json.dumps(fig))


HEADER = """# The paper's tables on simulated flights

Made by `python benchmarks/paper_tables.py --markdown docs/paper_tables.md` (about 10 minutes on one
core). Each scenario (`vospoof_companion/sim/scenarios/`) is simulated at 640x480, 100 m above ground,
10 m/s, GPS with Gauss-Markov error (sigma 0.75 m, tau 60 s) plus 0.2 m white noise and 0.1 s latency,
and replayed once through the daemon's pipeline; its keyframes (about 20 m apart) are then judged for
each window size k and threshold set. "fake" counts windows centred on a fake GPS position (on or after
the onset); a fake position is detected when its window is flagged. "paper" is `configs/paper.yaml`
(the published thresholds 0.31 / 0.002 / 0.13, no metric floor); "calibrated" uses 1.25 x the 95th
percentile of each measure over four clean flights of another seed (clean line, survey with stops and
turns on the spot, swaying strapdown camera, lake). "declared after" is the time (and the
keyframes) from the onset to the moment the declaration is known: the window centred on the first fake
position needs (k-1)/2 more keyframes.

What to read in it: the published method sees a redirection or a speed change only while it is inside
the window (see `../shared/paper/NOTES.md`), so after the bend has passed the fake positions are no longer
flagged, whatever the threshold. The paper's counts came from real imagery whose GPS and camera tracks
came from different flight lines; on a clean simulation the measures fall back to the noise floor once
the bend has left the window.

"""


READING = (
    """## Reading

(Written for the figures of 2026-12-13; re-read them against a new run.)
"""
    + """
- With the published thresholds (tuned at k = 9 on other data), k = 15 and 21 declare on almost every
  clean flight (SEDCP is a sum over the window, so its noise floor grows with k): negative delays are those
  false declarations, before the attack.
- With thresholds calibrated on clean flights of another seed there should be no false declaration on the
  held-out clean flights.
- As NOTES.md predicts, a redirection or a speed change is seen only while it is inside the window; an
  incremental turn, whose shape keeps changing, is caught all along.
"""
)


if __name__ == "__main__":
    main()
