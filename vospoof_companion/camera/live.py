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
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.camera.frames import Frame, FrameSourceError
from vospoof_companion.cvcompat import cv2

log = logging.getLogger(__name__)

Deliver = Callable[[Frame], None]


@dataclass(frozen=True)
class Grab:
    """What a `grab()` may return instead of a bare image: the image and the camera's own JPEG of it."""

    image: Any
    jpeg: bytes | None = None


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
        self._slot: Frame | None = None
        self._slot_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # to implement
    def on_message(self, msg: Any) -> None:
        """One of `wanted_messages`, from the vehicle (called on the loop, not the camera's thread)."""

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

    def _offer(self, loop: asyncio.AbstractEventLoop, deliver: Deliver, frame: Frame) -> bool:
        """Put `frame` in the one-frame slot; a frame the loop has not taken yet is replaced (and counted
        as dropped), so the pipeline only ever gets the newest frame. False when the loop has closed."""
        with self._slot_lock:
            pending = self._slot is not None
            if pending:
                self.dropped += 1
            self._slot = frame
        if pending:
            return True  # a callback is already scheduled: it will take the newest frame

        def take() -> None:
            with self._slot_lock:
                f, self._slot = self._slot, None
            if f is not None:
                deliver(f)

        try:
            loop.call_soon_threadsafe(take)
        except RuntimeError:
            return False
        return True

    def _run(self, loop: asyncio.AbstractEventLoop, deliver: Deliver) -> None:
        backoff = 0.5
        while not self._stop.is_set() and not self.finished:
            try:
                self.open()
                self.error = ""
                backoff = 0.5
                while not self._stop.is_set():
                    got = self.grab()
                    img, jpeg = (got.image, got.jpeg) if isinstance(got, Grab) else (got, None)
                    if img is None:
                        if self.finished:
                            return
                        raise FrameSourceError(f"{self.name}: no frame")
                    t = self.clock()
                    frame = Frame(self.frames, t, img, jpeg)
                    self.frames += 1
                    self.last_frame_wall = t
                    if not self._offer(loop, deliver, frame):
                        return
            except (FrameSourceError, OSError) as e:
                self.failures += 1
                self.error = str(e)
                log.warning("camera %s: %s; reopening in %.1f s", self.name, e, backoff)
            finally:
                try:
                    self.release()
                except Exception:
                    pass
            self._stop.wait(backoff)
            backoff = min(backoff * 2, 10.0)


class OpenCvCamera(ThreadedCamera):
    """V4L2 or a GStreamer pipeline through OpenCV."""

    def __init__(self, spec: str, width: int, height: int, fps: float, **kw: Any) -> None:
        super().__init__(**kw)
        self.spec, self.width, self.height, self.fps = spec, width, height, fps
        self.name = spec
        self._cap: Any = None
        self._raw_mjpeg = False
        cv = cv2()
        if spec.startswith("gst:") and "GStreamer:                   YES" not in cv.getBuildInformation():
            raise FrameSourceError(
                f"{spec}: this OpenCV build has no GStreamer (use the system OpenCV, e.g. "
                "a venv with --system-site-packages on a Jetson)"
            )

    def open(self) -> None:
        cv = cv2()
        if self.spec.startswith("gst:"):
            cap = cv.VideoCapture(self.spec[4:], cv.CAP_GSTREAMER)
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
        if self._raw_mjpeg and img.ndim == 2 and img.shape[0] == 1:  # one row of JPEG bytes
            jpeg = img.reshape(-1).tobytes()
            decoded = cv2().imdecode(img.reshape(-1), cv2().IMREAD_COLOR)
            if decoded is None:
                raise FrameSourceError(f"{self.spec}: a frame's JPEG does not decode")
            return Grab(decoded, jpeg)
        return img

    def release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class Picamera2Camera(ThreadedCamera):
    """Raspberry Pi CSI cameras through picamera2 (only when it is importable)."""

    name = "picamera2"

    def __init__(self, width: int, height: int, fps: float, **kw: Any) -> None:
        super().__init__(**kw)
        try:
            import picamera2  # noqa: F401
        except ImportError as e:
            raise FrameSourceError(
                "picamera2: not importable (apt install python3-picamera2, and a venv with "
                "--system-site-packages)"
            ) from e
        self.width, self.height, self.fps = width, height, fps
        self._cam: Any = None

    def open(self) -> None:
        from picamera2 import Picamera2

        cam = Picamera2()
        cam.configure(
            cam.create_video_configuration(
                main={"size": (self.width, self.height), "format": "RGB888"},
                controls={"FrameRate": self.fps},
                buffer_count=2,
            )
        )
        cam.start()
        self._cam = cam

    def grab(self) -> Any:
        return self._cam.capture_array("main")

    def release(self) -> None:
        if self._cam is not None:
            self._cam.stop()
            self._cam.close()
            self._cam = None


class PacedFileCamera(ThreadedCamera):
    """A video file played as if live: frame i is delivered at open + (t_i - t_0) / speed."""

    def __init__(
        self, path: str | Path, speed: float = 1.0, start_wall: float | None = None, **kw: Any
    ) -> None:
        super().__init__(**kw)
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
            self._src = VideoFileSource(self.path)
            self._it = self._src.frames()
            self._start = self.start_wall if self.start_wall is not None else self.clock()

    def grab(self) -> Any:
        try:
            f = next(self._it)
        except StopIteration:
            self._done = True
            return None
        if self._t0 is None:
            self._t0 = f.time_s
        due = self._start + (f.time_s - self._t0) / self.speed
        wait = due - self.clock()
        if wait > 0:
            self._stop.wait(wait)
        return Grab(f.image, f.jpeg)

    def release(self) -> None:
        if self._done and self._src is not None:
            self._src.close()
