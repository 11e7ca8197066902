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
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.calibration import thresholds_from_clean
from vospoof_companion.detection.params import PAPER_MEASURES, DetectorParams
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

KS = (9, 15, 21)


@dataclass(frozen=True)
class AttackTable:
    title: str
    scenarios: tuple[str, ...]
    ks: tuple[int, ...] = KS
    shape: str = ""  # for the reading: "sustained" (a change that stays) or "changing" (keeps changing)


ATTACKS = (
    AttackTable("Table 3: redirection (20 deg)", ("redirection",), shape="sustained"),
    AttackTable("Table 4: several bends", ("bends",)),
    AttackTable("Table 5: incremental (1 deg per step)", ("incremental",), shape="changing"),
    AttackTable(
        "Table 6: velocity only (k = 9)", ("velocity_1_1", "velocity_1_2", "velocity_1_3"), (9,), "sustained"
    ),
    AttackTable("Fig. 18: drift (k = 9)", ("drift_1", "drift_2", "drift_3", "drift_4", "drift_5"), (9,)),
)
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


@dataclass(frozen=True)
class Count:
    """One flight judged with one window size and threshold set."""

    fake: int  # windows centred on a fake GPS position
    detected: dict[str, int]  # of those, flagged by each of the paper's measures
    declarations: int
    delay_s: float | None  # onset to the first declaration (negative: declared before the onset)
    delay_kf: int | None  # keyframes from the onset to the first declaration
    early: bool  # the first declaration came before the onset: a false one


@dataclass(frozen=True)
class AttackRun:
    scenario: str
    k: int
    thresholds: str  # "paper" | "calibrated"
    count: Count

    def sedcp_pct(self) -> float:
        return 100 * self.count.detected["sedcp"] / max(1, self.count.fake)


@dataclass(frozen=True)
class CleanRun:
    flight: str
    seed: int
    judged: int  # windows judged at k = 9
    paper: tuple[int, ...]  # declarations with the paper's thresholds at each of KS
    calibrated: tuple[int, ...]  # and with the calibrated ones


def flight_keyframes(name: str, tmp: Path, seed: int | None = None) -> tuple[list[Keyframe], float | None]:
    sc = load_scenario(name, {} if seed is None else {"seed": seed, "ground.seed": seed})
    flight = simulate(sc, tmp / f"{name}-{seed}")
    cfg = load_config(flight.out_dir / "replay.yaml")
    r = replay(
        flight.tlog, cfg, tmp / f"{name}-{seed}-replay", video=flight.video, show_progress=False, plots=False
    )
    return r.keyframes, flight.onset_unix_s


def count(kfs: list[Keyframe], onset: float | None, params: DetectorParams) -> Count:
    outs = detect_flight(kfs, params)
    fake = [o.window for o in outs if o.window and onset is not None and o.window.center_time_s >= onset]
    detected = {m: sum(w.flags.get(m, False) for w in fake) for m in PAPER_MEASURES}
    decl = [o for o in outs if o.change and o.change.kind == "spoofing_declared"]
    first = decl[0].window if decl else None
    delay_s = delay_kf = None
    if first is not None and onset is not None:
        t_decl = first.end_time_s  # when the declaration is known
        delay_s = t_decl - onset
        delay_kf = sum(1 for k in kfs if onset <= k.time_s <= t_decl)
    return Count(
        len(fake),
        detected,
        len(decl),
        delay_s,
        delay_kf,
        first is not None and onset is not None and first.end_time_s < onset,
    )


def cell(n: int, total: int) -> str:
    return f"{n} ({100 * n / total:.0f}%)" if total else "-"


def calibrate(paper: DetectorParams, clean: dict[str, list[Keyframe]]) -> dict[int, DetectorParams]:
    """The paper's method with its three thresholds set from the clean flights, for each k."""
    calibrated = {}
    for k in KS:
        p = dataclasses.replace(paper, window=k)
        windows = [o.window for kfs in clean.values() for o in detect_flight(kfs, p) if o.window]
        thresholds = thresholds_from_clean(windows, 1.25, PAPER_MEASURES, quantile=0.95)
        calibrated[k] = dataclasses.replace(p, thresholds=thresholds)
    return calibrated


def judge_attacks(
    attacks: dict[str, tuple[list[Keyframe], float | None]],
    paper: DetectorParams,
    calibrated: dict[int, DetectorParams],
) -> list[AttackRun]:
    runs = []
    for table in ATTACKS:
        for n in table.scenarios:
            kfs, onset = attacks[n]
            for k in table.ks:
                for label, p in (
                    ("paper", dataclasses.replace(paper, window=k)),
                    ("calibrated", calibrated[k]),
                ):
                    runs.append(AttackRun(n, k, label, count(kfs, onset, p)))
    return runs


def judge_clean(
    flights: dict[int, dict[str, list[Keyframe]]],
    paper: DetectorParams,
    calibrated: dict[int, DetectorParams],
) -> list[CleanRun]:
    runs = []
    for seed, by_name in flights.items():
        for n, kfs in by_name.items():
            judged = sum(
                o.window.judged for o in detect_flight(kfs, dataclasses.replace(paper, window=9)) if o.window
            )
            a = tuple(count(kfs, None, dataclasses.replace(paper, window=k)).declarations for k in KS)
            b = tuple(count(kfs, None, calibrated[k]).declarations for k in KS)
            runs.append(CleanRun(n, seed, judged, a, b))
    return runs


def tables(calibrated: dict[int, DetectorParams], attacks: list[AttackRun], clean: list[CleanRun]) -> str:
    lines = ["Thresholds calibrated on the clean flights (1.25 x the 95th percentile, seed 11):\n"]
    lines.append("| k | SEDCP | HOD_AD | HOD_TD |\n|---|---|---|---|")
    for k, p in calibrated.items():
        lines.append(f"| {k} | " + " | ".join(f"{p.thresholds[m]:.4g}" for m in PAPER_MEASURES) + " |")
    for table in ATTACKS:
        lines.append(f"\n### {table.title}\n")
        lines.append("| scenario | k | fake | thresholds | SEDCP | HOD_AD | HOD_TD | declared after |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for r in (r for r in attacks if r.scenario in table.scenarios):
            c = r.count
            delay = "not declared" if c.delay_s is None else f"{c.delay_s:.1f} s / {c.delay_kf} kf"
            lines.append(
                f"| {r.scenario} | {r.k} | {c.fake} | {r.thresholds} | "
                + " | ".join(cell(c.detected[m], c.fake) for m in PAPER_MEASURES)
                + f" | {delay} |"
            )
            if r.thresholds == "calibrated" and (r.scenario, r.k) in PAPER:
                lines.append(
                    f"| {r.scenario} | {r.k} | | *paper* | " + " | ".join(PAPER[(r.scenario, r.k)]) + " | |"
                )
    lines.append("\n### False declarations on clean flights\n")
    lines.append(
        "| flight | seed | windows judged (k = 9) | declarations, paper thresholds k = 9 / 15 / 21 "
        "| calibrated k = 9 / 15 / 21 |"
    )
    lines.append("|---|---|---|---|---|")
    for f in clean:
        lines.append(
            f"| {f.flight} | {f.seed} | {f.judged} | {' / '.join(map(str, f.paper))} | "
            f"{' / '.join(map(str, f.calibrated))}"
            + (" (calibration flight)" if f.seed == CAL_SEED else "")
            + " |"
        )
    return "\n".join(lines)


def span(values: list[float], fmt: str = "{:.0f}") -> str:
    lo, hi = min(values), max(values)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}-{fmt.format(hi)}"


def listing(values: list[int] | list[str]) -> str:
    """ "a, b and c": one value per window size, in the order of KS."""
    v = [str(x) for x in values]
    return f"{', '.join(v[:-1])} and {v[-1]}"


AT_KS = f"k = {listing(list(KS))}"


def reading(attacks: list[AttackRun], clean: list[CleanRun]) -> str:
    """The paragraph under the tables, in sentences made from the figures of this run."""
    shape_of = {n: t.shape for t in ATTACKS for n in t.scenarios}
    out: list[str] = []
    n_clean = len(clean)
    flights_declaring = [sum(1 for c in clean if c.paper[i]) for i in range(len(KS))]
    early = [sum(1 for r in attacks if r.thresholds == "paper" and r.k == k and r.count.early) for k in KS]
    runs_at = [sum(1 for r in attacks if r.thresholds == "paper" and r.k == k) for k in KS]
    text = (
        f"- With the published thresholds (tuned at k = 9 on other data), "
        f"of the {n_clean} clean flights {listing(flights_declaring)} declare spoofing at {AT_KS}, and "
        f"{listing([f'{e} of {n}' for e, n in zip(early, runs_at, strict=True)])} attack flights are "
        "declared before the onset (the negative delays), at the same k: false declarations too."
    )
    if flights_declaring[-1] > flights_declaring[0]:
        text += (
            " False declarations grow with k: SEDCP is a sum over the window, so its noise floor grows with "
            "k while the threshold stays."
        )
    out.append(text)
    held_out = [c for c in clean if c.seed != CAL_SEED]
    false_cal = [sum(c.calibrated[i] for c in held_out) for i in range(len(KS))]
    early_cal = sum(1 for r in attacks if r.thresholds == "calibrated" and r.count.early)
    text = (
        f"- With thresholds calibrated on the clean flights of seed {CAL_SEED}, the {len(held_out)} held-out "
        f"clean flights give {listing(false_cal)} false declarations at {AT_KS}"
        + (f", and {early_cal} attack flights are declared before the onset." if early_cal else ".")
    )
    for k in KS:
        runs = [r for r in attacks if r.thresholds == "calibrated" and r.k == k]
        late = [r.count for r in runs if r.count.delay_s is not None and not r.count.early]
        missed = [r.scenario for r in runs if r.count.delay_s is None]
        text += f" At k = {k}, {len(late)} of {len(runs)} attack flights are declared after the onset"
        if late:
            text += (
                f", {span([float(c.delay_kf or 0) for c in late])} keyframes "
                f"({span([c.delay_s or 0.0 for c in late], '{:.1f}')} s) after it"
            )
        text += f" (not declared: {', '.join(missed)})." if missed else "."
    out.append(text)
    flagged = []
    for table in ATTACKS:
        runs = [r for r in attacks if r.thresholds == "calibrated" and r.scenario in table.scenarios]
        # the paper's SEDCP percentage, from its "33 (100%)"
        theirs = [
            float(PAPER[r.scenario, r.k][0].split("(")[1].rstrip("%)"))
            for r in runs
            if (r.scenario, r.k) in PAPER
        ]
        flagged.append(
            f"{table.title.split(': ', 1)[1]} {span([r.sedcp_pct() for r in runs])} %"
            + (f" (paper: {span(theirs)} %)" if theirs else "")
        )
    text = (
        "- Fake positions flagged by SEDCP with the calibrated thresholds, over the window sizes: "
        + "; ".join(flagged)
        + "."
    )
    sustained, changing = (
        [r.sedcp_pct() for r in attacks if r.thresholds == "calibrated" and shape_of[r.scenario] == shape]
        for shape in ("sustained", "changing")
    )
    if max(sustained) < min(changing):
        text += (
            " As NOTES.md predicts, a sustained redirection or speed change is seen only while it is inside"
            " the window, while an incremental turn, whose shape keeps changing, is caught all along."
        )
    else:
        text += (
            " NOTES.md predicts that a sustained redirection or speed change is seen only while it is inside"
            " the window, and an incremental turn all along; these figures do not show that difference."
        )
    out.append(text)
    return "## Reading\n\n(Written by `benchmarks/paper_tables.py` from the figures above.)\n\n" + "\n".join(
        textwrap.fill(t, 110, subsequent_indent="  ") for t in out
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    args = ap.parse_args()
    t_start = time.time()
    paper = detector_params(load_config("configs/paper.yaml"), "configs/paper.yaml")
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        clean = {n: flight_keyframes(n, tmp, CAL_SEED)[0] for n in CLEAN}
        calibrated = calibrate(paper, clean)
        attacks = {n: flight_keyframes(n, tmp) for t in ATTACKS for n in t.scenarios}
        # clean flights of the attacks' seed, held out from the calibration
        held_out = {n: flight_keyframes(n, tmp)[0] for n in CLEAN}
    attack_runs = judge_attacks(attacks, paper, calibrated)
    clean_runs = judge_clean({CAL_SEED: clean, 1: held_out}, paper, calibrated)
    text = tables(calibrated, attack_runs, clean_runs) + "\n\n" + reading(attack_runs, clean_runs)
    fig: dict[str, float | int | None] = {}
    for r in attack_runs:
        fig[f"{r.scenario}_k{r.k}_{r.thresholds}_sedcp_pct"] = round(r.sedcp_pct(), 1)
        fig[f"{r.scenario}_k{r.k}_{r.thresholds}_delay_s"] = (
            None if r.count.delay_s is None else round(r.count.delay_s, 2)
        )
    for i, k in enumerate(KS):
        fig[f"false_declarations_paper_thresholds_k{k}"] = sum(c.paper[i] for c in clean_runs)
        fig[f"false_declarations_calibrated_heldout_k{k}"] = sum(
            c.calibrated[i] for c in clean_runs if c.seed != CAL_SEED
        )
    fig["seconds"] = round(time.time() - t_start, 1)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(HEADER + text + "\n")
    print(json.dumps(fig))


HEADER = """# The paper's tables on simulated flights

Made by `python benchmarks/paper_tables.py --markdown docs/paper_tables.md` (6 minutes of CPU on one
core; 12 minutes on a busy shared 2-core machine). Each scenario (`vospoof_companion/sim/scenarios/`) is
simulated at 640x480, 100 m above ground, 10 m/s, GPS with Gauss-Markov error (sigma 0.75 m, tau 60 s)
plus 0.2 m white noise and 0.1 s latency, and replayed once through the daemon's pipeline; its keyframes
(about 20 m apart) are then judged for each window size k and threshold set. "fake" counts windows
centred on a fake GPS position (on or after the onset); a fake position is detected when its window is
flagged. "paper" is `configs/paper.yaml` (the published thresholds 0.31 / 0.002 / 0.13, no metric floor);
"calibrated" uses 1.25 x the 95th percentile of each measure over four clean flights of another seed
(clean line, survey with stops and turns on the spot, swaying strapdown camera, lake). "declared after"
is the time (and the keyframes) from the onset to the moment the declaration is known: the window centred
on the first fake position needs (k-1)/2 more keyframes.

Context for the figures: the published method fits away any rotation and scale that is constant inside
the window, so it is expected to see a redirection or a speed change only while it is inside the window
(see `../shared/paper/NOTES.md`). The paper's counts came from real imagery whose GPS and camera tracks
came from two different flight lines, with slightly different speeds, which its measures also picked up.
The reading at the end is written by the benchmark from the figures of the run.

"""


if __name__ == "__main__":
    main()
