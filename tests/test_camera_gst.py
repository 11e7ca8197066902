"""The `gst:` camera for real: GStreamer pipelines through OpenCV's GStreamer backend, grey at VO's
working size, stamped by the pipeline's position, and a moving picture through VO.

pip's OpenCV has no GStreamer, so these skip there; `.ci/run` runs this file under Debian's own
interpreter with Debian's `python3-opencv` and `gstreamer1.0-plugins-base` (a venv with
--system-site-packages, as on a Jetson), with VOSPOOF_REQUIRE_GSTREAMER=1 so that it fails rather than
skip when GStreamer is missing there.
"""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import numpy as np
import pytest
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.camera.live import Grab, OpenCvCamera, has_gstreamer
from vospoof_companion.config.build import shipped_settings
from vospoof_companion.vo.odometry import VisualOdometry

if not has_gstreamer():
    if os.environ.get("VOSPOOF_REQUIRE_GSTREAMER") == "1":
        raise RuntimeError("VOSPOOF_REQUIRE_GSTREAMER=1 but this OpenCV build has no GStreamer")
    pytest.skip(
        "this OpenCV build has no GStreamer (pip's wheels); Debian's python3-opencv has",
        allow_module_level=True,
    )

W, H, FPS = 640, 480, 30.0
PERIOD_S = 1.0 / FPS


def test_a_live_videotestsrc_pipeline_delivers_grey_frames_at_the_working_size_on_its_clock():
    """The camera's own thread on a real live pipeline (a camera's: `is-live`, 30 fps): 640x480 asked
    for as GRAY8 at 320x240 before the appsink; each frame's time is the pipeline's, a frame period
    apart, not when the loop took it."""
    n = 10
    spec = (
        f"gst:videotestsrc is-live=true num-buffers={n} pattern=ball ! video/x-raw,width={W},height={H},"
        "framerate=30/1 ! videoconvert ! appsink"
    )
    cam = OpenCvCamera(spec, W, H, FPS, reduce=2)
    got: list[Frame] = []

    async def main() -> None:
        cam.start(asyncio.get_running_loop(), got.append)
        deadline = time.monotonic() + 5.0
        while cam.frames < n and time.monotonic() < deadline:
            await asyncio.sleep(0.005)
        cam.stop()

    asyncio.run(main())
    assert cam.frames == n and cam.failures <= 1  # the end of the n buffers reads as "no frame"
    assert len(got) + cam.dropped == n and len(got) >= n // 2  # a frame the loop had no time for: dropped
    assert all(f.image.shape == (H // 2, W // 2) and f.image.dtype == np.uint8 for f in got)
    assert all(f.reduce == 2 and f.jpeg is None and not f.time_uncertain for f in got)
    periods = np.diff([f.time_s for f in got]) / PERIOD_S
    frames_apart = np.diff([f.index for f in got])
    assert np.all(periods > 0.5 * frames_apart) and np.all(periods < 1.5 * frames_apart)


def texture(w: int, h: int) -> np.ndarray:
    """A ground of blobs at several scales, which Shi-Tomasi corners and LK lock on to."""
    import cv2

    rng = np.random.default_rng(7)
    img = np.zeros((h, w), np.float32)
    for k in (3, 9, 25):
        img += cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), k) * k
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return img.astype(np.uint8)


def test_a_moving_picture_through_a_gstreamer_pipeline_is_tracked_by_vo(tmp_path: Path):
    """Raw grey frames of a ground sliding 8 px a frame to the left (the camera moving right), played
    by GStreamer (`rawvideoparse`) at 640x480 and scaled by it to 320x240: VO sees the camera move
    right at 4 work pixels a frame, with no rotation and no change of height."""
    n, shift = 30, 8
    ground = texture(W + n * shift, H)
    raw = tmp_path / "ground.gray"
    raw.write_bytes(b"".join(ground[:, i * shift : i * shift + W].tobytes() for i in range(n)))
    spec = (
        f"gst:filesrc location={raw} ! rawvideoparse width={W} height={H} format=gray8 framerate=30/1 "
        "! appsink sync=false max-buffers=0 drop=false"  # a file, as fast as it goes: every frame kept
    )
    cam = OpenCvCamera(spec, W, H, FPS, reduce=2)
    cam.open()
    grabs: list[Grab] = []
    try:
        while (g := cam.grab()) is not None:
            grabs.append(g)
    finally:
        cam.release()
    assert len(grabs) == n and all(g.image.shape == (H // 2, W // 2) and g.reduce == 2 for g in grabs)
    intrinsics = Intrinsics.nominal(W, H)
    vo = VisualOdometry(intrinsics, shipped_settings().vo)
    results = [vo.track(g.image, i * PERIOD_S) for i, g in enumerate(grabs)]
    assert not any(r.problem for r in results)
    steps = [(r.frame_index, r.keyframe.step) for r in results if r.keyframe and r.keyframe.step]
    assert steps, "the ground slid a third of the view: VO must have taken a keyframe"
    fx_work = vo.work.fx
    last = 0
    for index, step in steps:
        px_per_frame = step.translation * fx_work / (index - last)
        assert px_per_frame.real == pytest.approx(shift / 2, abs=0.1)
        assert abs(px_per_frame.imag) < 0.1 and abs(step.rotation_rad) < 1e-3
        assert step.scale == pytest.approx(1.0, abs=1e-3) and not step.quality.degraded
        last = index
