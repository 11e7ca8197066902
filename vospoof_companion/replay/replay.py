"""`vospoof-companion replay`: a tlog plus a video (or a synthetic camera) through the daemon's pipeline.

Telemetry and frames are merged in the order they would have reached the companion computer (their
arrival times on the autopilot's time base), then fed to the same `Pipeline` the daemon runs.
"""

from __future__ import annotations

import heapq
import logging
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.camera.frames import Frame, FrameSource, FrameSourceError
from vospoof_companion.config.build import detector_params, intrinsics, pipeline_params, vo_params
from vospoof_companion.config.loader import Config
from vospoof_companion.detection.types import Keyframe, WindowResult
from vospoof_companion.pipeline.events import Event
from vospoof_companion.pipeline.pipeline import Pipeline, PipelineOutput
from vospoof_companion.replay.log_data import LogData, load_log
from vospoof_companion.replay.outputs import EventsJsonl, WindowsCsv
from vospoof_companion.replay.progress import Progress
from vospoof_companion.replay.truth import truth_motion
from vospoof_companion.sim.motion import Motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.simulate import ground_for_motion
from vospoof_companion.sim.synthetic_source import SyntheticSource

log = logging.getLogger(__name__)

MIN_AGL_M = 5.0  # the synthetic camera renders only while the vehicle is this high: below, it is landed


@dataclass
class ReplayResult:
    status: str  # "ok" | "no_gps_fix" | "no_flight"
    message: str
    out_dir: Path
    data: LogData
    windows: list[WindowResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    keyframes: list[Keyframe] = field(default_factory=list)
    frames: int = 0
    camera: str = ""
    vo_degraded_frames: int = 0  # frames VO could not use (a tracking problem): blind, never judged
    gps_latency_s: float | None = None  # the GPS latency in use at the end: configured, or estimated

    @property
    def declarations(self) -> list[Event]:
        return [e for e in self.events if e.type == "spoofing_declared"]


def replay(
    tlog: str | Path,
    cfg: Config,
    out_dir: str | Path,
    video: str | Path | None = None,
    frame_times: str | Path | None = None,
    synthetic_camera: bool = False,
    truth_csv: str | Path | None = None,
    source: str = "config",
    show_progress: bool = True,
    plots: bool = True,
) -> ReplayResult:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    det, intr, vop, pip = (
        detector_params(cfg, source),
        intrinsics(cfg, source),
        vo_params(cfg, source),
        pipeline_params(cfg, source),
    )
    data = load_log(tlog)
    result = ReplayResult("ok", "", out, data)
    windows_csv, events_jsonl = WindowsCsv(out / "windows.csv"), EventsJsonl(out / "events.jsonl")
    try:
        if not data.fixes_3d:
            result.status, result.message = (
                "no_gps_fix",
                "no usable GPS fix (3D) in the log: nothing to judge",
            )
            return result
        if synthetic_camera:
            motion, truth_source = truth_motion(data, truth_csv)
            frames_src: FrameSource = _synthetic_source(motion, cfg, intr)
            result.camera = f"synthetic, along {truth_source}"
        elif video is not None:
            frames_src = VideoFileSource(video, frame_times, reduce=_reduction(intr.width, vop.work_width))
            result.camera = f"video {video}"
        else:
            raise ValueError("replay needs a video or synthetic_camera=True")
        pipeline = Pipeline(intr, det, vop, pip)
        span = _span(data)
        progress = Progress("replay") if show_progress else None
        reduce = getattr(frames_src, "reduce", 1)
        for arrival, kind, item in _merged(data, _checked_size(frames_src.frames(), intr, reduce)):
            o = _feed(pipeline, kind, item, arrival)
            _collect(result, o, windows_csv, events_jsonl)
            if progress and kind == "frame":
                progress.update((item.time_s - span[0]) / max(1e-9, span[1] - span[0]))
        _collect(result, pipeline.finish(), windows_csv, events_jsonl)
        if progress:
            progress.done()
        frames_src.close()
        result.frames = pipeline.counts["frames"]
        result.gps_latency_s = pipeline.gps_latency_s
        if result.frames == 0:
            result.status = "no_flight"
            result.message = (
                "no flight: the camera "
                + ("was never airborne" if synthetic_camera else "gave no frames")
                + " during the log"
            )
        elif not result.windows:
            result.status = "no_flight"
            result.message = (
                f"no flight to judge: {len(result.keyframes)} keyframes, and a window needs "
                f"{det.window} (the vehicle hardly moved, or not for long)"
            )
    finally:
        windows_csv.close()
        events_jsonl.close()
    if plots and result.windows:
        from vospoof_companion.replay.plots import report_png, track_png

        title = f"{Path(tlog).name}: k = {det.window}, declared on {'/'.join(det.declare_measures)}"
        report_png(out / "report.png", result.windows, result.events, det.thresholds, title)
        track_png(out / "track.png", result.keyframes, result.events, title)
    return result


def _span(data: LogData) -> tuple[float, float]:
    times = [t for t, _ in data.gps] or [0.0, 1.0]
    return min(times), max(times)


def _synthetic_source(motion: Motion, cfg: Config, intr: Any) -> SyntheticSource:
    airborne = motion.agl >= MIN_AGL_M
    cam = SyntheticCamera(
        ground_for_motion(motion, seed=1),
        intr,
        stabilized=bool(cfg["camera"]["stabilized"]),
        noise_sigma=2.0,
        seed=1,
    )
    return AirborneSource(cam, motion, fps=float(cfg["camera"]["fps"]), airborne=airborne)


class AirborneSource(SyntheticSource):
    """The synthetic camera only while airborne (a camera on the ground sees nothing worth tracking)."""

    def __init__(self, camera: SyntheticCamera, motion: Motion, fps: float, airborne: Any) -> None:
        super().__init__(camera, motion, fps)
        self._airborne_t = motion.time_s[airborne]

    def frames(self) -> Iterator[Frame]:
        t = self._airborne_t
        if len(t) == 0:
            return
        gaps = np.diff(self.motion.time_s).max() if len(self.motion.time_s) > 1 else 0.0
        i = 0
        for time_s in self.times():
            j = np.searchsorted(t, time_s)
            near = min(abs(t[min(j, len(t) - 1)] - time_s), abs(t[max(j - 1, 0)] - time_s))
            if near <= max(0.5, 2 * gaps):
                yield Frame(i, float(time_s), self.camera.render(self.pose(float(time_s)), float(time_s), i))
                i += 1


def _reduction(width: int, work_width: int) -> int:
    """Decode at 1/2, 1/4 or 1/8 size when that is exactly VO's working width (it would resize anyway)."""
    for r in (8, 4, 2):
        if width % r == 0 and width // r == work_width:
            return r
    return 1


def _checked_size(frames: Iterator[Frame], intr: Any, reduce: int = 1) -> Iterator[Frame]:
    """The config's intrinsics must be for the video's size: VO's geometry depends on them."""
    for f in frames:
        h, w = (v * reduce for v in f.image.shape[:2])
        if (w, h) != (intr.width, intr.height):
            raise FrameSourceError(
                f"the video is {w}x{h} but camera.width/height in the config say "
                f"{intr.width}x{intr.height}: give the camera's intrinsics for this size"
            )
        yield f


def _merged(data: LogData, frames: Iterator[Frame]) -> Iterator[tuple[float, str, Any]]:
    streams = [
        ((t, "gps", s) for t, s in data.gps),
        ((t, "attitude", s) for t, s in data.attitude),
        ((t, "altitude", s) for t, s in data.altitude),
        ((f.time_s, "frame", f) for f in frames),
    ]
    return heapq.merge(*streams, key=lambda r: r[0])


def _feed(p: Pipeline, kind: str, item: Any, arrival: float) -> PipelineOutput:
    if kind == "gps":
        return p.gps(item, arrival)
    if kind == "attitude":
        return p.attitude(item, arrival)
    if kind == "altitude":
        return p.altitude(item, arrival)
    return p.frame(item, arrival)


def _collect(
    result: ReplayResult, o: PipelineOutput, windows_csv: WindowsCsv, events_jsonl: EventsJsonl
) -> None:
    result.windows += o.windows
    result.events += o.events
    result.keyframes += o.keyframes
    result.vo_degraded_frames += sum(1 for t in o.tracks if t.problem)
    windows_csv.write(o.windows)
    events_jsonl.write(o.events)


def summary(r: ReplayResult) -> str:
    d = r.data
    lines = [
        f"{d.path.name}: {d.stats.messages} messages, {d.stats.bad_data} bad bytes skipped, "
        f"{len(d.fixes_3d)} 3D GPS fixes, time base: {d.timebase.source}"
    ]
    if r.status != "ok":
        lines.append(r.message)
        return "\n".join(lines)
    judged = [w for w in r.windows if w.judged]
    reasons = Counter(w.reason for w in r.windows if not w.judged)
    flagged = Counter(m for w in judged for m, f in w.flags.items() if f)
    lines.append(
        f"camera: {r.camera}; {r.frames} frames, {len(r.keyframes)} keyframes, {len(r.windows)} windows, "
        f"{len(judged)} judged"
        + (f" (not judged: {', '.join(f'{k} {v}' for k, v in reasons.items())})" if reasons else "")
    )
    lines.append("flagged windows: " + (", ".join(f"{m} {n}" for m, n in sorted(flagged.items())) or "none"))
    decl = r.declarations
    if not decl:
        lines.append("VERDICT: no spoofing declared")
    for e in decl:
        lines.append(
            f"VERDICT: SPOOFING DECLARED at {e.time_s:.1f}: "
            f"{e.details.get('votes')} of {e.details.get('of')} "
            f"windows flagged on {', '.join(e.details.get('measures', []))}; fake position at "
            f"{e.lat_deg:.7f}, {e.lon_deg:.7f} (keyframe {e.details.get('center_index')}, "
            f"{e.details.get('center_time_unix_s', 0):.1f}); first flagged window centred at "
            f"{e.details.get('onset_time_unix_s', 0):.1f} (keyframe {e.details.get('onset_index')})"
        )
    notes = [e for e in r.events if e.type in ("spoofing_cleared", "vo_degraded", "gps_lost")]
    for e in notes[:8]:
        lines.append(f"  {e.type} at {e.time_s:.1f}: {e.details}")
    if len(notes) > 8:
        lines.append(f"  ... and {len(notes) - 8} more in events.jsonl")
    return "\n".join(lines)
