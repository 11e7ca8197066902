"""The daemon's camera, from `camera.source`: the device sources of `camera/live.py`, or the synthetic
camera of SITL benches (`sim/live_camera.py`). Here, not in `camera/`, so that the camera layer does
not depend on the simulator."""

from __future__ import annotations

import time
from collections.abc import Callable

from vospoof_companion.camera.files import decode_reduction
from vospoof_companion.camera.frames import FrameSourceError
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.camera.live import OpenCvCamera, PacedFileCamera, Picamera2Camera, ThreadedCamera
from vospoof_companion.config.build import CameraSettings


def open_camera(
    c: CameraSettings,
    intrinsics: Intrinsics,
    clock: Callable[[], float] = time.time,
    file_speed: float = 1.0,
    work_width: int | None = None,
) -> ThreadedCamera:
    """`work_width`: VO's, to have frames grey at the smallest size VO still works from
    (`decode_reduction`); None: the camera's own frames in full (the preflight check measures them)."""
    w, h, source = intrinsics.width, intrinsics.height, c.source
    reduce = 1 if work_width is None else decode_reduction(w, h, work_width)
    if source.startswith(("v4l2:", "gst:")):
        return OpenCvCamera(source, w, h, c.fps, reduce=reduce, clock=clock)
    if source == "picamera2":
        return Picamera2Camera(w, h, c.fps, reduce=reduce, clock=clock)
    if source.startswith("file:"):
        return PacedFileCamera(source[5:], speed=file_speed, reduce=reduce, clock=clock)
    if source == "synthetic":
        from vospoof_companion.sim.live_camera import SyntheticLiveCamera

        return SyntheticLiveCamera(intrinsics, c.fps, c.stabilized, clock=clock)
    raise FrameSourceError(
        f"camera.source: got {source!r}, expected v4l2:DEVICE, gst:PIPELINE, picamera2, "
        "file:PATH or synthetic"
    )
