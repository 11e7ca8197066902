"""The one real-device smoke test: a V4L2 camera, when this machine has one (CI machines do not)."""

import asyncio
from pathlib import Path

import pytest
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.live import OpenCvCamera

DEVICE = Path("/dev/video0")


@pytest.mark.skipif(not DEVICE.exists(), reason="no /dev/video0 on this machine")
def test_v4l2_camera_delivers_frames():
    frames: list[Frame] = []

    async def main() -> None:
        cam = OpenCvCamera(f"v4l2:{DEVICE}", 640, 480, 30.0)
        cam.start(asyncio.get_running_loop(), frames.append)
        await asyncio.sleep(3.0)
        cam.stop()

    asyncio.run(main())
    assert frames and frames[-1].image.ndim == 3
