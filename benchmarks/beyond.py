"""Beyond the paper: course and speed against the compass and the altitude, on the simulator's scenarios
at k = 9, beside the paper's method on the same keyframes; surveys at 120 m whose legs are shorter than
a window, over several seeds (ground textures and noise); then the clean flights (simulated and
recorded) for false declarations and the largest value of each CUSUM as a share of its threshold, and
the SITL 50 m GPS jump.

Each scenario is simulated (640x480, 100 m, 10 m/s) and replayed once through the daemon's pipeline with
the shipped defaults (course and speed references learned in flight, GPS latency estimated); the same
keyframes are judged again with configs/paper.yaml for the paper's columns. A fake position is detected
when the window centred on it votes for a declaration (flagged by a declaring measure).

Run: python benchmarks/beyond.py [--markdown docs/beyond_tables.md] [--jobs 2]
         [--only ROW,ROW] [--seeds 1,11] [--cache DIR] [--set KEY=VALUE ...] [--config KEY=VALUE ...]
--only runs the named rows (scenarios, surveys, turning flights, clean flights, "logs", "jump"); --cache
keeps each flight's keyframes (they do not depend on the detector's thresholds: a keyframe carries the
time offset's bound, not whether turns are judged) to re-judge them quickly.
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any, TypeVar, cast

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.decision import Declarer
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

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
# surveys at 120 m, legs 150-250 m (every k = 9 window holds a turn), over these seeds
SURVEYS = {
    "survey_redirection_3": ("survey_redirection", {"spoof.rotation_deg": 3.0}),
    "survey_redirection_5": ("survey_redirection", {}),
    "survey_velocity_1_1": ("survey_velocity", {}),
}
SURVEY_SEEDS = (1, 11, 21)
SURVEY_DEADLINE_S = 15.0
# turning flights whose GPS turns 1.1 (0.9) times as much as the drone, the time offset known (the
# camera clock estimated from the video, the GPS latency configured): the turn check's rows
TURNS: dict[str, tuple[str, dict[str, float]]] = {
    "orbit_turns": ("orbit_turns", {}),
    "corridor_turns": ("corridor_turns", {}),
    "corridor_turns_shrunk": ("corridor_turns_shrunk", {}),
}
TURN_SEEDS = (1, 11)
TURN_DEADLINE_S = 25.0
CLEAN_SIM = [
    "clean",
    "survey",
    "strapdown",
    "water",
    "survey_mapping",
    "orbit",
    "corridor",
    "orbit_clock",  # the turn check on: a camera clock 0.7 s off, estimated; the latency configured
    "corridor_timed",
]
CLEAN_SEEDS = (1, 11)
CUSUM_SHARE_GOAL = 0.6  # the largest clean value of each CUSUM, as a share of its threshold
CLEAN_LOGS = {
    "sitl/copter_square_clean.tlog": {},
    "uavlogviewer_vtol.tlog": {},
    "dronekit_flight_replay_flight.tlog": {"camera.fps": 5.0},
}
JUMP_LOG = "sitl/copter_square_gps_jump50m_east.tlog"
T = TypeVar("T")
TARGETS = {
    "velocity_1_1": 90,
    "velocity_1_2": 95,
    "velocity_1_3": 95,
    "drift_3": 90,
    "incremental": 95,
}


def sim_job(
    args: tuple[str, int | None, str], scenario_overrides: dict[str, Any] | None = None
) -> tuple[str, list[Keyframe], float | None]:
    """Simulate a row (a shipped scenario, or one of SURVEYS) and replay it through the pipeline;
    `scenario_overrides` (`--set`) change every row's scenario."""
    row, seed, tmp = args
    name, overrides = {**SURVEYS, **TURNS}.get(row, (row, {}))
    overrides = {**overrides, **(scenario_overrides or {})}
    if seed is not None:
        overrides = {**overrides, "seed": seed, "ground.seed": seed}
    out = Path(tmp) / f"{row}-{seed}"
    flight = simulate(load_scenario(name, overrides), out)
    r = replay(
        flight.tlog,
        load_config(flight.out_dir / "replay.yaml"),
        out.with_name(out.name + "-replay"),
        video=flight.video,
        show_progress=False,
        plots=False,
    )
    return f"{row}:{seed}", r.keyframes, flight.onset_unix_s


def cached(cache: Path | None, job: Callable[[Any], T], args: tuple[Any, ...]) -> T:
    """`job(args)`, or its result saved under `cache` by an earlier run."""
    if cache is None:
        return job(args)
    path = cache / (f"{args[0]}-{args[1]}".replace("/", "_") + ".pkl")
    if path.exists():
        return cast(T, pickle.loads(path.read_bytes()))
    result = job(args)
    path.write_bytes(pickle.dumps(result))
    return result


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


def cusum_peaks(kfs: list[Keyframe], p: DetectorParams) -> dict[str, float]:
    """The largest value of each CUSUM over a flight, as a share of its threshold."""
    outs = detect_flight(kfs, p)
    return {
        m: max((o.window.measures.get(m, 0.0) for o in outs if o.window), default=0.0) / p.thresholds[m]
        for m in ("course_cusum", "speed_cusum", "turn_cusum")
        if m in p.thresholds
    }


def judge(kfs: list[Keyframe], onset: float | None, p: DetectorParams) -> dict:
    outs = detect_flight(kfs, p)
    voter = Declarer(p)
    fake = [o.window for o in outs if o.window and onset is not None and o.window.center_time_s >= onset]
    detected = sum(voter.vote(w) for w in fake)
    decl = [o for o in outs if o.change and o.change.kind == "spoofing_declared"]
    first = decl[0] if decl else None
    end = first.window.end_time_s if first is not None and first.window is not None else None
    delay_s: float | None = None
    delay_kf: int | None = None
    if end is not None and onset is not None and end >= onset:
        delay_s = end - onset
        delay_kf = sum(1 for k in kfs if onset <= k.time_s <= end)
    return {
        "fake": len(fake),
        "detected": detected,
        "pct": round(100 * detected / len(fake), 1) if fake else None,
        "declarations": len(decl),
        "early": sum(1 for o in decl if onset is not None and o.window and o.window.end_time_s < onset),
        "delay_s": delay_s,
        "delay_kf": delay_kf,
        "by": "/".join(first.change.measures) if first and first.change else "",
        "onset_error_s": None
        if first is None or first.change is None or first.change.onset_time_s is None or onset is None
        else first.change.onset_time_s - onset,
        # the declaration's onset, from the true one: a CUSUM's change point, or the first voting window
        "onset": "-"
        if first is None or first.change is None or first.change.onset_time_s is None or onset is None
        else f"{first.change.onset_time_s - onset:+.1f} s ({first.change.onset_source})",
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", help="comma-separated rows to run (scenarios, clean flights, logs, jump)")
    ap.add_argument("--seeds", help="comma-separated seeds for the surveys and clean simulated flights")
    ap.add_argument("--cache", type=Path, help="keep each flight's keyframes here, and reuse them")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario key for every simulated row (YAML value), e.g. gps.latency_configured=false "
        "camera.width=320; keyframes cached with other settings are not valid: use another --cache",
    )
    ap.add_argument(
        "--config",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a config key for the shipped defaults' judging (YAML value), e.g. "
        "detector.turn.max_timing_share=0; the keyframes (and --cache) do not depend on it",
    )
    args = ap.parse_args()
    config_overrides = {k: yaml.safe_load(v) for k, _, v in (x.partition("=") for x in args.config)}
    scenario_overrides = {k: yaml.safe_load(v) for k, _, v in (x.partition("=") for x in args.set)}
    t0 = time.time()
    only = set(args.only.split(",")) if args.only else None

    def want(row: str) -> bool:
        return only is None or row in only

    seeds = tuple(int(x) for x in args.seeds.split(",")) if args.seeds else None
    survey_seeds, clean_seeds, turn_seeds = seeds or SURVEY_SEEDS, seeds or CLEAN_SEEDS, seeds or TURN_SEEDS
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
    ours = detector_params(load_config(None, config_overrides), "defaults")
    paper = detector_params(load_config(ROOT / "configs/paper.yaml"), "configs/paper.yaml")
    families = {f: [n for n in names if want(n)] for f, names in FAMILIES.items()}
    surveys = [r for r in SURVEYS if want(r)]
    turns = [r for r in TURNS if want(r)]
    clean_sim = [n for n in CLEAN_SIM if want(n)]
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(args.jobs) as pool:
        sim_args: list[tuple[str, int | None, str]] = [
            (n, None, tmp) for names in families.values() for n in names
        ]
        sim_args += [(r, s, tmp) for r in surveys for s in survey_seeds]
        sim_args += [(r, s, tmp) for r in turns for s in turn_seeds]
        sim_args += [(n, s, tmp) for n in clean_sim for s in clean_seeds]
        sims = {
            key: (kfs, onset)
            for key, kfs, onset in pool.map(
                partial(cached, args.cache, partial(sim_job, scenario_overrides=scenario_overrides)),
                sim_args,
            )
        }
        log_args = [(n, o, tmp) for n, o in CLEAN_LOGS.items()] if want("logs") else []
        logs = {name: kfs for name, kfs, _ in pool.map(partial(cached, args.cache, log_job), log_args)}
        jump_kfs = cached(args.cache, log_job, (JUMP_LOG, {}, tmp))[1] if want("jump") else None
    lines: list[str] = []
    fig: dict[str, float | int | None] = {}
    onset_errors: list[float] = []  # |declared onset - true onset| of every attacked flight declared
    checks: list[tuple[str, bool]] = []
    k = ours.window
    for family, names in families.items():
        if not names:
            continue
        lines.append(f"\n### {family} (k = {k})\n")
        lines.append(
            "| scenario | fake | ours: detected | declared after | by | paper method here | paper reported |"
        )
        lines.append("|---|---|---|---|---|---|---|")
        for n in names:
            kfs, onset = sims[f"{n}:None"]
            a, b = judge(kfs, onset, ours), judge(kfs, onset, paper)
            _onset_error(a, onset_errors)
            lines.append(
                f"| {n} | {a['fake']} | {a['detected']} ({a['pct']:.0f} %) | {_after(a)} | {a['by']} "
                f"| {b['detected']} ({b['pct']:.0f} %) | {PAPER_PCT.get(n, '-')} |"
            )
            fig[f"{n}_detected_pct"] = a["pct"]
            fig[f"{n}_paper_method_pct"] = b["pct"]
            fig[f"{n}_delay_kf"] = a["delay_kf"]
            fig[f"{n}_early_declarations"] = a["early"]
            if n in TARGETS:
                checks.append((f"{n} >= {TARGETS[n]} %", (a["pct"] or 0) >= TARGETS[n]))
            if n == "drift_1":
                checks.append(("drift_1 (1 deg) declared", a["delay_kf"] is not None))
            if n in ("drift_2", "drift_3", "drift_5", "redirection"):
                d = a["delay_kf"]
                checks.append(
                    (
                        f"{n} declared within (k-1)/2 + 2 = {(k - 1) // 2 + 2} kf",
                        d is not None and d <= (k - 1) // 2 + 2,
                    )
                )
    if surveys:
        lines.append(f"\n### Surveys at 120 m, legs 150-250 m (k = {k}: every window holds a turn)\n")
        lines.append(
            "| scenario | seed | fake | ours: detected | declared after | by | onset reported "
            "| paper method here |"
        )
        lines.append("|---|---|---|---|---|---|---|---|")
        for r in surveys:
            for seed in survey_seeds:
                kfs, onset = sims[f"{r}:{seed}"]
                a, b = judge(kfs, onset, ours), judge(kfs, onset, paper)
                _onset_error(a, onset_errors)
                lines.append(
                    f"| {r} | {seed} | {a['fake']} | {a['detected']} ({a['pct']:.0f} %) | {_after(a)} "
                    f"| {a['by']} | {a['onset']} | {b['detected']} ({b['pct']:.0f} %) |"
                )
                fig[f"{r}_seed{seed}_detected_pct"] = a["pct"]
                fig[f"{r}_seed{seed}_delay_s"] = None if a["delay_s"] is None else round(a["delay_s"], 1)
                checks.append(
                    (
                        f"{r} (seed {seed}) declared within {SURVEY_DEADLINE_S:.0f} s",
                        a["delay_s"] is not None and a["delay_s"] <= SURVEY_DEADLINE_S and a["early"] == 0,
                    )
                )
    if turns:
        lines.append(f"\n### Turning flights, the time offset known (k = {k}): the GPS turns x1.1 or x0.9\n")
        lines.append(
            "| scenario | seed | fake | ours: detected | declared after | by | onset reported "
            "| turn judged | turn check alone: declared after | paper method here |"
        )
        lines.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in turns:
            for seed in turn_seeds:
                kfs, onset = sims[f"{r}:{seed}"]
                a, b = judge(kfs, onset, ours), judge(kfs, onset, paper)
                _onset_error(a, onset_errors)
                outs = detect_flight(kfs, ours)
                ws = [o.window for o in outs if o.window and o.window.judged]
                turned = f"{sum('turn' in w.measures for w in ws)} of {len(ws)}"
                t = judge(kfs, onset, _turn_only(ours))
                lines.append(
                    f"| {r} | {seed} | {a['fake']} | {a['detected']} ({a['pct']:.0f} %) | {_after(a)} "
                    f"| {a['by']} | {a['onset']} | {turned} | {_after(t)} "
                    f"| {b['detected']} ({b['pct']:.0f} %) |"
                )
                fig[f"{r}_seed{seed}_delay_s"] = None if a["delay_s"] is None else round(a["delay_s"], 1)
                fig[f"{r}_seed{seed}_turn_only_delay_s"] = (
                    None if t["delay_s"] is None else round(t["delay_s"], 1)
                )
                checks.append(
                    (
                        f"{r} (seed {seed}) declared within {TURN_DEADLINE_S:.0f} s",
                        a["delay_s"] is not None and a["delay_s"] <= TURN_DEADLINE_S and a["early"] == 0,
                    )
                )
    clean_sets = [(f"{n} (sim, seed {s})", sims[f"{n}:{s}"][0]) for n in clean_sim for s in clean_seeds]
    clean_sets += [(f"{n} (recorded)", logs[n]) for n in logs]
    false_total = 0
    peaks = {"course_cusum": 0.0, "speed_cusum": 0.0, "turn_cusum": 0.0}
    if clean_sets:
        lines.append("\n### Clean flights: false declarations and CUSUM margins (shipped defaults)\n")
        lines.append(
            "| flight | windows judged | course judged | speed judged | turn judged | declarations "
            "| course_cusum peak / threshold | speed_cusum peak / threshold | turn_cusum peak / threshold |"
        )
        lines.append("|---|---|---|---|---|---|---|---|---|")
    for label, kfs in clean_sets:
        outs = detect_flight(kfs, ours)
        ws = [o.window for o in outs if o.window]
        n_decl = sum(1 for o in outs if o.change and o.change.kind == "spoofing_declared")
        false_total += n_decl
        peak = cusum_peaks(kfs, ours)
        for m, v in peak.items():
            peaks[m] = max(peaks[m], v)
        judged = [sum(m in w.measures for w in ws) for m in ("course", "speed", "turn")]
        lines.append(
            f"| {label} | {sum(w.judged for w in ws)} | {' | '.join(map(str, judged))} | {n_decl} "
            f"| {100 * peak.get('course_cusum', 0):.0f} % | {100 * peak.get('speed_cusum', 0):.0f} % "
            f"| {100 * peak.get('turn_cusum', 0):.0f} % |"
        )
    if clean_sets:
        checks.append(("zero false declarations on clean flights", false_total == 0))
        for m, v in peaks.items():
            checks.append(
                (f"largest clean {m} < {100 * CUSUM_SHARE_GOAL:.0f} % of its threshold", v < CUSUM_SHARE_GOAL)
            )
            fig[f"clean_{m}_peak_share"] = round(v, 3)
        fig["false_declarations_clean"] = false_total
    if jump_kfs is not None:
        events = json.loads((SHARED / (JUMP_LOG + ".events.json")).read_text())["events"]
        jump_t = next(e["t_wall"] for e in events if e["event"] == "glitch_ramp_start")
        decl = next(
            (o for o in detect_flight(jump_kfs, ours) if o.change and o.change.kind == "spoofing_declared"),
            None,
        )
        jump_delay = (
            None if decl is None or decl.window is None else round(decl.window.end_time_s - jump_t, 2)
        )
        jump_onset = (
            None
            if decl is None or decl.change is None or decl.change.onset_time_s is None
            else round(decl.change.onset_time_s - jump_t, 2)
        )
        paper_decl = next(
            (o for o in detect_flight(jump_kfs, paper) if o.change and o.change.kind == "spoofing_declared"),
            None,
        )
        paper_delay = (
            None
            if paper_decl is None or paper_decl.window is None
            else round(paper_decl.window.end_time_s - jump_t, 2)
        )
        lines.append("\n### SITL 50 m GPS jump\n")
        by = "/".join(decl.change.measures) if decl and decl.change else "-"
        lines.append(
            f"Declared {jump_delay} s after the jump by {by}, onset {_signed(jump_onset)} s from the jump "
            f"(the paper's method on the same keyframes: declared after {paper_delay} s)."
        )
        checks.append(("SITL jump declared within 3 s", jump_delay is not None and 0 <= jump_delay <= 3.0))
        fig.update(
            sitl_jump_delay_s=jump_delay,
            sitl_jump_delay_paper_method_s=paper_delay,
            sitl_jump_onset_s=jump_onset,
        )
        if jump_onset is not None:
            onset_errors.append(abs(jump_onset))
    if onset_errors:
        fig["onset_error_s_p50"] = round(statistics.median(onset_errors), 2)
        fig["onset_error_s_max"] = round(max(onset_errors), 2)
    lines.append("\n### Targets\n")
    lines += [f"- [{'x' if ok else ' '}] {what}" for what, ok in checks]
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        minutes = f"about {round((time.time() - t0) / 60)} minutes"
        Path(args.markdown).write_text(HEADER.format(minutes=minutes) + text + "\n")
    fig.update(
        targets_met=sum(ok for _, ok in checks), targets=len(checks), seconds=round(time.time() - t0, 1)
    )
    print(json.dumps(fig))


def _signed(x: float | None) -> str:
    return "-" if x is None else f"{x:+.2f}"


def _onset_error(a: dict, errors: list[float]) -> None:
    """Adds a declared attack's |onset error| (a declaration before the attack has none to judge)."""
    if a["onset_error_s"] is not None and a["early"] == 0:
        errors.append(abs(a["onset_error_s"]))


def _turn_only(p: DetectorParams) -> DetectorParams:
    """The shipped defaults declaring on the turn check alone: what it catches by itself."""
    return dataclasses.replace(p, declare_measures=("turn",), declare_immediate=("turn_cusum",))


def _after(a: dict) -> str:
    return "not declared" if a["delay_s"] is None else f"{a['delay_s']:.1f} s / {a['delay_kf']} kf"


HEADER = """# Beyond the paper, on the simulator's scenarios

Made by `python benchmarks/beyond.py --markdown docs/beyond_tables.md` ({minutes} on two shared cores).
"ours" is the shipped default configuration (paper measures plus course, speed and turn, references
learned in flight, GPS latency estimated unless a scenario configures it); "paper method here" judges the
same keyframes with `configs/paper.yaml`. A fake position counts as detected when the window centred on
it votes for a declaration. "declared after" counts from the onset to the moment the declaration is known
(the window's last keyframe); "onset reported" is the declaration's onset less the true one. drift_N is a
sustained redirection of N degrees from 66 s on; redirection is 20 degrees. The surveys are
`survey_redirection` (3 and 5 degrees) and `survey_velocity` (x1.1) from 150 s on, at 120 m with legs of
150-250 m, over three seeds (ground texture and noise). The turning flights are `orbit_turns` (an orbit
of 100 m radius at 120 m, the GPS turning 1.1 times as much from 50 s on), `corridor_turns` and
`corridor_turns_shrunk` (bends of 10-40 deg every 60 m, 1.1 and 0.9 times as much from 40 s on), with the
camera clock estimated from the video and the GPS latency configured, so that turns are judged; "turn
judged" counts their judged windows that the turn check judged. The clean flights' CUSUM columns are each
CUSUM's largest value over the flight as a share of its threshold.
"""


if __name__ == "__main__":
    main()
