"""Live camera plumbing: a worker thread, the newest frame only, reopening a failed device."""

import asyncio
import itertools
import time

import numpy as np
from numpy.typing import NDArray
from vospoof_companion.camera.frames import Frame, FrameSourceError
from vospoof_companion.camera.live import PacedFileCamera, ThreadedCamera


class Counting(ThreadedCamera):
    """A device that makes a frame every millisecond and fails once after 50."""

    name = "counting"

    def __init__(self) -> None:
        super().__init__()
        self.n = 0
        self.opened = 0
        self.error_at_open: list[str] = []

    def open(self) -> None:
        self.opened += 1
        self.error_at_open.append(self.error)  # what the daemon reports while the device is down

    def grab(self) -> NDArray[np.uint8]:
        time.sleep(0.001)
        self.n += 1
        if self.n == 50:
            raise FrameSourceError("unplugged")
        return np.full((4, 4), self.n % 256, np.uint8)


def test_a_busy_loop_gets_the_newest_frame_and_a_failed_device_is_reopened():
    got: list[Frame] = []

    async def main() -> None:
        cam = Counting()
        cam.start(asyncio.get_running_loop(), got.append)
        time.sleep(0.3)  # the loop is busy: frames pile up in the thread, not in the loop
        await asyncio.sleep(1.2)
        cam.stop()
        assert cam.dropped > 10 and cam.failures == 1 and cam.opened == 2
        # down: the error names the failure; reopened: it is cleared
        assert cam.error_at_open == ["", "unplugged"] and cam.error == ""

    asyncio.run(main())
    assert got and all(b.index > a.index for a, b in itertools.pairwise(got))
    assert got[0].index >= 40  # the loop was blocked while frames 0-48 were made: it got only the newest


def test_paced_file_camera_refuses_a_missing_file_at_start_up(tmp_path):
    try:
        PacedFileCamera(tmp_path / "none.avi")
    except FrameSourceError as e:
        assert "no such video" in str(e)
    else:
        raise AssertionError("a missing video must fail at start-up")
