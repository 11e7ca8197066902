"""`vospoof-companion replay`: a tlog plus a video (or a synthetic camera) through the daemon's pipeline.

Telemetry and frames are merged in the order they would have reached the companion computer (their
arrival times on the autopilot's time base), then fed to the same `Pipeline` the daemon runs.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import math
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vospoof_companion.camera.files import VideoFileSource, decode_reduction
from vospoof_companion.camera.frames import Frame, FrameSource, FrameSourceError
from vospoof_companion.config.build import Settings, settings
from vospoof_companion.config.loader import Config
from vospoof_companion.detection.types import Keyframe, WindowResult
from vospoof_companion.mavlink.messages import spoofing_state_name
from vospoof_companion.outputs.files import EventsJsonl, WindowsCsv, event_json
from vospoof_companion.pipeline.events import (
    CameraMirrored,
    ClockAligned,
    Event,
    GpsLost,
    InputSkipped,
    ReceiverSpoofing,
    ReferencesLearned,
    ReferencesNotLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
)
from vospoof_companion.pipeline.pipeline import Pipeline, PipelineOutput
from vospoof_companion.pipeline.telemetry import TelemetrySample
from vospoof_companion.pipeline.timing import OffsetKnown, clock_known
from vospoof_companion.replay.clock_align import align
from vospoof_companion.replay.log_data import LogData, load_log
from vospoof_companion.replay.progress import Progress
from vospoof_companion.replay.render_video import synthetic_camera_source
from vospoof_companion.replay.run_dir import (
    RecordedRun,
    RecordedVideo,
    Skipped,
    is_run_dir,
    load_run,
    refuse_own_record,
)
from vospoof_companion.replay.truth import truth_motion
from vospoof_companion.vo.odometry import TrackedFrame

log = logging.getLogger(__name__)

# a video's frames are read and decoded this many ahead of VO, in a thread of their own (`ReadAhead`):
# the decode, a third of a replay, beside the tracking; the frames, so the results, are the same
READ_AHEAD = 8


@dataclass
class ReplayResult:
    status: str  # "ok" | "no_gps_fix" | "no_flight" | "nothing_judged"
    message: str
    out_dir: Path
    data: LogData
    settings: Settings  # what it ran with
    windows: list[WindowResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    keyframes: list[Keyframe] = field(default_factory=list)
    frames: int = 0
    camera: str = ""
    clock: Event[ClockAligned] | None = None  # the camera clock's offset (videos only)
    vo_degraded_frames: int = 0  # frames VO could not use (a tracking problem): blind, never judged
    gps_latency_s: float | None = None  # the GPS latency in use at the end: configured, or estimated
    skipped: list[Skipped] = field(default_factory=list)  # a recording's files not (all) replayed

    @property
    def declarations(self) -> list[Event[SpoofingDeclared]]:
        return [
            Event(e.time_s, e.lat_deg, e.lon_deg, e.payload)
            for e in self.events
            if isinstance(e.payload, SpoofingDeclared)
        ]


def replay(
    tlog: str | Path,
    cfg: Config | Settings,
    out_dir: str | Path,
    video: str | Path | None = None,
    frame_times: str | Path | None = None,
    synthetic_camera: bool = False,
    truth_csv: str | Path | None = None,
    source: str = "config",
    show_progress: bool = True,
    plots: bool = True,
) -> ReplayResult:
    # built once, here, unless the caller has (it checked them before writing anything)
    s = cfg if isinstance(cfg, Settings) else settings(cfg, source, link=False)  # offline: no link
    out = Path(out_dir)
    run = None
    if is_run_dir(tlog):  # a run the daemon recorded: its tlog, its video segments and their times
        run = load_run(tlog)
        refuse_own_record(run.path, out)
        tlog = run.tlog
    out.mkdir(parents=True, exist_ok=True)
    det, intr, vop, pip = s.detector, s.intrinsics, s.vo, s.pipeline
    data = load_log(tlog, live_clock=run is not None)
    result = ReplayResult("ok", "", out, data, s)
    windows_csv, events_jsonl = WindowsCsv(out / "windows.csv"), EventsJsonl(out / "events.jsonl")
    sources: list[FrameSource] = []  # closed at the end
    try:
        if not data.fixes_3d:
            result.status, result.message = (
                "no_gps_fix",
                "no usable GPS fix (3D) in the log: nothing to judge",
            )
            return result
        frames = _frames(s, data, result, sources, run, video, frame_times, synthetic_camera, truth_csv)
        if result.clock is not None:
            events_jsonl.write([result.clock])
            result.events.append(result.clock)
        pipeline = Pipeline(intr, det, vop, pip)
        # frames drawn along the log's own track are on its time base exactly
        synthetic = OffsetKnown(0.0, "synthetic")
        pipeline.camera_clock(synthetic if result.clock is None else clock_known(result.clock.payload))
        span = _span(data)
        progress = Progress("replay") if show_progress else None
        offset = 0.0 if result.clock is None else result.clock.payload.offset_s
        arrival = span[0]
        for arrival, item in merged_inputs(data, _shifted(frames, offset)):
            o = pipeline.add(item, arrival)
            _collect(result, o, windows_csv, events_jsonl)
            _skipped(result, sources, arrival, events_jsonl)
            if progress and isinstance(item, Frame | TrackedFrame):
                progress.update((item.time_s - span[0]) / max(1e-9, span[1] - span[0]))
        _skipped(result, sources, arrival, events_jsonl)
        _collect(result, pipeline.finish(), windows_csv, events_jsonl)
        if progress:
            progress.done()
        result.frames = pipeline.counts.frames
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
        elif not any(w.judged for w in result.windows):
            reasons = Counter(w.reason for w in result.windows)
            result.status = "nothing_judged"
            result.message = (
                f"nothing was judged: 0 of {len(result.windows)} windows "
                f"({', '.join(f'{k} {v}' for k, v in reasons.most_common())}); no verdict either way"
            )
    finally:
        for src in sources:
            src.close()
        windows_csv.close()
        events_jsonl.close()
    if plots and result.windows:
        from vospoof_companion.replay.plots import report_png, track_png

        title = f"{Path(tlog).name}: k = {det.window}, declared on {'/'.join(det.declare_measures)}"
        report_png(out / "report.png", result.windows, result.events, det.thresholds, title)
        track_png(out / "track.png", result.keyframes, result.events, title)
    return result


def _skipped(
    result: ReplayResult, sources: list[FrameSource], time_s: float, events_jsonl: EventsJsonl
) -> None:
    """The recording's files skipped since the last call, as events when the replay reached them
    (called at every input: what no source has skipped returns at once)."""
    lists: list[list[Skipped]] = [sk for src in sources if (sk := getattr(src, "skipped", None))]
    if sum(map(len, lists)) == len(result.skipped):
        return
    new = [sk for sks in lists for sk in sks][len(result.skipped) :]
    for sk in new:
        log.warning("%s: %s", sk.file, sk.why)
    events = [Event(time_s, None, None, InputSkipped(sk.file, sk.why)) for sk in new]
    result.skipped += new
    result.events += events
    events_jsonl.write(events)


def _frames(
    s: Settings,
    data: LogData,
    result: ReplayResult,
    sources: list[FrameSource],
    run: RecordedRun | None,
    video: str | Path | None,
    frame_times: str | Path | None,
    synthetic_camera: bool,
    truth_csv: str | Path | None,
) -> Iterator[Frame | TrackedFrame]:
    """The camera's frames, on its own clock; `result` says which camera and its clock (`result.clock`,
    None when the frames are on the log's own time base), `sources` gets what to close."""
    intr = s.intrinsics
    if synthetic_camera:
        motion, truth_source = truth_motion(data, truth_csv)
        src: FrameSource = synthetic_camera_source(motion, s.camera, intr)
        sources.append(src)
        result.camera = f"synthetic, along {truth_source}"
        return _checked_size(src.frames(), intr)
    if run is not None:
        src = RecordedVideo(run, intr.width, intr.height, s.vo.work_width)  # as the daemon decoded it
        sources.append(src)
        result.camera = f"recorded video {run.path.name} ({len(run.segments)} segments)"
        result.clock = _recorded_clock(s.camera.clock_offset_s, data)
        return _checked_size(src.frames(), intr)
    if video is None:
        raise ValueError("replay needs a video or synthetic_camera=True")
    reduce = decode_reduction(intr.width, intr.height, s.vo.work_width)  # as the live daemon decodes

    def read() -> Iterator[Frame]:
        v = VideoFileSource(video, frame_times, reduce=reduce, max_fps=s.vo.max_fps)  # as the daemon tracks
        sources.append(v)
        return _checked_size(v.frames(ahead=READ_AHEAD), intr)

    frames = read()
    result.camera = f"video {video}"
    result.clock, tracked = _clock(s, frames, read, data)
    return tracked


def _clock(
    s: Settings, frames: Iterator[Frame], reread: Callable[[], Iterator[Frame]], data: LogData
) -> tuple[Event[ClockAligned], Iterator[Frame | TrackedFrame]]:
    """The camera clock's offset: forced by the config, or estimated from the video's rotation in the
    same pass as the detection (`clock_align.align`); and the frames to detect on."""
    first = next(iter(data.attitude), (0.0, None))[0]
    forced = s.camera.clock_offset_s
    if forced is not None:
        payload = ClockAligned(forced, "configured", True, math.nan, math.nan, "", 0.0)
        return Event(first, None, None, payload), frames
    a = align(frames, (a for _, a in data.attitude), s.intrinsics, s.vo, s.pipeline.stabilized, reread)
    c = a.clock
    source = "estimated from the sway" if c.method == "sway" else "estimated"
    payload = ClockAligned(
        c.offset_s, source, c.observable, c.turn_deg, c.residual_deg, c.why, c.uncertainty_s
    )
    return Event(first, None, None, payload), a.frames


def _recorded_clock(forced: float | None, data: LogData) -> Event[ClockAligned]:
    """A recording is replayed on the daemon's own clock (frames as captured, telemetry as the live time
    base stamped it); a configured offset, which the live daemon applied to the frames, is applied again."""
    first = next(iter(data.attitude), (0.0, None))[0]
    known = 0.0 if forced is not None else math.nan  # as the live daemon knew it (`clock_known`)
    return Event(
        first, None, None, ClockAligned(forced or 0.0, "recorded", True, math.nan, math.nan, "", known)
    )


def _shifted(frames: Iterator[Frame | TrackedFrame], offset_s: float) -> Iterator[Frame | TrackedFrame]:
    """Frames on the telemetry's time base."""
    for f in frames:
        if offset_s == 0.0:
            yield f
        elif isinstance(f, TrackedFrame):
            yield f.shifted(offset_s)
        else:
            yield dataclasses.replace(f, time_s=f.time_s + offset_s)


def _span(data: LogData) -> tuple[float, float]:
    times = [t for t, _ in data.gps] or [0.0, 1.0]
    return min(times), max(times)


def _checked_size(frames: Iterator[Frame], intr: Any) -> Iterator[Frame]:
    """The config's intrinsics must be for the video's size: VO's geometry depends on them."""
    for f in frames:
        h, w = f.image.shape[:2]
        size = (w * f.reduce, h * f.reduce)  # the video's own, not the decoded image's (reduced) size
        if size != (intr.width, intr.height):
            raise FrameSourceError(
                f"the video is {size[0]}x{size[1]} but camera.width/height in the config say "
                f"{intr.width}x{intr.height}: give the camera's intrinsics for this size"
            )
        yield f


Input = tuple[float, TelemetrySample | Frame | TrackedFrame]  # (arrival, what arrived), for `Pipeline.add`


def merged_inputs(data: LogData | None, frames: Iterator[Frame | TrackedFrame]) -> Iterator[Input]:
    """Telemetry and frames in the order they reached the companion (replay and `check` feed this);
    at equal times, telemetry first, in `LogData.telemetry`'s order."""
    telemetry: list[Iterable[Input]] = [] if data is None else list(data.telemetry())
    return heapq.merge(*telemetry, ((f.time_s, f) for f in frames), key=lambda r: r[0])


def _collect(
    result: ReplayResult, o: PipelineOutput, windows_csv: WindowsCsv, events_jsonl: EventsJsonl
) -> None:
    result.windows += o.windows
    result.events += o.events
    result.keyframes += o.keyframes
    result.vo_degraded_frames += sum(1 for t in o.tracks if t.problem)
    windows_csv.write(o.windows)
    events_jsonl.write(o.events)


ONSET_SOURCE = {"cusum": "the CUSUM's change point", "votes": "first flagged window"}


def summary(r: ReplayResult) -> str:
    d = r.data
    lines = [
        f"{d.path.name}: {d.stats.messages} messages, {d.stats.bad_data} bad bytes skipped, "
        f"{len(d.fixes_3d)} 3D GPS fixes, time base: {d.timebase.source}"
        + (
            f" ({d.timebase.rejected} SYSTEM_TIME refused: implausible, or far from the others)"
            if d.timebase.rejected
            else ""
        )
    ]
    lines.append(receiver_summary(r))
    lines += [f"NOT ALL REPLAYED {sk.file}: {sk.why}" for sk in r.skipped]
    lines += [
        f"CAMERA MIRRORED at {e.time_s:.1f}: the image turned {e.payload.image_deg:+.0f} deg for a "
        f"{e.payload.compass_deg:+.0f} deg turn of the compass (camera_mirrored); no window judged from "
        "then on: turn off the camera's flip/mirror setting"
        for e in r.events
        if isinstance(e.payload, CameraMirrored)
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
    if r.clock is not None:
        lines.append(clock_line(r.clock.payload))
    lines.append(turn_check_line(r))
    lines.append("flagged windows: " + (", ".join(f"{m} {n}" for m, n in sorted(flagged.items())) or "none"))
    decl = r.declarations
    if not decl:
        lines.append("VERDICT: no spoofing declared")
    for de in decl:
        c = de.payload.change
        lines.append(
            f"VERDICT: SPOOFING DECLARED at {de.time_s:.1f}: {c.votes} of {c.of} windows flagged on "
            f"{', '.join(c.measures)}; fake position at {de.lat_deg:.7f}, {de.lon_deg:.7f} (keyframe "
            f"{c.center_index}, {c.time_s:.1f}); onset at {c.onset_time_s or 0:.1f} (keyframe "
            f"{c.onset_index}, {ONSET_SOURCE.get(c.onset_source, 'first flagged window')})"
        )
    # what the trusted period yielded (or why not), then what went wrong
    noted = (
        ReferencesLearned,
        ReferencesNotLearned,
        SpoofingCleared,
        VoDegraded,
        GpsLost,
        ReceiverSpoofing,
    )
    notes = [e for e in r.events if isinstance(e.payload, noted)]
    for e in notes[:8]:
        lines.append(f"  {e.type} at {e.time_s:.1f}: {event_json(e)}")
    if len(notes) > 8:
        lines.append(f"  ... and {len(notes) - 8} more in events.jsonl")
    return "\n".join(lines)


def receiver_summary(r: ReplayResult) -> str:
    """Whether the log has the receiver's own spoofing flag, and what it said."""
    d = r.data
    if not d.integrity:
        return "GNSS receiver's spoofing flag: no GNSS_INTEGRITY in the log"
    states = Counter(spoofing_state_name(s.spoofing_state) for _, s in d.integrity)
    receivers = sorted({s.receiver for _, s in d.integrity})
    changes = sum(
        1 for e in r.events if isinstance(e.payload, ReceiverSpoofing) and e.payload.was is not None
    )
    return (
        f"GNSS receiver's spoofing flag: GNSS_INTEGRITY from receiver {', '.join(map(str, receivers))}, "
        f"{', '.join(f'{k} {v}' for k, v in states.most_common())}; {changes} transitions"
    )


def turn_check_line(r: ReplayResult) -> str:
    """When turns were judged (the camera-to-GPS time offset known), and why not before or after."""
    checks = [e for e in r.events if isinstance(e.payload, TurnCheck)]
    if not checks:
        return "turn check: no keyframe"
    parts = [
        f"on from {e.time_s:.1f} (time offset known to {1000 * (e.payload.bound_s or 0.0):.0f} ms)"
        if e.payload.on
        else f"off from {e.time_s:.1f} ({e.payload.off_text})"
        for e in checks
    ]
    judged = sum(1 for w in r.windows if "turn" in w.measures)
    return f"turn check: {'; '.join(parts)}; {judged} windows judged for turn"


def clock_line(c: ClockAligned) -> str:
    if c.source == "configured":
        return f"camera clock: {c.offset_s:+.3f} s added to the frame times (configured)"
    if c.source == "recorded":
        return "camera clock: the recording's own (frames and telemetry replayed on the companion's clock)"
    if not c.observable:
        return f"camera clock: not estimated, frames taken as on the telemetry's clock ({c.why})"
    if c.source == "estimated from the sway":
        return (
            f"camera clock: {c.offset_s:+.3f} s added to the frame times, from the strapdown camera's "
            f"image shifts against ATTITUDE roll and pitch ({c.residual_deg:.2f} deg RMS unexplained)"
        )
    return (
        f"camera clock: {c.offset_s:+.3f} s added to the frame times, from the camera's rotation against "
        f"ATTITUDE yaw ({c.turn_deg:.0f} deg of turns, {c.residual_deg:.2f} deg RMS)"
    )
