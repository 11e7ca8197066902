"""`vospoof-companion check`: record a few seconds of the configured camera and link, then judge them."""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.live import ThreadedCamera
from vospoof_companion.check import checks
from vospoof_companion.check.report import Report
from vospoof_companion.check.session import CameraRecord, record
from vospoof_companion.config.build import Settings, settings
from vospoof_companion.config.loader import Config
from vospoof_companion.daemon.cameras import open_camera
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.pipeline.pipeline import Pipeline
from vospoof_companion.replay.log_data import LogData, load_log
from vospoof_companion.replay.replay import merged_inputs
from vospoof_companion.vo.odometry import TrackResult


def run_check(
    cfg: Config,
    source: str = "config",
    seconds: float = 20.0,
    camera: ThreadedCamera | None = None,
    clock: Callable[[], float] = time.time,
) -> Report:
    s = settings(cfg, source)
    report = Report()
    if s.camera.source == "synthetic":
        report.add(
            "camera",
            "skip",
            "not run (size, frame rate, image, rotation, course, camera.stabilized): camera.source is "
            "synthetic, frames rendered along SITL's SIMSTATE with nothing of a real camera in them; "
            "check the real camera before flying",
        )
    cam_source = camera or (None if s.camera.source == "synthetic" else open_camera(s.camera, s.intrinsics))
    with tempfile.TemporaryDirectory(prefix="vospoof-check-") as tmp:
        cam, link = record(s, seconds, Path(tmp), cam_source, clock)
        if cam_source is not None:
            checks.camera_lines(report, s, cam, nominal_lens=not float(cfg["camera"]["fx"]))
        checks.link_lines(report, s, link, seconds)
        if cam.video is not None and cam.size == (s.intrinsics.width, s.intrinsics.height):
            _camera_against_telemetry(report, s, cam, link.tlog)
    checks.disk_line(report, s.record.dir if s.record.enabled else "", float(cfg["record"]["min_free_mb"]))
    checks.failsafe_line(report, s, link)
    return report


def _camera_against_telemetry(report: Report, s: Settings, cam: CameraRecord, tlog: Path) -> None:
    """The recorded frames and telemetry through the daemon's pipeline, as configured and with the other
    `camera.stabilized`; the keyframes say how the image turns and moves against compass and GPS."""
    assert cam.video is not None
    data = load_log(tlog) if tlog.is_file() else None
    keyframes, tracks = _run_pipeline(s, s.pipeline.stabilized, cam.video, data)
    checks.image_lines(report, tracks)
    if data is None or not data.attitude:
        return
    times = np.array([a.time_s for _, a in data.attitude])
    yaws = np.degrees(np.unwrap(np.radians([a.yaw_deg for _, a in data.attitude])))

    def yaw_at(t: float) -> float:
        return float(np.interp(t, times, yaws))

    steps = checks.step_geometry(keyframes, yaw_at)
    checks.rotation_lines(report, steps, float(yaws.max() - yaws.min()))
    checks.course_line(report, steps)
    other, _ = _run_pipeline(s, not s.pipeline.stabilized, cam.video, data)
    checks.stabilized_line(
        report,
        s.pipeline.stabilized,
        checks.residual(steps),
        checks.residual(checks.step_geometry(other, yaw_at)),
    )


def _run_pipeline(
    s: Settings, stabilized: bool, video: Path, data: LogData | None
) -> tuple[list[Keyframe], list[TrackResult]]:
    pip = dataclasses.replace(s.pipeline, stabilized=stabilized)
    p = Pipeline(s.intrinsics, s.detector, s.vo, pip)
    keyframes: list[Keyframe] = []
    tracks: list[TrackResult] = []
    src = VideoFileSource(video)
    try:
        frames: Iterator[Frame] = src.frames()
        for arrival, item in merged_inputs(data, frames):
            o = p.add(item, arrival)
            keyframes += o.keyframes
            tracks += o.tracks
        o = p.finish()
        keyframes += o.keyframes
        tracks += o.tracks
    finally:
        src.close()
    return keyframes, tracks
