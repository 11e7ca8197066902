"""The detector's operating characteristic: false declarations per clean flight hour, and the miss rate
and delay of every attack family against the attack's size, under the shipped defaults and
configs/paper.yaml, over a seeded grid of conditions (vospoof_companion/bench/campaign.py).

Clean hours are mostly point flights (the true motion as keyframes, no images: the core's statistics);
`--video-share` of them (and of the attacked flights) are rendered and replayed through the pipeline
(VO, the clock alignment, the latency estimate). Flights run on the audit's runners: its local pool
(`--workers`, 0 for this process) or a Dask cluster (`--scheduler tcp://host:8786`, every worker seeing
`--out` at the same path). Each flight's result is appended to OUT/results.jsonl as it comes in; a
second run into the same --out flies only the flights not there yet (so `--hours 100` after a run of
`--hours 50` adds 50 hours). Then it prints, and writes to --doc with PNG plots beside it, the figures.

The default size (6 clean hours, 6 flights per family and size: 222 flights) took 7 min 42 s on two
quiet cores; `--hours 45`, 408 flights and 64 clean hours, 32 min (docs/operating_curve.md).

Run: python benchmarks/campaign.py [--hours 6] [--attacks 6] [--video-share 0.2] [--seed 1]
         [--out out/campaign] [--workers 2 | --scheduler ADDRESS] [--doc docs/operating_curve.md]
Last line: one JSON object with the headline figures. `--flights ID ...` flies only the named flights of
the plan, here, one at a time, and prints their declarations (`--why ID ...`: a clean point flight with
each part of its error left out).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from vospoof_companion.audit.runners import run_dask, run_local
from vospoof_companion.bench.campaign import (
    CUSUMS,
    FAMILIES,
    GOALS,
    OBSERVE_S,
    VIDEO_CAMERA,
    CampaignFlight,
    FlightResult,
    Plan,
    why,
)

ROOT = Path(__file__).resolve().parents[1]
RESULTS = "results.jsonl"
CONFIGS = (("defaults", None), ("paper", str(ROOT / "configs" / "paper.yaml")))
ONSET_GOAL_S = 2.0


def poisson_upper(events: int, exposure: float, confidence: float = 0.95) -> float:
    """The one-sided upper bound on a Poisson rate: the rate at which `events` or fewer would be seen
    with probability 1 - confidence (3.0 / exposure at zero events)."""
    if exposure <= 0:
        return math.inf

    def cdf(lam: float) -> float:  # P(X <= events), its terms summed in logs (exp(-930) is 0.0)
        logs = [k * math.log(lam) - lam - math.lgamma(k + 1) for k in range(events + 1)] if lam > 0 else [0.0]
        top = max(logs)
        return math.exp(top) * sum(math.exp(x - top) for x in logs)

    lo, hi = 0.0, 10.0 + 10.0 * events
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if cdf(mid) > 1 - confidence else (lo, mid)
    return hi / exposure


def load_results(path: Path) -> dict[str, FlightResult]:
    """The flights already flown (a torn last line, from a run stopped mid-write, is flown again);
    a flight whose worker was lost is flown again too."""
    done: dict[str, FlightResult] = {}
    if not path.is_file():
        return done
    for line in path.read_text().splitlines():
        try:
            r = FlightResult.from_json(json.loads(line))
        except (ValueError, KeyError, TypeError):
            continue
        if not r.error.startswith("worker lost"):
            done[r.flight_id] = r
    return done


def fly(flights: Sequence[CampaignFlight], workers: int, scheduler: str | None) -> Iterator[FlightResult]:
    """The audit's runners: a Dask cluster, its local pool, or (workers 0) this process."""
    if scheduler:
        yield from run_dask(flights, scheduler)
    elif workers > 0:
        yield from run_local(flights, workers)
    else:
        for f in flights:
            yield f.run()


def flight_order(flights: Sequence[CampaignFlight]) -> list[CampaignFlight]:
    """The point flights first (minutes for all of them), then the rendered ones, the clean and the
    attacked interleaved: a run stopped early holds every point flight and an even share of both
    kinds of rendered one."""
    video = [[f for f in flights if f.video and (f.attack is None) == clean] for clean in (True, False)]

    def key(f: CampaignFlight) -> tuple[bool, float, str]:
        if not f.video:
            return False, 0.0, f.flight_id
        group = video[0] if f.attack is None else video[1]
        return True, group.index(f) / len(group), f.flight_id

    return sorted(flights, key=key)


def run_campaign(
    plan: Plan, out: Path, workers: int = 2, scheduler: str | None = None, say: Any = print
) -> tuple[list[FlightResult], int]:
    """Fly the plan's flights not yet in OUT/results.jsonl, appending each; all of the plan's results,
    and how many were flown now."""
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS
    done = load_results(path)
    flights = plan.flights(str(out / "work"), CONFIGS)
    todo = [f for f in flights if f.flight_id not in done]
    todo = flight_order(todo)
    say(f"{len(flights)} flights in the plan, {len(flights) - len(todo)} already flown, {len(todo)} to fly")
    t0 = time.time()
    if path.is_file() and path.read_bytes()[-1:] not in (b"", b"\n"):
        with path.open("a") as fh:  # a torn last line (a run stopped mid-write) ends here, alone
            fh.write("\n")
    with path.open("a") as fh:
        for n, r in enumerate(fly(todo, workers, scheduler), 1):
            fh.write(json.dumps(r.to_json()) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            done[r.flight_id] = r
            if n % 25 == 0 or n == len(todo):
                say(f"  {n}/{len(todo)} flown, {time.time() - t0:.0f} s")
    return [done[f.flight_id] for f in flights if f.flight_id in done], len(todo)


def _pct(xs: Sequence[float], q: float) -> float | None:
    return round(float(np.percentile(xs, q)), 1) if xs else None


def _fmt(x: float | None, unit: str = "") -> str:
    return "-" if x is None else f"{x:g}{unit}"


def clean_figures(results: Sequence[FlightResult]) -> tuple[dict[str, Any], list[str]]:
    clean = [r for r in results if r.attack is None and not r.error]
    hours = sum(r.clean_s for r in clean) / 3600.0
    video_h = sum(r.clean_s for r in clean if r.video) / 3600.0
    fig: dict[str, Any] = {"clean_hours": round(hours, 2), "clean_video_hours": round(video_h, 2)}
    lines = [
        "## Clean flights",
        "",
        f"{len(clean)} clean flights, {hours:.2f} h ({video_h:.2f} h of them rendered and replayed, "
        f"{hours - video_h:.2f} h point flights).",
        "",
        "| config | false declarations | per hour | 95 % upper bound per hour | flights that declared |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, _ in CONFIGS:
        n = sum(r.judgements[name].declarations for r in clean)
        fired = sum(1 for r in clean if r.judgements[name].declarations)
        ub = poisson_upper(n, hours)
        lines.append(f"| {name} | {n} | {n / hours if hours else 0:.3f} | {ub:.3f} | {fired} |")
        fig[f"false_declarations_{name}"] = n
        fig[f"false_per_hour_upper95_{name}"] = round(ub, 4)
    # the clean part of the attacked flights (before the onset): flown clean too, judged the same way
    before = [r for r in results if r.attack is not None and not r.error]
    before_h = sum(r.clean_s for r in before) / 3600.0
    early = sum(r.judgements["defaults"].early for r in before)
    fig["pre_onset_hours"] = round(before_h, 2)
    fig["pre_onset_false_declarations_defaults"] = early
    lines += [
        "",
        f"The attacked flights' clean parts (take-off to the onset, 60-120 s each): {before_h:.2f} h, "
        f"{early} declarations before the onset under the shipped defaults "
        f"({sum(r.judgements['paper'].early for r in before)} under configs/paper.yaml).",
    ]
    declared = [r for r in clean + before if r.judgements["defaults"].early]
    if declared:
        lines += [
            "",
            "Flights that declared while clean under the shipped defaults (the first false declaration's "
            "time after take-off, and what declared):",
            "",
            "| flight | condition | false declarations | first at | by |",
            "|---|---|---:|---:|---|",
        ]
        for r in declared:
            j = r.judgements["defaults"]
            lines.append(
                f"| {r.flight_id} | {r.condition.label()} | {j.early} | {_fmt(j.first_false_s, ' s')} "
                f"| {'/'.join(j.first_false_by)} |"
            )
        lines += ["", "By condition (clean flights and the attacked flights' clean parts):", ""]
        lines += _by_condition(clean + before)
    lines += [
        "",
        "Each CUSUM's largest value over a clean flight, as a share of its threshold (shipped defaults):",
        "",
        "| CUSUM | median | p90 | p99 | largest | flights over 60 % |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for m in CUSUMS:
        xs = [100 * r.judgements["defaults"].cusum_peak.get(m, 0.0) for r in clean]
        over = sum(x > 60 for x in xs)
        lines.append(
            f"| {m} | {_fmt(_pct(xs, 50), ' %')} | {_fmt(_pct(xs, 90), ' %')} | {_fmt(_pct(xs, 99), ' %')} "
            f"| {_fmt(round(max(xs), 1) if xs else None, ' %')} | {over} |"
        )
        fig[f"clean_{m}_peak_share_max"] = round(max(xs) / 100, 3) if xs else None
    return fig, lines


def _by_condition(flown: Sequence[FlightResult]) -> list[str]:
    """False declarations per clean hour over the grid's dimensions: shape, height, speed, timing."""
    dims = {
        "shape": lambda c: c.shape,
        "height": lambda c: f"{25 * int(c.agl_m // 25)}-{25 * int(c.agl_m // 25) + 25} m",
        "speed": lambda c: f"{3 * int(c.speed_mps // 3)}-{3 * int(c.speed_mps // 3) + 3} m/s",
        "latency": lambda c: "configured" if c.latency_configured else "not configured",
    }
    out = ["| dimension | value: false declarations per hour (hours) |", "|---|---|"]
    for dim, key in dims.items():
        hours: dict[str, float] = defaultdict(float)
        false: dict[str, int] = defaultdict(int)
        for r in flown:
            hours[key(r.condition)] += r.clean_s / 3600.0
            false[key(r.condition)] += r.judgements["defaults"].early
        cells = ", ".join(
            f"{v}: {false[v] / hours[v]:.2f} ({hours[v]:.1f} h)"
            for v in sorted(hours, key=_numeric)
            if hours[v]
        )
        out.append(f"| {dim} | {cells} |")
    return out


def _numeric(v: str) -> tuple[float, str]:
    """Ranges by their start ("25-50 m" before "100-125 m"), names by name."""
    head = v.split("-", 1)[0]
    return (float(head), v) if head.replace(".", "", 1).isdigit() else (0.0, v)


def attack_rows(results: Sequence[FlightResult], family: str, config: str) -> list[dict[str, Any]]:
    """Per size: flights, missed, and the delays of those declared. A flight that declared falsely
    before the onset is left out of the miss rate and the delays (the declaration may still hold when
    the attack starts, and then there is no new one to time): "early" counts them."""
    by_size: dict[float, list[FlightResult]] = defaultdict(list)
    for r in results:
        if r.attack is not None and r.attack.family == family and not r.error and not _goal(r):
            by_size[r.attack.size].append(r)
    rows = []
    for size in FAMILIES[family][0]:
        flown = by_size.get(size, [])
        rs = [r for r in flown if not r.judgements[config].early]
        delays = [j.delay_s for r in rs if (j := r.judgements[config]).delay_s is not None]
        rows.append(
            {
                "size": size,
                "flights": len(flown),
                "video": sum(r.video for r in flown),
                "miss": round(1 - len(delays) / len(rs), 3) if rs else None,
                "median": _pct(delays, 50),
                "p90": _pct(delays, 90),
                "early": len(flown) - len(rs),
            }
        )
    return rows


def attack_figures(results: Sequence[FlightResult]) -> tuple[dict[str, Any], list[str]]:
    fig: dict[str, Any] = {}
    lines = [
        "## Attacks",
        "",
        f"Each attacked flight is clean until its onset (60-120 s after take-off), then attacked for "
        f"{OBSERVE_S:.0f} s; not declared by then is a miss. The delay is from the onset to the moment "
        "the declaration is known (its window's last keyframe); median and p90 over the flights declared. "
        '"early" counts the flights that declared before the onset (falsely, on their clean part); '
        "they are left out of the miss rate and the delays.",
    ]
    for family, (_, unit, shapes) in FAMILIES.items():
        ours, paper = attack_rows(results, family, "defaults"), attack_rows(results, family, "paper")
        lines += [
            "",
            f"### {family} ({unit}; on {', '.join(shapes)})",
            "",
            "| size | flights (video) | defaults: missed | median | p90 | early "
            "| paper: missed | median | p90 | early |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for a, b in zip(ours, paper, strict=True):
            lines.append(
                f"| {a['size']:g} | {a['flights']} ({a['video']}) | {_fmt(_pctx(a['miss']), ' %')} "
                f"| {_fmt(a['median'], ' s')} | {_fmt(a['p90'], ' s')} | {a['early']} "
                f"| {_fmt(_pctx(b['miss']), ' %')} | {_fmt(b['median'], ' s')} | {_fmt(b['p90'], ' s')} "
                f"| {b['early']} |"
            )
            fig[f"{family}_{a['size']:g}_miss"] = a["miss"]
            fig[f"{family}_{a['size']:g}_median_s"] = a["median"]
    return fig, lines


def _goal(r: FlightResult) -> bool:
    """A flight of the goals' own (not drawn over the grid's shapes, heights and speeds)."""
    return r.flight_id.startswith("goal-")


def _pctx(share: float | None) -> float | None:
    return None if share is None else round(100 * share, 1)


def goal_lines(results: Sequence[FlightResult]) -> tuple[dict[str, Any], list[str]]:
    fig: dict[str, Any] = {}
    lines = [
        "## Goals",
        "",
        "| goal | flights | declared | median delay | p90 delay | met |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for what, (family, size, shape, *_, limit) in GOALS.items():
        rs = [
            r for r in results if r.flight_id.startswith(f"goal-{family}-{size:g}-{shape}-") and not r.error
        ]
        d = [j.delay_s for r in rs if (j := r.judgements["defaults"]).delay_s is not None]
        med = _pct(d, 50)
        met = bool(rs) and len(d) == len(rs) and med is not None and med <= limit
        lines.append(
            f"| {what}: declared <= {limit:g} s | {len(rs)} | {len(d)} | {_fmt(med, ' s')} "
            f"| {_fmt(_pct(d, 90), ' s')} | {'yes' if met else 'no'} |"
        )
        fig[f"goal {what}"] = med
    # the true onset as configured, and the first moment the spoofed GPS departs from the truth (a
    # turning spoof's on a corridor: the next bend; a redirection's while hovering: the next move)
    for key, what in (
        ("onset_error_s", "the configured onset"),
        ("departure_error_s", "the GPS's first departure"),
    ):
        errs = [
            abs(e)
            for r in results
            if r.attack and not r.error and (e := getattr(r.judgements["defaults"], key)) is not None
        ]
        within = sum(e <= ONSET_GOAL_S for e in errs)
        onset_met = "yes" if errs and within == len(errs) else "no"
        lines.append(
            f"| reported onset within {ONSET_GOAL_S:g} s of {what} | {len(errs)} | {within} within "
            f"| {_fmt(_pct(errs, 50), ' s')} | {_fmt(_pct(errs, 90), ' s')} | {onset_met} |"
        )
        fig[f"{key.removesuffix('_s')}_p90_s"] = _pct(errs, 90)
    return fig, lines


def plots(results: Sequence[FlightResult], folder: Path) -> list[Path]:
    """clean_cusums.png (each CUSUM's largest clean value / threshold, distribution) and one
    <family>.png per attack family (miss rate, median and p90 delay against size, both configs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    clean = [r for r in results if r.attack is None and not r.error]
    f, ax = plt.subplots(figsize=(6, 3.5))
    floor = 1e-3  # a CUSUM that stayed at 0 is drawn here (a log axis)
    for m in CUSUMS:
        xs = np.sort([max(floor, r.judgements["defaults"].cusum_peak.get(m, 0.0)) for r in clean])
        if len(xs):
            ax.step(xs, 1 - np.arange(len(xs)) / len(xs), where="post", label=m)
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set(
        xlabel="largest value over the flight / threshold (0 drawn at 0.001)", ylabel="share of flights >= x"
    )
    ax.legend()
    ax.set_title(f"Clean flights ({sum(r.clean_s for r in clean) / 3600:.1f} h), shipped defaults")
    f.tight_layout()
    paths.append(folder / "clean_cusums.png")
    f.savefig(paths[-1], dpi=90)
    plt.close(f)
    for family, (_, unit, _) in FAMILIES.items():
        if not any(r.attack is not None and r.attack.family == family for r in results):
            continue
        f, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.5))
        for config, style in (("defaults", "-o"), ("paper", "--s")):
            rows = attack_rows(results, family, config)
            x = [r["size"] for r in rows]
            a1.plot(
                x, [100 * r["miss"] if r["miss"] is not None else np.nan for r in rows], style, label=config
            )
            a2.plot(
                x,
                [r["median"] if r["median"] is not None else np.nan for r in rows],
                style,
                label=f"{config} median",
            )
            a2.plot(
                x,
                [r["p90"] if r["p90"] is not None else np.nan for r in rows],
                style,
                alpha=0.4,
                label=f"{config} p90",
            )
        a1.set(xlabel=f"size ({unit})", ylabel="missed (%)", ylim=(-3, 103), title=f"{family}: missed")
        a2.set(xlabel=f"size ({unit})", ylabel="delay (s)", title=f"{family}: delay when declared")
        for a in (a1, a2):
            if family in ("redirection", "drift", "jump"):
                a.set_xscale("log")
            a.set_xticks(FAMILIES[family][0], [f"{x:g}" for x in FAMILIES[family][0]])
            a.minorticks_off()
        a1.legend()
        a2.legend(fontsize=7)
        f.tight_layout()
        paths.append(folder / f"{family}.png")
        f.savefig(paths[-1], dpi=90)
        plt.close(f)
    return paths


def report(
    results: Sequence[FlightResult], plan: Plan, command: str, doc: Path | None
) -> tuple[str, dict[str, Any]]:
    errors = [r for r in results if r.error]
    cpu_h = sum(r.cpu_s for r in results) / 3600
    planned = len(plan.flights("", CONFIGS))
    fig: dict[str, Any] = {"flights": len(results), "planned": planned, "errors": len(errors)}
    head = [
        "# Operating characteristic",
        "",
        f"Made by `{command}` (seed {plan.seed}): {len(results)} of the plan's {planned} flights flown, "
        f"{cpu_h:.2f} CPU hours in all (the same command resumes the rest; `--report-only` writes this "
        "page from what `--out` holds). Figures: `benchmarks/campaign.py`; the flights: "
        "`vospoof_companion/bench/campaign.py`.",
        "",
    ]
    c_fig, c_lines = clean_figures(results)
    a_fig, a_lines = attack_figures(results)
    g_fig, g_lines = goal_lines(results)
    fig.update(c_fig)
    fig.update(g_fig)
    fig.update(a_fig)
    body = head + c_lines + [""] + g_lines + [""] + a_lines
    if errors:
        body += ["", "## Flights that could not be flown", ""] + [
            f"- {r.flight_id}: {r.error}" for r in errors
        ]
    text = "\n".join(body)
    if doc is not None:
        pngs = plots(results, doc.with_suffix(""))
        rel = [p.relative_to(doc.parent) for p in pngs]
        text += "\n\n## Plots\n\n" + "\n".join(f"![{p.stem}]({p})" for p in rel)
        how = HOW.format(
            w=VIDEO_CAMERA["camera.width"],
            h=VIDEO_CAMERA["camera.height"],
            fps=VIDEO_CAMERA["camera.fps"],
            observe=OBSERVE_S,
        )
        doc.write_text(text + "\n\n" + how + kept_notes(doc))
    return text, fig


NOTES = "<!-- written by hand: benchmarks/campaign.py keeps everything below this line -->"


def kept_notes(doc: Path) -> str:
    """The page's hand-written part (what the figures mean), kept when the figures are written again."""
    old = doc.read_text() if doc.is_file() else ""
    return "\n" + NOTES + old.split(NOTES, 1)[1] if NOTES in old else ""


HOW = """## How the flights are drawn

Every flight is a scenario of the simulator (`vospoof_companion/sim/scenario.py`), its conditions drawn
from a seeded grid (`vospoof_companion/bench/campaign.py`, `draw_condition`), flight i of each kind from
its own generator, so a larger campaign holds the smaller one's flights:

- altitude 20-120 m, speed 3-15 m/s, a random heading;
- routes: straight lines flown out and back (200-2000 m, a stop and a turn on the spot at each end),
  lawn-mower surveys (legs 80-250 m, 60 m apart, a stop and a turn at each corner), orbits (radius
  50-200 m, no more than 3 m/s^2 sideways, flown through), corridors (a bend of 10-40 deg every 40-80 m,
  flown through, out and back) and legs of 50-150 m with a stop at each waypoint; hovers of 0-10 s at
  the waypoints of surveys and stops;
- GPS latency 0.05-0.3 s, configured (as measured) on 30 % of the flights, otherwise estimated in flight
  (rendered) or left at the shipped 0.1 s (point flights: the rest is a timing error the detector is not
  told); camera clock offsets of 0-3 s either way (rendered flights; replay estimates them);
- rendered flights only: wind sway of 1-4 deg of a strapdown camera on 30 % of them, the ground's
  texture from a seed, a 60 m lake (no texture at all) across the route on 15 %, a downward rangefinder
  on half (the pipeline reads it).

Point flights (`vospoof_companion/sim/point_flight.py`, `keyframes_from_motion`) fly the true motion
as keyframes picked by footprint overlap, with the GPS error model and VO noise but no images: the long
clean hours. A clean point flight lasts 20 min, a clean rendered one 5 min; rendered flights are
{w}x{h} at {fps:g} frames a second (hours of 640x480 video would take days here), replayed by the
`replay` command's function under the shipped defaults and the flight's camera, and the keyframes that
replay made are judged again with `configs/paper.yaml` for its columns (its pipeline differs only in not
estimating the GPS latency). Attacked flights are clean for 60-120 s, then attacked for {observe:.0f} s:
redirection (the GPS track turned by the angle, either way), velocity (scaled), drift (moved at the
speed towards a random bearing), jump (moved by the distance at once, towards a random bearing) and the
turning spoofs (the GPS turns the ratio times as much as the drone, on orbits and corridors). The
goals are judged on flights of their own (`GOALS`: a 1.4 km line at 100 m, or a survey at 120 m with
legs of 150-250 m, both at 10 m/s; the rest of their conditions drawn from the grid), which the
families' tables leave out.

What the simulator does not have: terrain relief (its ground is flat: the point flights' and the
rendered flights' height above ground is the baro's), wind sway on point flights (their VO steps are
the true ones plus noise), camera clock offsets on point flights (their keyframes are on the
autopilot's clock), and the GPS latency's estimate on point flights (the estimate is the pipeline's,
which point flights skip: where their latency is not configured, their turns are judged pair by pair
with the timing bound by the estimator's search range, as the pipeline's where a flight cannot tell it).
"""


def explain(plan: Plan, ids: Sequence[str]) -> dict[str, Any]:
    """--why: which part of the simulated error makes each named clean point flight declare."""
    flights = {f.flight_id: f for f in plan.flights("", CONFIGS)}
    fig: dict[str, Any] = {}
    for fid in ids:
        f = flights.get(fid)
        if f is None or f.video:
            raise SystemExit(f"--why: {fid} is not a point flight of this plan (--hours, --attacks, --seed)")
        fig[fid] = why(f)
        print(f"{fid} ({f.condition.label()}): " + ", ".join(f"{k} {v}" for k, v in fig[fid].items()))
    print(json.dumps(fig))
    return fig


def fly_named(plan: Plan, ids: Sequence[str], out: Path) -> dict[str, Any]:
    """--flights: fly these flights of the plan here, one at a time (a rendered one is CPU-heavy), and
    print each one's declarations under each config; nothing is written to --out's results."""
    flights = {f.flight_id: f for f in plan.flights(str(out.resolve() / "work"), CONFIGS)}
    if unknown := [i for i in ids if i not in flights]:
        raise SystemExit(f"--flights: {', '.join(unknown)} not in this plan (--hours, --attacks, --seed)")
    fig: dict[str, Any] = {}
    for fid in ids:
        r = flights[fid].run()
        fig[fid] = {"error": r.error} if r.error else {"judged": r.judged, "windows": r.windows}
        print(f"{fid} ({r.condition.label()}): {r.error or f'{r.judged} of {r.windows} windows judged'}")
        for name, j in r.judgements.items():
            fig[fid][name] = {"early": j.early, "first_false_s": j.first_false_s, "delay_s": j.delay_s}
            print(
                f"  {name}: {j.early} false declarations"
                + (f" (first at {j.first_false_s} s, by {'/'.join(j.first_false_by)})" if j.early else "")
                + ("" if r.attack is None else f", declared {_fmt(j.delay_s, ' s')} after the onset")
                + (f" by {'/'.join(j.by)}" if j.by else "")
            )
    print(json.dumps(fig))
    return fig


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=6.0, help="clean flight hours (default 6)")
    ap.add_argument("--attacks", type=int, default=6, help="attacked flights per family and size (default 6)")
    ap.add_argument(
        "--video-share", type=float, default=0.2, help="share rendered and replayed (default 0.2)"
    )
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clean-minutes", type=float, default=20.0, help="a clean point flight's length")
    ap.add_argument("--families", default=",".join(FAMILIES), help="attack families to fly (default all)")
    ap.add_argument("--out", type=Path, default=Path("out/campaign"), help="results.jsonl, resumed from")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local pool; 0: this process")
    ap.add_argument("--scheduler", help="a Dask scheduler's address (tcp://host:8786) instead of the pool")
    ap.add_argument(
        "--why",
        nargs="+",
        metavar="FLIGHT",
        help="re-fly these point flights of the plan "
        "with each part of their error left out, and print their declarations (nothing else)",
    )
    ap.add_argument(
        "--flights",
        nargs="+",
        metavar="FLIGHT",
        help="fly these flights of the plan (clean or attacked, point or rendered) in this process, one "
        "at a time, and print their declarations (nothing else; --out's results are left alone)",
    )
    ap.add_argument("--report-only", action="store_true", help="fly nothing: report what --out holds")
    ap.add_argument("--doc", type=Path, help="write the figures and plots here (docs/operating_curve.md)")
    args = ap.parse_args(argv)
    t0 = time.time()
    families = tuple(f for f in args.families.split(",") if f)
    if unknown := set(families) - set(FAMILIES):
        ap.error(f"unknown attack families {', '.join(sorted(unknown))}: known are {', '.join(FAMILIES)}")
    plan = Plan(
        args.hours,
        args.attacks,
        args.video_share,
        args.seed,
        families=families,
        clean_point_s=60.0 * args.clean_minutes,
    )
    if args.why:
        return explain(plan, args.why)
    if args.flights:
        return fly_named(plan, args.flights, args.out)
    if args.report_only:
        done = load_results(args.out / RESULTS)
        ids = [f.flight_id for f in plan.flights("", CONFIGS)]
        results = [done[i] for i in ids if i in done]
    else:
        results, _ = run_campaign(plan, args.out, args.workers, args.scheduler)
    shown = [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--report-only"]
    command = "python benchmarks/campaign.py " + shlex.join(shown)
    text, fig = report(results, plan, command, args.doc)
    print(text)
    fig["seconds"] = round(time.time() - t0, 1)
    print(json.dumps(fig))
    return fig


if __name__ == "__main__":
    main()
