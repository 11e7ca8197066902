"""Beyond the paper: course and speed against the compass and the altitude, on the simulator's scenarios
at k = 9, beside the paper's method on the same keyframes; then the clean flights (simulated and
recorded) for false declarations, and the SITL 50 m GPS jump.

Each scenario is simulated (640x480, 100 m, 10 m/s) and replayed once through the daemon's pipeline with
the shipped defaults (course and speed references learned in flight, GPS latency estimated); the same
keyframes are judged again with configs/paper.yaml for the paper's columns. A fake position is detected
when the window centred on it votes for a declaration (flagged by a declaring measure).

Run: python benchmarks/beyond.py [--markdown docs/beyond_tables.md] [--jobs 2]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.decision import Declarer
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import DetectorOutput, Keyframe, StateChange, WindowResult
from vospoof_companion.replay.replay import replay

from paper_tables import flight_keyframes

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "tlogs"
FAMILIES = {
    "velocity only": ["velocity_1_1", "velocity_1_2", "velocity_1_3"],
    "sustained redirection": ["drift_1", "drift_2", "drift_3", "drift_5", "redirection"],
    "incremental (1 deg per step)": ["incremental"],
    "bends": ["bends"],
}
PAPER_PCT = {  # the paper's best measure at k = 9 (Tables 3-6), for the same kind of attack
    "velocity_1_1": "18 % (SEDCP)",
    "velocity_1_2": "21 % (SEDCP)",
    "velocity_1_3": "21 % (SEDCP)",
    "redirection": "100 % SEDCP, 39 % HOD_AD (20 deg)",
    "drift_3": "39 % (HOD_AD, Table 3)",
    "incremental": "97 % (SEDCP)",
    "bends": "84 % (SEDCP)",
}
CLEAN_SIM = ["clean", "survey", "strapdown", "water"]
CLEAN_LOGS = {
    "sitl/copter_square_clean.tlog": {},
    "uavlogviewer_vtol.tlog": {},
    "dronekit_flight_replay_flight.tlog": {"camera.fps": 5.0},
}
JUMP_LOG = "sitl/copter_square_gps_jump50m_east.tlog"
TARGETS = {
    "velocity_1_1": 90,
    "velocity_1_2": 95,
    "velocity_1_3": 95,
    "drift_3": 90,
    "incremental": 95,
}


def sim_job(args: tuple[str, int | None, str]) -> tuple[str, list[Keyframe], float | None]:
    name, seed, tmp = args
    kfs, onset = flight_keyframes(name, Path(tmp), seed)
    return f"{name}:{seed}", kfs, onset


def log_job(args: tuple[str, dict, str]) -> tuple[str, list[Keyframe], int]:
    name, overrides, tmp = args
    r = replay(
        SHARED / name,
        load_config(None, overrides),
        Path(tmp) / name.replace("/", "_"),
        synthetic_camera=True,
        show_progress=False,
        plots=False,
    )
    return name, r.keyframes, len(r.declarations)


def first_declaration(outs: list[DetectorOutput]) -> tuple[WindowResult, StateChange] | None:
    """The window whose end declared spoofing first, and the declaration."""
    return next(
        (
            (o.window, o.change)
            for o in outs
            if o.window and o.change and o.change.kind == "spoofing_declared"
        ),
        None,
    )


def judge(kfs: list[Keyframe], onset: float | None, p: DetectorParams) -> dict:
    outs = detect_flight(kfs, p)
    voter = Declarer(p)
    fake = [o.window for o in outs if o.window and onset is not None and o.window.center_time_s >= onset]
    detected = sum(voter.vote(w) for w in fake)
    # the windows that declared, and the declarations
    decl = [
        (o.window, o.change) for o in outs if o.window and o.change and o.change.kind == "spoofing_declared"
    ]
    first = decl[0] if decl else None
    delay_s: float | None = None
    delay_kf: int | None = None
    if first is not None and onset is not None and first[0].end_time_s >= onset:
        t_decl = first[0].end_time_s  # when the declaration is known
        delay_s = t_decl - onset
        delay_kf = sum(1 for k in kfs if onset <= k.time_s <= t_decl)
    return {
        "fake": len(fake),
        "detected": detected,
        "pct": round(100 * detected / len(fake), 1) if fake else None,
        "declarations": len(decl),
        "early": sum(1 for w, _ in decl if onset is not None and w.end_time_s < onset),
        "delay_s": delay_s,
        "delay_kf": delay_kf,
        "by": "/".join(first[1].measures) if first else "",
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    t0 = time.time()
    ours = detector_params(load_config(None), "defaults")
    paper = detector_params(load_config(ROOT / "configs/paper.yaml"), "configs/paper.yaml")
    attacks = [n for names in FAMILIES.values() for n in names]
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(args.jobs) as pool:
        sims = {
            key: (kfs, onset)
            for key, kfs, onset in pool.map(
                sim_job, [(n, None, tmp) for n in attacks] + [(n, s, tmp) for n in CLEAN_SIM for s in (1, 11)]
            )
        }
        logs = {
            name: (kfs, n) for name, kfs, n in pool.map(log_job, [(n, o, tmp) for n, o in CLEAN_LOGS.items()])
        }
        _, jump_kfs, _ = log_job((JUMP_LOG, {}, tmp))
    lines: list[str] = []
    fig: dict[str, float | int | None] = {}
    for family, names in FAMILIES.items():
        lines.append(f"\n### {family} (k = 9)\n")
        lines.append(
            "| scenario | fake | ours: detected | declared after | by | paper method here | paper reported |"
        )
        lines.append("|---|---|---|---|---|---|---|")
        for n in names:
            kfs, onset = sims[f"{n}:None"]
            a, b = judge(kfs, onset, ours), judge(kfs, onset, paper)
            after = "not declared" if a["delay_s"] is None else f"{a['delay_s']:.1f} s / {a['delay_kf']} kf"
            lines.append(
                f"| {n} | {a['fake']} | {a['detected']} ({a['pct']:.0f} %) | {after} | {a['by']} "
                f"| {b['detected']} ({b['pct']:.0f} %) | {PAPER_PCT.get(n, '-')} |"
            )
            fig[f"{n}_detected_pct"] = a["pct"]
            fig[f"{n}_paper_method_pct"] = b["pct"]
            fig[f"{n}_delay_kf"] = a["delay_kf"]
            fig[f"{n}_early_declarations"] = a["early"]
    lines.append("\n### Clean flights: false declarations (shipped defaults)\n")
    lines.append("| flight | windows judged | course judged | speed judged | declarations |")
    lines.append("|---|---|---|---|---|")
    false_total = 0
    clean_sets = [(f"{n} (sim, seed {s})", sims[f"{n}:{s}"][0]) for n in CLEAN_SIM for s in (1, 11)]
    clean_sets += [(f"{n} (recorded)", logs[n][0]) for n in CLEAN_LOGS]
    for label, kfs in clean_sets:
        outs = detect_flight(kfs, ours)
        ws = [o.window for o in outs if o.window]
        false_decl = sum(1 for o in outs if o.change and o.change.kind == "spoofing_declared")
        false_total += false_decl
        lines.append(
            f"| {label} | {sum(w.judged for w in ws)} | {sum('course' in w.measures for w in ws)} "
            f"| {sum('speed' in w.measures for w in ws)} | {false_decl} |"
        )
    events = json.loads((SHARED / (JUMP_LOG + ".events.json")).read_text())["events"]
    jump_t = next(e["t_wall"] for e in events if e["event"] == "glitch_ramp_start")
    outs = detect_flight(jump_kfs, ours)
    decl = first_declaration(outs)
    jump_delay = None if decl is None else round(decl[0].end_time_s - jump_t, 2)
    paper_decl = first_declaration(detect_flight(jump_kfs, paper))
    paper_delay = None if paper_decl is None else round(paper_decl[0].end_time_s - jump_t, 2)
    lines.append("\n### SITL 50 m GPS jump\n")
    lines.append(
        f"Declared {jump_delay} s after the jump by {'/'.join(decl[1].measures) if decl else '-'} "
        f"(the paper's method on the same keyframes: {paper_delay} s)."
    )
    lines.append("\n### Targets\n")
    k = ours.window
    checks = [(f"{n} >= {t} %", (fig[f"{n}_detected_pct"] or 0) >= t) for n, t in TARGETS.items()]
    checks.append(("drift_1 (1 deg) declared", fig["drift_1_delay_kf"] is not None))
    for n in ("drift_2", "drift_3", "drift_5", "redirection"):
        d = fig[f"{n}_delay_kf"]
        checks.append(
            (
                f"{n} declared within (k-1)/2 + 2 = {(k - 1) // 2 + 2} kf",
                d is not None and d <= (k - 1) // 2 + 2,
            )
        )
    checks.append(("zero false declarations on clean flights", false_total == 0))
    checks.append(("SITL jump declared within 3 s", jump_delay is not None and 0 <= jump_delay <= 3.0))
    lines += [f"- [{'x' if ok else ' '}] {what}" for what, ok in checks]
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(HEADER + text + "\n")
    fig.update(
        velocity_1_1_detected_pct=fig["velocity_1_1_detected_pct"],
        redirect_3_detected_pct=fig["drift_3_detected_pct"],
        incremental_detected_pct=fig["incremental_detected_pct"],
        false_declarations_clean=false_total,
        sitl_jump_delay_s=jump_delay,
        sitl_jump_delay_paper_method_s=paper_delay,
        targets_met=sum(ok for _, ok in checks),
        targets=len(checks),
        seconds=round(time.time() - t0, 1),
    )
    print(json.dumps(fig))


HEADER = """# Beyond the paper, on the simulator's scenarios

Made by `python benchmarks/beyond.py --markdown docs/beyond_tables.md` (about 8 minutes on two cores).
"ours" is the shipped default configuration (paper measures plus course and speed, references learned in
flight, GPS latency estimated); "paper method here" judges the same keyframes with `configs/paper.yaml`.
A fake position counts as detected when the window centred on it votes for a declaration. "declared
after" counts from the onset to the moment the declaration is known (the window's last keyframe).
drift_N is a sustained redirection of N degrees from 66 s on; redirection is 20 degrees.
"""


if __name__ == "__main__":
    main()
