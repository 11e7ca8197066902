"""Live camera sources for the daemon. Each runs its blocking device on a worker thread that hands
frames to asyncio (`deliver(frame)` on the loop), stamped with the wall clock at capture; only the latest
frame is kept, so nothing reaching the pipeline is stale. A source that stops delivering is reopened
with backoff by its thread, and says so.

Sources (`camera.source`): `v4l2:/dev/video0` (OpenCV V4L2: MJPG, size, fps and BUFFERSIZE=1 set and read
back), `gst:PIPELINE` (OpenCV with GStreamer, checked at start-up), `picamera2` (Raspberry Pi CSI
cameras, when the library is importable) and `file:PATH` (a video paced at its frame times, from the
moment the source opens). The synthetic camera of SITL benches (`sim/live_camera.py`) is one too; the
daemon picks the source (`daemon/cameras.py`).
"""

from __future__ import annotations

import asyncio
import dataclasses
import functools
import logging
import re
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.camera.files import VideoFileSource, decode_jpeg
from vospoof_companion.camera.frames import Frame, FrameRateCap, FrameSourceError
from vospoof_companion.cvcompat import cv2

log = logging.getLogger(__name__)

Deliver = Callable[[Frame], None]


@dataclass(frozen=True)
class Grab:
    """What a `grab()` may return instead of a bare image: the image, the camera's own JPEG of it, and
    when it was exposed on the wall clock, from the driver's own time stamp (V4L2's buffer time,
    GStreamer's PTS, picamera2's SensorTimestamp) where it has one."""

    image: Any
    jpeg: bytes | None = None
    exposed_wall: float | None = None
    reduce: int = 1  # the image is grey at 1/reduce of the camera's size (`Frame.reduce`)
    # the image not decoded yet (`image` None): decoded only if the loop takes this frame, so a frame
    # replaced by a newer one while the loop was busy (a CPU short of time) costs no decode
    decode: Callable[[], Any] | None = None

    @property
    def ended(self) -> bool:
        """No frame at all: the source has nothing (a file played out)."""
        return self.image is None and self.decode is None

    def decoded(self) -> Any:
        """The image, decoded now if it was deferred; None for a JPEG that does not decode."""
        return self.decode() if self.image is None and self.decode is not None else self.image


NOT_DECODED: NDArray[np.uint8] = np.zeros((0, 0), np.uint8)  # a frame's image until it is decoded


# frames passed over by the cap wait, to be recorded, for the next frame the loop takes, or until this
# many wait (a cap far below the camera's rate: 1 of 100 fps); a loop that has not come for UNTRACKED_QUEUE
# of them sheds the oldest (`unrecorded`), as it does with them when a frame to track is dropped
UNTRACKED_BATCH = 30
UNTRACKED_QUEUE = 60
BURST_FRACTION = 0.25  # frames grabbed closer together than this part of the frame period: a burst


class ThreadedCamera:
    """Base: `grab()` (blocking, on the worker thread) returns an image or None; `open()`/`release()`.

    A camera that needs telemetry (the synthetic one renders along SIMSTATE) names it in
    `wanted_messages` (message name -> rate to request, Hz) and is handed those messages on the loop by
    `on_message`."""

    name = "camera"
    wanted_messages: Mapping[str, float] = {}

    def __init__(self, clock: Callable[[], float] = time.time) -> None:
        self.clock = clock
        self.frames = 0
        self.failures = 0
        self.last_frame_wall: float | None = None
        self.error = ""
        self.dropped = 0  # frames replaced before the loop took them (the loop was busy)
        self.cap = FrameRateCap(0.0)  # the frames VO tracks (`vo.max_fps`), chosen before any decode
        self.capped = 0  # frames the cap passed over (not a fault: VO needs no more)
        self.record_untracked = False  # those go to the loop too (undecoded), to be recorded
        self.unrecorded = 0  # of those, shed because the loop fell behind (a frame to track dropped)
        self.undecodable = 0  # frames whose JPEG did not decode (skipped)
        self.uncertain = 0  # frames whose exposure time is unknown (a burst without driver stamps)
        self.fps = 0.0  # the frame rate asked for (0: unknown, no burst detection)
        self._last_grab: float | None = None
        # what the loop has not taken yet, in time order: frames passed over (to record) and at most
        # one to track, the newest, with its decode
        self._slot: list[tuple[Frame, Callable[[], Any] | None]] = []
        self._scheduled = False  # a callback is scheduled to take the slot
        self._slot_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # to implement
    def on_message(self, msg: Any, rx_s: float | None = None) -> None:
        """One of `wanted_messages`, from the vehicle, received at `rx_s` on the wall clock (called on the
        loop, maybe later, not the camera's thread)."""

    def open(self) -> None: ...

    def grab(self) -> Any: ...

    def release(self) -> None: ...

    # the thread
    def start(self, loop: asyncio.AbstractEventLoop, deliver: Deliver) -> None:
        self._thread = threading.Thread(
            target=self._run, args=(loop, deliver), name=f"camera-{self.name}", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)

    @property
    def finished(self) -> bool:
        """A file source that has played to its end."""
        return False

    @property
    def alive(self) -> bool:
        """The grabbing thread runs (it ends only when stopped or at the end of a file)."""
        return self._thread is not None and self._thread.is_alive()

    def _offer(
        self,
        loop: asyncio.AbstractEventLoop,
        deliver: Deliver,
        frame: Frame,
        decode: Callable[[], Any] | None = None,
    ) -> bool:
        """Put `frame` in the slot; a frame to track the loop has not taken yet is replaced (and counted
        as dropped), so the pipeline only ever gets the newest frame, and only that one is decoded
        (`decode`, on the loop as it takes it). A frame not to track (`Frame.tracked` False: the cap
        passed over it) waits, undecoded, for the next one the loop takes, and is handed over before
        it, in time order, to be recorded, unless the loop falls behind: a loop short of CPU records
        what it tracks, as before the cap (at 5 % of a core the frames passed over, written too, held
        the HEARTBEAT back). False when the loop has closed."""
        with self._slot_lock:
            if frame.tracked:
                if any(f.tracked for f, _ in self._slot):  # the loop is short of CPU: the frames
                    self.dropped += 1  # waiting go, those to record too
                    self.unrecorded += sum(not f.tracked for f, _ in self._slot)
                    self._slot = []
            elif self._scheduled and len(self._slot) >= UNTRACKED_QUEUE:  # the loop has not come for them
                oldest = next(i for i, (f, _) in enumerate(self._slot) if not f.tracked)
                del self._slot[oldest]
                self.unrecorded += 1
            self._slot.append((frame, decode))
            # a frame to track is taken at once; frames only to record wait for one, or for a batch of
            # them (a cap far below the camera's rate)
            wake = not self._scheduled and (frame.tracked or len(self._slot) >= UNTRACKED_BATCH)
            self._scheduled = self._scheduled or wake
        if not wake:
            return True  # a callback is already scheduled (or not needed yet)

        def take() -> None:
            with self._slot_lock:
                taken, self._slot, self._scheduled = self._slot, [], False
            for f, dec in taken:
                if f.tracked and dec is not None:
                    image = dec()
                    if image is None:
                        self.undecodable += 1
                        log.warning("camera %s: a frame's JPEG does not decode; skipped", self.name)
                        continue
                    f = dataclasses.replace(f, image=image)
                deliver(f)

        try:
            loop.call_soon_threadsafe(take)
        except RuntimeError:
            return False
        return True

    def _stamp(self, g: Grab) -> Frame:
        """The frame at its exposure time where the driver says it; else at the grab, which is uncertain
        when frames come in a burst (queued after a stall: their exposures were a frame period apart)."""
        now = self.clock()
        grabbed_after = None if self._last_grab is None else now - self._last_grab
        self._last_grab = now
        image = NOT_DECODED if g.image is None else g.image
        if g.exposed_wall is not None:
            return Frame(self.frames, g.exposed_wall, image, g.jpeg, reduce=g.reduce)
        burst = self.fps > 0 and grabbed_after is not None and grabbed_after < BURST_FRACTION / self.fps
        if burst:
            self.uncertain += 1
        return Frame(self.frames, now, image, g.jpeg, time_uncertain=burst, reduce=g.reduce)

    def _run(self, loop: asyncio.AbstractEventLoop, deliver: Deliver) -> None:
        backoff = 0.5
        while not self._stop.is_set() and not self.finished:
            try:
                self.open()
                self.error = ""
                backoff = 0.5
                while not self._stop.is_set():
                    got = self.grab()
                    g = got if isinstance(got, Grab) else Grab(got)
                    if g.ended:
                        if self.finished:
                            return
                        raise FrameSourceError(f"{self.name}: no frame")
                    frame = self._stamp(g)
                    self.frames += 1
                    self.last_frame_wall = self.clock()
                    if not self.cap.take(frame.time_s):
                        self.capped += 1
                        if not self.record_untracked:
                            continue
                        frame = dataclasses.replace(frame, tracked=False)
                    if not self._offer(loop, deliver, frame, g.decode):
                        return
            except Exception as e:  # a driver's RuntimeError or cv2.error too: never a dead thread
                self.failures += 1
                self.error = (
                    str(e) if isinstance(e, (FrameSourceError, OSError)) else f"{type(e).__name__}: {e}"
                )
                log.warning("camera %s: %s; reopening in %.1f s", self.name, self.error, backoff)
            finally:
                try:
                    self.release()
                except Exception:
                    pass
            self._stop.wait(backoff)
            backoff = min(backoff * 2, 10.0)


class OpenCvCamera(ThreadedCamera):
    """V4L2 or a GStreamer pipeline through OpenCV. `reduce` > 1: frames grey at 1/reduce of the size,
    what VO uses (`files.decode_reduction`): V4L2's MJPG decoded straight at that size, a GStreamer
    pipeline asked for GRAY8 at that size before its appsink."""

    def __init__(self, spec: str, width: int, height: int, fps: float, reduce: int = 1, **kw: Any) -> None:
        super().__init__(**kw)
        self.spec, self.width, self.height, self.fps, self.reduce = spec, width, height, fps, reduce
        self.name = spec
        self._pts_base: float | None = None  # GStreamer: wall time of position 0
        self._last_pts: float | None = None
        self._cap: Any = None
        self._raw_mjpeg = False
        if spec.startswith("gst:") and not has_gstreamer():
            raise FrameSourceError(
                f"{spec}: this OpenCV build has no GStreamer (use the system OpenCV, e.g. "
                "a venv with --system-site-packages on a Jetson)"
            )

    def open(self) -> None:
        cv = cv2()
        if self.spec.startswith("gst:"):
            pipeline = gray_pipeline(self.spec[4:], self.width // self.reduce, self.height // self.reduce)
            if pipeline is None or self.reduce == 1:
                self.reduce, pipeline = 1, self.spec[4:]  # no appsink at its end: taken as it is
            cap = cv.VideoCapture(pipeline, cv.CAP_GSTREAMER)
        else:
            device = self.spec.split(":", 1)[1]
            cap = cv.VideoCapture(int(device) if device.isdigit() else device, cv.CAP_V4L2)
            cap.set(cv.CAP_PROP_FOURCC, cv.VideoWriter_fourcc(*"MJPG"))
            cap.set(cv.CAP_PROP_FRAME_WIDTH, self.width)
            cap.set(cv.CAP_PROP_FRAME_HEIGHT, self.height)
            cap.set(cv.CAP_PROP_FPS, self.fps)
            cap.set(cv.CAP_PROP_BUFFERSIZE, 1)
            # the camera's MJPG as it is (recorded without re-encoding), decoded here by libjpeg
            self._raw_mjpeg = bool(cap.set(cv.CAP_PROP_CONVERT_RGB, 0))
        if not cap.isOpened():
            raise FrameSourceError(f"{self.spec}: cannot open")
        got = (
            int(cap.get(cv.CAP_PROP_FRAME_WIDTH)),
            int(cap.get(cv.CAP_PROP_FRAME_HEIGHT)),
            cap.get(cv.CAP_PROP_FPS),
        )
        log.info(
            "camera %s opened: %dx%d at %.1f fps (asked %dx%d at %.1f)",
            self.spec,
            *got,
            self.width,
            self.height,
            self.fps,
        )
        self._cap = cap

    def grab(self) -> Any:
        ok, img = self._cap.read()
        if not ok:
            return None
        exposed = self._exposure()
        if self._raw_mjpeg and img.ndim == 2 and img.shape[0] == 1:  # one row of JPEG bytes
            jpeg, reduce = img.reshape(-1).tobytes(), self.reduce
            return Grab(None, jpeg, exposed, reduce, decode=functools.partial(decode_jpeg, img, reduce))
        gray = self.spec.startswith("gst:") and self.reduce > 1
        return Grab(img, None, exposed, self.reduce if gray else 1)

    def _exposure(self) -> float | None:
        """The driver's time stamp of the frame on the wall clock: V4L2's buffer time is CLOCK_MONOTONIC;
        GStreamer's is the pipeline's position as OpenCV reads it (not the buffer's PTS: the running
        time of a live pipeline, the newest buffer in the appsink of one that does not sync), counted
        from the pipeline's start and anchored at the first frame. None when the driver gives none, or
        one that cannot be this recent frame's."""
        ms = float(self._cap.get(cv2().CAP_PROP_POS_MSEC) or 0.0)
        if ms <= 0:
            return None
        if self.spec.startswith("gst:"):
            if self._pts_base is None:
                self._pts_base = self.clock() - ms / 1000.0
            t = self._pts_base + ms / 1000.0
            if self._last_pts is not None and t <= self._last_pts:
                return None  # the position did not move on: a frame queued behind this one holds it
            self._last_pts = t
            return t
        age = time.monotonic() - ms / 1000.0
        return self.clock() - age if 0.0 <= age < 2.0 else None

    def release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def has_gstreamer() -> bool:
    """This OpenCV build reads GStreamer pipelines (pip's wheels do not; Debian's and a Jetson's do)."""
    return re.search(r"GStreamer:\s+YES", cv2().getBuildInformation()) is not None


def gray_pipeline(pipeline: str, width: int, height: int) -> str | None:
    """A GStreamer pipeline ending in `appsink`, with a conversion to GRAY8 at width x height before
    it (done in GStreamer, where a Jetson's `nvvidconv` would do it in hardware) and the appsink keeping
    only the newest frame (`max-buffers=1 drop=true`, unless the pipeline sets them); None when it does
    not end in an appsink."""
    head, sep, sink = pipeline.rpartition("!")
    sink = sink.strip()
    if not sep or not sink.startswith("appsink"):
        return None
    caps = f"video/x-raw,format=GRAY8,width={width},height={height}"
    # a daemon short of CPU takes the newest frame; appsink would queue every one it is too slow for
    for prop, default in (("max-buffers", "1"), ("drop", "true")):
        if f"{prop}=" not in sink:
            sink += f" {prop}={default}"
    return f"{head.rstrip()} ! videoconvert ! videoscale ! {caps} ! {sink}"


class Picamera2Camera(ThreadedCamera):
    """Raspberry Pi CSI cameras through picamera2 (only when it is importable). With `reduce` > 1 the
    frames are the lores stream's Y plane (YUV420: the grey image, scaled by the ISP at no CPU cost)
    at 1/reduce of the size; else the main stream in full colour. The conversions are `y_plane` and
    `sensor_wall`, tested with a stand-in of picamera2's request (it cannot be installed off a Pi)."""

    name = "picamera2"

    def __init__(self, width: int, height: int, fps: float, reduce: int = 1, **kw: Any) -> None:
        super().__init__(**kw)
        try:
            import picamera2  # noqa: F401
        except ImportError as e:
            raise FrameSourceError(
                "picamera2: not importable (apt install python3-picamera2, and a venv with "
                "--system-site-packages)"
            ) from e
        self.width, self.height, self.fps, self.reduce = width, height, fps, reduce
        self._cam: Any = None

    def open(self) -> None:
        from picamera2 import Picamera2

        cam = Picamera2()
        cam.configure(
            cam.create_video_configuration(**picamera2_config(self.width, self.height, self.fps, self.reduce))
        )
        cam.start()
        self._cam = cam

    def grab(self) -> Any:
        return picamera2_grab(self._cam.capture_request(), self.width, self.height, self.reduce, self.clock)

    def release(self) -> None:
        if self._cam is not None:
            self._cam.stop()
            self._cam.close()
            self._cam = None


def picamera2_config(width: int, height: int, fps: float, reduce: int) -> dict[str, Any]:
    """`create_video_configuration`'s arguments: the main stream at the camera's size, and with
    `reduce` > 1 a lores stream in YUV420 at 1/reduce of it, which is what is read."""
    config: dict[str, Any] = {
        "main": {"size": (width, height), "format": "RGB888"},
        "controls": {"FrameRate": fps},
        "buffer_count": 2,
    }
    if reduce > 1:
        config["lores"] = {"size": (width // reduce, height // reduce), "format": "YUV420"}
    return config


def picamera2_grab(
    request: Any, width: int, height: int, reduce: int, clock: Callable[[], float] = time.time
) -> Grab:
    """One picamera2 request as a `Grab`: the lores Y plane (`reduce` > 1) or the main image, at its
    sensor time on the wall clock; the request is released whatever happens."""
    try:
        if reduce > 1:
            image = y_plane(request.make_array("lores"), width // reduce, height // reduce)
        else:
            image = request.make_array("main")
        ns = request.get_metadata().get("SensorTimestamp")  # CLOCK_BOOTTIME, nanoseconds
    finally:
        request.release()
    return Grab(image, None, sensor_wall(ns, time.clock_gettime(time.CLOCK_BOOTTIME), clock()), reduce)


def y_plane(yuv420: Any, width: int, height: int) -> Any:
    """The grey image in a YUV420 array as picamera2 makes it: (height * 3 / 2, stride) bytes, the Y
    plane in the first `height` rows, each row padded to the stride; a copy, so the buffer can go."""
    rows = np.asarray(yuv420)
    if rows.ndim != 2 or rows.shape[0] < height or rows.shape[1] < width:
        raise FrameSourceError(
            f"picamera2: a lores array of shape {rows.shape} has no {width}x{height} Y plane"
        )
    return np.ascontiguousarray(rows[:height, :width], dtype=np.uint8)


def sensor_wall(sensor_ns: int | None, boottime_s: float, wall_s: float) -> float | None:
    """picamera2's SensorTimestamp (CLOCK_BOOTTIME, ns) on the wall clock, given both clocks now; None
    when there is none, or one that cannot be a recent frame's (over 2 s old, or in the future)."""
    if not sensor_ns:
        return None
    age = boottime_s - sensor_ns / 1e9
    return wall_s - age if 0.0 <= age < 2.0 else None


PAUSE_STEP_S = 0.1  # a pause looks at its stop flag this often


def pause(stop: threading.Event, seconds: float) -> None:
    """Sleep `seconds`, or until `stop` is set (seen within PAUSE_STEP_S). `time.sleep` rather than
    `stop.wait`: a timed `Event.wait` takes a condition and two locks, about twice the CPU of a sleep
    per wake-up (120 against 65 us on the project's 2-core machine), and a paced file camera wakes
    30 times a second (`docs/daemon.md`, Figures)."""
    end = time.monotonic() + seconds
    while not stop.is_set():
        left = end - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, PAUSE_STEP_S))


class PacedFileCamera(ThreadedCamera):
    """A video file played as if live: frame i is delivered at open + (t_i - t_0) / speed."""

    def __init__(
        self,
        path: str | Path,
        speed: float = 1.0,
        start_wall: float | None = None,
        reduce: int = 1,
        **kw: Any,
    ) -> None:
        super().__init__(**kw)
        self.reduce = reduce  # decoded grey at 1/reduce of the size (`files.decode_reduction`)
        self.start_wall = start_wall  # when the first frame is due (default: when the source opens)
        self.path = Path(path)
        self.name = f"file:{self.path}"
        self.speed = speed
        self._src: VideoFileSource | None = None
        self._it: Any = None
        self._t0: float | None = None
        self._start = 0.0
        self._done = False
        VideoFileSource(self.path).close()  # fail now, at start-up, on a missing file or times CSV

    @property
    def finished(self) -> bool:
        return self._done

    def open(self) -> None:
        if self._src is None:
            self._src = VideoFileSource(self.path, reduce=self.reduce)
            self._it = self._src.frames_deferred()
            self._start = self.start_wall if self.start_wall is not None else self.clock()

    def grab(self) -> Any:
        try:
            f, decode = next(self._it)
        except StopIteration:
            self._done = True
            return None
        if self._t0 is None:
            self._t0 = f.time_s
        due = self._start + (f.time_s - self._t0) / self.speed
        wait = due - self.clock()
        if wait > 0:
            pause(self._stop, wait)
        # exposed when due, however late the grab (a loaded CPU); decoded only if the loop takes it
        return Grab(None if decode else f.image, f.jpeg, due, f.reduce, decode=decode)

    def release(self) -> None:
        if self._done and self._src is not None:
            self._src.close()
