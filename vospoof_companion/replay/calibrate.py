"""`vospoof-companion calibrate`: thresholds and references for one airframe, from its clean flights.

Each flight is replayed through the daemon's pipeline (the same code as `replay`); over all of them the
genuine course offset and log-scale become fixed references (their medians), the GPS latency the median
of the flights' estimates, and each measure's threshold `margin` x its (1 - false-alarm rate) quantile
over the clean windows, judged with those references. The result is a config fragment to merge into the
daemon's config; it reports the margin it found (the threshold over the largest clean value).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from vospoof_companion.config.build import detector_params
from vospoof_companion.config.loader import Config
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.calibration import thresholds_from_clean
from vospoof_companion.detection.course_speed import median
from vospoof_companion.detection.params import MEASURES, DetectorParams
from vospoof_companion.detection.types import Keyframe, WindowResult
from vospoof_companion.pipeline.events import LatencyEstimated
from vospoof_companion.replay.replay import replay


@dataclass
class Calibration:
    fragment: dict[str, Any]
    flights: list[str]
    windows: int
    largest: dict[str, float]  # the largest clean value of each measure
    declarations: int  # on the calibration flights, with the calibrated values (should be 0)


def calibrate(
    tlogs: Sequence[str | Path],
    videos: Sequence[str | Path | None],
    cfg: Config,
    out_dir: Path,
    false_alarm_rate: float = 0.0,
    margin: float = 1.25,
    synthetic_camera: bool = False,
) -> Calibration:
    if not 0 <= false_alarm_rate < 1:
        raise ValueError(f"--false-alarm-rate must be in [0, 1), got {false_alarm_rate!r}")
    if margin < 1:
        raise ValueError(f"--margin must be >= 1, got {margin!r}")
    det = detector_params(cfg)
    flights: list[list[Keyframe]] = []
    latencies: list[float] = []
    for i, (tlog, video) in enumerate(zip(tlogs, videos, strict=True)):
        r = replay(
            tlog,
            cfg,
            out_dir / f"{i:02d}-{Path(tlog).stem}",
            video=video,
            synthetic_camera=synthetic_camera,
            show_progress=False,
            plots=False,
        )
        if r.status != "ok" or not r.windows:
            raise ValueError(f"{tlog}: nothing to calibrate on ({r.status}: {r.message or 'no window'})")
        flights.append(r.keyframes)
        latencies += [
            e.payload.latency_s
            for e in r.events
            if isinstance(e.payload, LatencyEstimated) and e.payload.observable
        ]
    raw = _windows(flights, det)
    course = _median([w.course_offset_deg for w in raw if w.judged], angle=True)
    scale = _median([w.log_scale for w in raw if w.judged], angle=False)
    fixed = dataclasses.replace(det, course_offset_deg=course, speed_log_scale=scale)
    clean = _windows(flights, fixed)
    present = [m for m in MEASURES if m in det.thresholds]
    thresholds = thresholds_from_clean(clean, margin, present, quantile=1.0 - false_alarm_rate)
    final = dataclasses.replace(fixed, thresholds={**det.thresholds, **thresholds})
    declarations = sum(
        1
        for kfs in flights
        for o in detect_flight(kfs, final)
        if o.change and o.change.kind == "spoofing_declared"
    )
    detector: dict[str, Any] = {"thresholds": {m: _round(v) for m, v in thresholds.items()}}
    if course is not None:
        detector["course"] = {"offset_deg": _round(course)}
    if scale is not None:
        detector["speed"] = {"log_scale": _round(scale)}
    fragment: dict[str, Any] = {"detector": detector}
    if latencies:
        fragment["gps"] = {"latency_s": round(statistics.median(latencies), 3)}
    return Calibration(
        fragment,
        [str(t) for t in tlogs],
        sum(w.judged for w in clean),
        {m: max((w.measures[m] for w in clean if m in w.measures), default=0.0) for m in present},
        declarations,
    )


def write_fragment(c: Calibration, path: Path, false_alarm_rate: float, margin: float) -> None:
    lines = [
        f"# vospoof-companion calibrate, {time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC: "
        f"{len(c.flights)} clean flight(s), {c.windows} judged windows,",
        f"# {margin:g} x the {100 * (1 - false_alarm_rate):g}th percentile of each measure; "
        f"declarations on these flights with it: {c.declarations}.",
        "# margin found (threshold / largest clean value): "
        + ", ".join(
            f"{m} {c.fragment['detector']['thresholds'][m] / v:.2f}" if v > 0 else f"{m} (never above 0)"
            for m, v in c.largest.items()
        ),
        *(f"#   {f}" for f in c.flights),
        "# Merge into the daemon's config (or pass with --config).",
    ]
    path.write_text("\n".join(lines) + "\n" + yaml.safe_dump(c.fragment, sort_keys=False))


def _windows(flights: list[list[Keyframe]], p: DetectorParams) -> list[WindowResult]:
    return [o.window for kfs in flights for o in detect_flight(kfs, p) if o.window is not None]


def _median(values: list[float | None], angle: bool) -> float | None:
    got = [v for v in values if v is not None]
    return median(got, angle) if got else None


def _round(v: float) -> float:
    return float(f"{v:.4g}")
