"""Live camera plumbing: a worker thread, the newest frame only, reopening a failed device."""

import asyncio
import itertools
import time

import numpy as np
import pytest
from numpy.typing import NDArray
from vospoof_companion.camera.frames import Frame, FrameSourceError
from vospoof_companion.camera.live import PacedFileCamera, ThreadedCamera
from vospoof_companion.config.build import shipped_settings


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


@pytest.mark.realtime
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


class Raising(Counting):
    """A driver that raises what drivers raise (RuntimeError, cv2.error), not FrameSourceError."""

    name = "raising"

    def grab(self) -> NDArray[np.uint8]:
        time.sleep(0.001)
        self.n += 1
        if self.n in (30, 60):
            raise RuntimeError("VIDIOC_DQBUF: No such device")
        return np.full((4, 4), self.n % 256, np.uint8)


def test_a_camera_that_raises_is_reopened_and_its_thread_stays_alive():
    got: list[Frame] = []

    async def main() -> None:
        cam = Raising()
        cam.start(asyncio.get_running_loop(), got.append)
        await asyncio.sleep(2.5)  # two failures: reopened after 0.5 s, then 1 s
        assert cam.alive and cam.failures == 2 and cam.opened == 3
        assert cam.error_at_open[1] == "RuntimeError: VIDIOC_DQBUF: No such device"
        cam.stop()
        assert not cam.alive

    asyncio.run(main())
    assert got[-1].index > 60  # frames came again after each failure


class Stalling(ThreadedCamera):
    """10 fps, then a 1 s stall, then the queued frames all at once, with no driver time stamps."""

    name = "stalling"

    def __init__(self) -> None:
        super().__init__()
        self.fps = 10.0
        self.n = 0

    def grab(self) -> NDArray[np.uint8] | None:
        self.n += 1
        if self.n == 10:
            time.sleep(1.0)
        elif not 10 < self.n < 16:
            time.sleep(0.1)
        if self.n > 25:
            self._stop.wait(10)
            return None
        return np.full((4, 4), self.n, np.uint8)


def test_frames_queued_in_a_burst_are_marked_uncertain_and_vo_does_not_use_them():
    from vospoof_companion.camera.intrinsics import Intrinsics
    from vospoof_companion.vo.odometry import VisualOdometry

    got: list[Frame] = []
    cam = Stalling()

    async def main() -> None:
        cam.start(asyncio.get_running_loop(), got.append)
        await asyncio.sleep(3.5)
        cam.stop()

    asyncio.run(main())
    assert cam.uncertain == 5  # the frames after the stall's first came within 25 ms of each other
    uncertain = [f.index for f in got if f.time_uncertain]
    assert (
        uncertain and set(uncertain) <= {10, 11, 12, 13, 14} and not any(f.time_uncertain for f in got[-5:])
    )
    vo = VisualOdometry(Intrinsics.nominal(64, 48, 65.0), shipped_settings().vo)
    r = vo.track(np.zeros((48, 64), np.uint8), 1.0, blind="time_uncertain")
    assert r.problem == "time_uncertain" and r.heading_rad is None


@pytest.mark.realtime
def test_a_paced_file_camera_stamps_frames_when_due_however_late_the_grab(tmp_path):
    """A loaded CPU grabs late; the frame's time is when it was exposed (its due time), not the grab."""
    from vospoof_companion.camera.files import VideoWriter

    w = VideoWriter(tmp_path / "v.avi", 64, 48, 10.0)
    for i in range(10):
        w.write(np.full((48, 64, 3), i * 20, np.uint8), 100.0 + 0.1 * i)
    w.close()
    cam = PacedFileCamera(tmp_path / "v.avi", start_wall=time.time())
    cam.open()
    first = cam.grab()
    time.sleep(0.35)  # the thread was starved for a third of a second
    late = cam.grab()
    assert late.exposed_wall - first.exposed_wall == pytest.approx(0.1, abs=1e-6)
