"""Live camera plumbing: a worker thread, the newest frame only, reopening a failed device."""

import asyncio
import dataclasses
import itertools
import threading
import time

import numpy as np
import pytest
from numpy.typing import NDArray
from vospoof_companion.camera.files import decode_reduction
from vospoof_companion.camera.frames import Frame, FrameRateCap, FrameSourceError
from vospoof_companion.camera.live import (
    PAUSE_STEP_S,
    UNTRACKED_BATCH,
    Grab,
    OpenCvCamera,
    PacedFileCamera,
    ThreadedCamera,
    gray_pipeline,
    pause,
    picamera2_config,
    picamera2_grab,
    sensor_wall,
)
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


@pytest.mark.realtime
def test_a_paced_camera_s_pause_sleeps_its_time_and_ends_when_stopped():
    """The file camera paces by `time.sleep` (half the CPU of a timed Event.wait a wake-up), yet a stop
    still ends its pause within PAUSE_STEP_S, not at the frame's due time."""
    stop = threading.Event()
    t0 = time.monotonic()
    pause(stop, 0.05)
    assert time.monotonic() - t0 >= 0.05
    threading.Timer(0.05, stop.set).start()
    t0 = time.monotonic()
    pause(stop, 10.0)
    assert time.monotonic() - t0 < 0.05 + PAUSE_STEP_S + 0.2
    t0 = time.monotonic()
    pause(stop, 10.0)  # already stopped: at once
    assert time.monotonic() - t0 < 0.01


def test_the_decode_is_as_small_as_vo_still_works_from():
    assert decode_reduction(640, 480, 320) == 2
    assert decode_reduction(1280, 720, 320) == 4
    assert decode_reduction(1920, 1080, 320) == 4  # 480 wide, shrunk by VO; 1/8 would be 240
    assert decode_reduction(2592, 1944, 320) == 8
    assert decode_reduction(320, 240, 320) == 1
    assert decode_reduction(640, 481, 320) == 1  # libjpeg would round 240.5 up: the sizes would not match


def mjpg_video(tmp_path, n=3):
    from vospoof_companion.camera.files import VideoWriter

    rng = np.random.default_rng(2)
    w = VideoWriter(tmp_path / "cam.avi", 64, 48, 10.0)
    for i in range(n):
        w.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), 1.8e9 + i * 0.1)
    w.close()
    return tmp_path / "cam.avi"


@pytest.mark.parametrize("reduce", [1, 2])
def test_v4l2_mjpg_is_decoded_straight_to_grey_at_the_working_size_and_recorded_as_it_came(tmp_path, reduce):
    """OpenCV hands V4L2's MJPG over as one row of JPEG bytes (CONVERT_RGB off); an AVI read with
    CAP_PROP_FORMAT -1 gives the same rows, so the camera's own grab runs on them here."""
    import cv2

    cam = OpenCvCamera("v4l2:/dev/video-none", 64, 48, 10.0, reduce=reduce)
    cam._cap = cv2.VideoCapture(str(mjpg_video(tmp_path)))
    assert cam._cap.set(cv2.CAP_PROP_FORMAT, -1)
    cam._raw_mjpeg = True
    g = cam.grab()
    assert isinstance(g, Grab) and g.image is None and g.decode is not None  # decoded only if taken
    image = g.decode()
    cam.release()
    assert g.jpeg is not None and g.reduce == reduce
    whole = cv2.imdecode(np.frombuffer(g.jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert whole is not None and whole.shape == (48, 64, 3)  # the recording: the camera's bytes, in full
    if reduce == 1:
        assert np.array_equal(image, whole)
    else:
        assert image.shape == (24, 32) and image.dtype == np.uint8
        grey = cv2.resize(cv2.cvtColor(whole, cv2.COLOR_BGR2GRAY), (32, 24), interpolation=cv2.INTER_AREA)
        assert np.abs(image.astype(int) - grey).mean() < 8  # the same picture, another decoder scale


def test_a_gstreamer_pipeline_is_asked_for_grey_at_the_working_size_before_its_appsink():
    p = gray_pipeline("v4l2src ! image/jpeg,width=640 ! jpegdec ! appsink drop=true max-buffers=1", 320, 240)
    assert p == (
        "v4l2src ! image/jpeg,width=640 ! jpegdec ! videoconvert ! videoscale ! "
        "video/x-raw,format=GRAY8,width=320,height=240 ! appsink drop=true max-buffers=1"
    )
    assert gray_pipeline("videotestsrc ! appsink", 160, 120) == (
        "videotestsrc ! videoconvert ! videoscale ! video/x-raw,format=GRAY8,width=160,height=120 ! "
        "appsink max-buffers=1 drop=true"  # newest kept: a daemon short of CPU never reads a queue
    )
    assert gray_pipeline("videotestsrc ! fakesink", 320, 240) is None


class StandInRequest:
    """picamera2's CompletedRequest as the adapter uses it: make_array(stream), get_metadata(), release()."""

    def __init__(self, arrays, metadata):
        self.arrays, self.metadata, self.released = arrays, metadata, False

    def make_array(self, stream):
        return self.arrays[stream]

    def get_metadata(self):
        return self.metadata

    def release(self):
        self.released = True


def test_picamera2_gives_the_lores_y_plane_at_its_sensor_time():
    w, h, stride = 32, 24, 64  # the lores stream, rows padded to the stride as the ISP writes them
    yuv = np.zeros((h * 3 // 2, stride), np.uint8)
    yuv[:h, :w] = np.arange(w * h, dtype=np.uint32).reshape(h, w) % 251
    yuv[:h, w:] = 255  # padding
    yuv[h:] = 128  # U and V
    boot = time.clock_gettime(time.CLOCK_BOOTTIME)
    req = StandInRequest({"lores": yuv}, {"SensorTimestamp": int((boot - 0.05) * 1e9)})
    g = picamera2_grab(req, 64, 48, 2, clock=lambda: 1.8e9)
    assert req.released and g.reduce == 2 and g.jpeg is None
    assert g.image.shape == (h, w) and g.image.flags["C_CONTIGUOUS"]
    assert np.array_equal(g.image, yuv[:h, :w])
    assert g.exposed_wall == pytest.approx(1.8e9 - 0.05, abs=0.01)
    cfg = picamera2_config(64, 48, 30.0, 2)
    assert cfg["lores"] == {"size": (32, 24), "format": "YUV420"} and cfg["main"]["size"] == (64, 48)
    assert "lores" not in picamera2_config(64, 48, 30.0, 1)
    with pytest.raises(FrameSourceError, match="Y plane"):
        picamera2_grab(StandInRequest({"lores": yuv[:10]}, {}), 64, 48, 2)


def test_picamera2_sensor_times_that_cannot_be_a_recent_frame_are_not_used():
    assert sensor_wall(None, 100.0, 1.8e9) is None
    assert sensor_wall(0, 100.0, 1.8e9) is None
    assert sensor_wall(int(99.5e9), 100.0, 1.8e9) == pytest.approx(1.8e9 - 0.5)
    assert sensor_wall(int(97e9), 100.0, 1.8e9) is None  # 3 s old
    assert sensor_wall(int(101e9), 100.0, 1.8e9) is None  # in the future


def test_picamera2_sensor_timestamps_that_cannot_be_this_frames_are_not_used():
    """SensorTimestamp is CLOCK_BOOTTIME in ns: missing, over 2 s old or in the future, the frame is
    stamped at its grab instead (`ThreadedCamera._stamp`)."""
    boot, wall = 5000.0, 1.8e9
    assert sensor_wall(int((boot - 0.2) * 1e9), boot, wall) == pytest.approx(wall - 0.2, abs=1e-6)
    assert sensor_wall(None, boot, wall) is None and sensor_wall(0, boot, wall) is None
    assert sensor_wall(int((boot - 2.5) * 1e9), boot, wall) is None  # stale: a queued buffer
    assert sensor_wall(int((boot + 0.1) * 1e9), boot, wall) is None  # another clock


def test_picamera2_main_stream_and_a_bad_lores_array():
    """Without reduction the main stream is taken as it is; a lores array too small for its Y plane is
    a clear error, and the request is released either way (its buffer goes back to the camera)."""
    main = np.zeros((48, 64, 3), np.uint8)
    req = StandInRequest({"main": main}, {})
    g = picamera2_grab(req, 64, 48, 1)
    assert req.released and g.image is main and g.reduce == 1 and g.exposed_wall is None
    bad = StandInRequest({"lores": np.zeros((10, 16), np.uint8)}, {"SensorTimestamp": 1})
    with pytest.raises(FrameSourceError, match=r"no 32x24 Y plane"):
        picamera2_grab(bad, 64, 48, 2)
    assert bad.released


class Deferred(ThreadedCamera):
    """Frames whose decode is left to the loop, as the MJPG sources' are: counts the decodes."""

    name = "deferred"

    def __init__(self, grab_s: float = 0.001) -> None:
        super().__init__()
        self.n = 0
        self.decoded: list[int] = []
        self.grab_s = grab_s  # between two grabs, on the wall clock

    def grab(self) -> Grab | None:
        time.sleep(self.grab_s)
        self.n += 1
        if self.n > 200:
            self._stop.wait(10)
            return None
        n = self.n

        def decode() -> NDArray[np.uint8] | None:
            self.decoded.append(n)
            return None if n == 200 else np.full((4, 4), n % 256, np.uint8)  # the last one: corrupt

        return Grab(None, b"jpeg", None, 1, decode=decode)


@pytest.mark.realtime
def test_a_busy_loop_decodes_only_the_frames_it_takes():
    """A CPU short of time spends none on the frames it drops: only the newest, taken, is decoded; one
    that does not decode is skipped and counted, not delivered."""
    got: list[Frame] = []

    async def main() -> None:
        cam = Deferred()
        cam.start(asyncio.get_running_loop(), got.append)
        for _ in range(12):
            time.sleep(0.03)  # the loop is busy: frames are replaced in the slot, undecoded
            await asyncio.sleep(0)
        await asyncio.sleep(0.3)
        cam.stop()
        assert cam.dropped > 100 and len(cam.decoded) == len(got) + cam.undecodable
        assert cam.undecodable == 1 and cam.decoded[-1] == 200

    asyncio.run(main())
    assert got and all(f.image.shape == (4, 4) for f in got)


def taken(cap_fps: float, times: list[float]) -> list[float]:
    cap = FrameRateCap(cap_fps)
    return [t for t in times if cap.take(t)]


def test_the_rate_cap_takes_frames_by_their_times_at_most_max_fps():
    t0 = 1.8e9
    at = lambda fps, n, jitter=0.0: [t0 + i / fps + (jitter if i % 2 else -jitter) for i in range(n)]  # noqa: E731
    assert len(taken(15, at(30, 300))) == 150  # every other frame of a 30 fps camera
    assert len(taken(15, at(30, 300, jitter=0.004))) == 150  # a camera's jitter does not change it
    assert len(taken(20, at(30, 300))) == 200  # two of three, on the slots' grid
    assert 148 <= len(taken(15, at(25, 250))) <= 152  # 10 s of a 25 fps camera: 15 a second
    assert taken(15, at(10, 50)) == at(10, 50)  # slower than the cap: every frame
    assert taken(0, at(30, 90)) == at(30, 90)  # 0: every frame
    kept = taken(15, at(30, 300))
    assert min(b - a for a, b in itertools.pairwise(kept)) > 0.9 / 15


def test_the_rate_cap_restarts_after_a_gap_and_a_clock_stepped_back():
    t0 = 1.8e9
    cap = FrameRateCap(15)
    assert [cap.take(t) for t in (t0, t0 + 0.033, t0 + 5.0, t0 + 5.033, t0 + 5.067)] == [
        True,
        False,
        True,  # a gap (the camera stalled): the slots start again from this frame
        False,
        True,
    ]
    # the wall clock stepped back an hour (NTP): VO is not starved until it catches up
    assert [cap.take(t) for t in (t0 - 3600.0, t0 - 3599.967, t0 - 3599.933)] == [True, False, True]


class Stamped(Deferred):
    """`Deferred` at 30 fps by the driver's stamps (a grab a millisecond apart: a loop far behind)."""

    name = "stamped"

    def grab(self) -> Grab | None:
        g = super().grab()
        return None if g is None else dataclasses.replace(g, exposed_wall=1.8e9 + self.n / 30.0)


def run_stamped(busy: bool, max_fps: float = 15.0) -> tuple[Stamped, list[Frame]]:
    """`Stamped` with `vo.max_fps` `max_fps`, its frames recorded; the loop `busy` (blocked 30 ms at a
    time, frames grabbed a millisecond apart) or free (10 ms apart: a loop that keeps up even where the
    machine's other work delays its thread by milliseconds; 2 ms apart, one frame to track was dropped
    in a run of the whole suite)."""
    got: list[Frame] = []
    cam = Stamped(grab_s=0.001 if busy else 0.01)
    cam.cap, cam.record_untracked = FrameRateCap(max_fps), True

    async def main() -> None:
        cam.start(asyncio.get_running_loop(), got.append)
        deadline = time.monotonic() + 10.0
        while cam.n < 200 and time.monotonic() < deadline:  # a loaded machine makes them slower
            if busy:
                time.sleep(0.03)  # frames to track are replaced, and what waits with them
            await asyncio.sleep(0 if busy else 0.03)
        await asyncio.sleep(0.1)
        cam.stop()

    asyncio.run(main())
    return cam, got


@pytest.mark.realtime
def test_the_rate_cap_passes_over_frames_before_their_decode_and_hands_them_on_to_record():
    """`vo.max_fps` 15 on a 30 fps camera: half the frames are never decoded, not counted as dropped,
    and handed over undecoded in time order to be recorded."""
    cam, got = run_stamped(busy=False)
    tracked = [f for f in got if f.tracked]
    untracked = [f for f in got if not f.tracked]
    assert cam.capped == 100 and cam.dropped == 0 and cam.unrecorded == 0 and cam.undecodable == 0
    assert len(cam.decoded) == len(tracked) == 100  # the odd frames, and only they, decoded
    # the even passed over; the last (200, the corrupt one) is handed on only if the last to track (199)
    # was still waiting for the loop when it came
    assert 99 <= len(untracked) <= 100
    assert all(f.image.size == 0 and f.jpeg == b"jpeg" for f in untracked)
    assert all(b.time_s > a.time_s for a, b in itertools.pairwise(got))  # in time order, for the recording


@pytest.mark.realtime
def test_a_loop_short_of_cpu_records_what_it_tracks():
    """A frame to track dropped (the loop short of CPU) takes the frames passed over that waited with it
    out of the recording too, counted: at 5 % of a core writing them held the HEARTBEAT back."""
    cam, got = run_stamped(busy=True)
    tracked = [f for f in got if f.tracked]
    untracked = [f for f in got if not f.tracked]
    assert cam.capped == 100 and cam.dropped > 20 and cam.unrecorded > 20
    assert len(tracked) + cam.dropped == 100 and len(cam.decoded) == len(tracked)
    assert 99 <= len(untracked) + cam.unrecorded <= 100
    assert all(b.time_s > a.time_s for a, b in itertools.pairwise(got))


@pytest.mark.realtime
def test_frames_passed_over_reach_the_recording_when_few_are_tracked():
    """`vo.max_fps` 1 of a 30 fps camera: the frames passed over are handed on in batches, not held
    until the next frame to track (29 of them) nor shed."""
    cam, got = run_stamped(busy=False, max_fps=1.0)
    untracked = [f for f in got if not f.tracked]
    assert cam.capped == 193 and cam.unrecorded == 0 and cam.dropped == 0
    assert len(untracked) >= 193 - UNTRACKED_BATCH
    assert all(b.time_s > a.time_s for a, b in itertools.pairwise(got))
