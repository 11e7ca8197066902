"""What the daemon records of a flight, so that it can be brought home, replayed and calibrated from.

One directory per run under `record.dir`, named `run-NNNNNN-YYYYmmdd-HHMMSS` (NNNNNN counts up, so the
order of runs is known even on a companion without a real-time clock, whose date may repeat):

- `run.json`: what the run is (the software, when it started, the camera, the vehicle);
- `config.yaml`: the resolved configuration it ran with, its secrets replaced by a note that one was
  set (`redacted`): the directory is what operators copy home, share and audit;
- `flight.tlog`: every MAVLink message received and sent, stamped on the companion's clock;
- `video-NNNN.avi` + `video-NNNN.times.csv`: the camera, in segments of `record.segment_s`; MJPG as the
  camera delivered it (no re-encoding), or encoded (JPEG) for cameras that deliver images, before the
  pipeline sees them (`as_recorded`: live judges the decoded JPEG, exactly what a replay decodes). The
  times CSV has the companion's capture time and the autopilot boot time it maps to at that moment;
- `windows.csv`, `events.jsonl`: the live verdicts, as replay writes them.

Files are written on a thread of their own, so a slow card never stalls the loop; the tlog and the
times are flushed every second and fsynced at each segment and at the end, so a crash or a power cut
loses at most a second. A segment ends after `record.segment_s` or before its AVI would pass
`MAX_FILE_BYTES`, whichever comes first. The quota (`record.max_mb`; unset: half the card) deletes the
oldest runs first, and `record.min_free_mb` is kept free on the card, checked every `FREE_CHECK_S`. A
full or read-only disk, or any failure of the writer, stops the recording, which is said once
(`on_failure`); detection goes on regardless.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import os
import queue
import shutil
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from vospoof_companion import __version__
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.mjpeg_avi import MjpegAviWriter
from vospoof_companion.config.sections import RecordSettings
from vospoof_companion.cvcompat import cv2
from vospoof_companion.detection.types import WindowResult
from vospoof_companion.mavlink.tlog import TlogWriter
from vospoof_companion.outputs.files import EventsJsonl, WindowsCsv
from vospoof_companion.pipeline.events import Event

log = logging.getLogger(__name__)

MANIFEST = "run.json"
TLOG = "flight.tlog"
# `tracked` 0: a frame VO passed over live (`vo.max_fps`), which a replay of the run passes over too
TIMES_HEADER = ["frame", "time_unix_s", "autopilot_boot_s", "tracked"]
FLUSH_S = 1.0
FREE_CHECK_S = 10.0  # how often the card's free space is checked against record.min_free_mb
CARD_SHARE = 0.5  # record.max_mb unset: the recordings may use this share of the card
QUEUE_ITEMS = 2000  # ~1 min of telemetry, or seconds of video, before anything is shed
# the writer takes what is queued every this often, all of it, instead of waking for each frame and message
# (~60 a second at 30 fps, each timed wake-up of a queue ~120 us of CPU on the project's machine)
WRITER_NAP_S = 0.1
DIR_MODE, FILE_MODE = 0o750, 0o640
# Keys whose value is a secret (key material): a run records that one was set, never the value.
SECRET_KEYS = frozenset({"signing_passphrase"})
SECRET_SET = "<set; not recorded>"


@dataclass
class RecordStats:
    messages: int = 0
    frames: int = 0
    shed: int = 0  # items dropped because the writer fell behind
    deleted_runs: int = 0
    failure: str = ""


def run_dirs(root: Path) -> list[Path]:
    """The recorded runs under `root`, oldest first (by their sequence number, not the clock)."""
    runs = [p for p in root.glob("run-*") if (p / MANIFEST).is_file()]
    return sorted(runs, key=lambda p: p.name)


def redacted(config: dict[str, Any]) -> dict[str, Any]:
    """The config with every secret's value replaced by `SECRET_SET` (an empty one stays empty, so the
    record still says whether a secret was in use); a copy, the daemon's own config is untouched."""
    out: dict[str, Any] = {}
    for key, value in config.items():
        if isinstance(value, dict):
            out[key] = redacted(value)
        elif key in SECRET_KEYS and value:
            out[key] = SECRET_SET
        else:
            out[key] = value
    return out


class Recorder:
    def __init__(
        self,
        settings: RecordSettings,
        config: dict[str, Any],
        identity: tuple[int, int],
        camera: tuple[str, int, int, float],
        on_failure: Callable[[str], None],
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.s = settings
        self.config = config
        self.identity = identity  # (system id, component id) of the tlog's own packets
        self.camera = camera  # (name, width, height, fps)
        self.on_failure = on_failure
        self.clock = clock
        self.stats = RecordStats()
        self.run_dir: Path | None = None
        self._q: queue.Queue[tuple[str, Any]] = queue.Queue(QUEUE_ITEMS)
        self._thread: threading.Thread | None = None
        self._frames_seen = 0

    # -- called on the loop -------------------------------------------------------------------------

    def start(self) -> Path | None:
        if not self.s.enabled or not self.s.dir:
            return None
        try:
            self.run_dir = self._make_run_dir(Path(self.s.dir))
            self._write_small_files()
        except Exception as e:  # a full or read-only card, or anything else: said once
            self._failed(f"cannot record in {self.s.dir}: {_why(e)}")
            return None
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()
        log.info("recording this run to %s", self.run_dir)
        return self.run_dir

    def message(self, time_s: float, packet: bytes) -> None:
        self._put("msg", (time_s, packet))

    def as_recorded(self, f: Frame) -> Frame:
        """The frame as its recording replays: a camera's own JPEG as it came; an image (the synthetic
        camera, picamera2, GStreamer) encoded here and decoded back, so that the pipeline judges live
        what replay will judge (quality-90 JPEG is not the raw image: replays of synthetic-camera runs
        declared 0.2-1.3 s apart from the live run). Unchanged when every frame's video is not recorded."""
        if f.jpeg is not None or not (self.s.enabled and self.s.video and self.s.every_n <= 1):
            return f
        jpeg = _encode(f.image)
        grey = f.image.ndim == 2  # delivered grey at VO's working size (picamera2, GStreamer)
        flag = cv2().IMREAD_GRAYSCALE if grey else cv2().IMREAD_COLOR
        image = cv2().imdecode(np.frombuffer(jpeg, np.uint8), flag)
        return dataclasses.replace(f, image=image, jpeg=jpeg)

    def frame(self, f: Frame, autopilot_boot_s: float | None) -> None:
        self._frames_seen += 1
        if self.s.video and (self._frames_seen - 1) % max(1, self.s.every_n) == 0:
            self._put("frame", (f, autopilot_boot_s))

    def outputs(self, windows: Iterable[WindowResult], events: Iterable[Event]) -> None:
        w, e = list(windows), list(events)
        if w or e:
            self._put("out", (w, e))

    def close(self) -> None:
        if self._thread is not None:
            self._q.put(("stop", None))
            self._thread.join(timeout=10.0)
            self._thread = None

    @property
    def active(self) -> bool:
        return self._thread is not None and not self.stats.failure

    def _put(self, kind: str, item: Any) -> None:
        if not self.active:
            return
        try:
            self._q.put_nowait((kind, item))
        except queue.Full:
            self.stats.shed += 1

    def _failed(self, why: str) -> None:
        if not self.stats.failure:
            self.stats.failure = why
            log.error("recording stopped: %s (detection goes on)", why)
            self.on_failure(why)

    # -- the run directory --------------------------------------------------------------------------

    def _make_run_dir(self, root: Path) -> Path:
        root.mkdir(parents=True, exist_ok=True)
        os.chmod(root, DIR_MODE)
        existing = [int(p.name.split("-")[1]) for p in root.glob("run-*") if p.name.split("-")[1].isdigit()]
        seq = max(existing, default=0) + 1
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(self.clock()))
        while True:
            path = root / f"run-{seq:06d}-{stamp}"
            try:
                path.mkdir(mode=DIR_MODE)  # never an existing run: two starts in one second differ
                return path
            except FileExistsError:
                seq += 1

    def _write_small_files(self) -> None:
        assert self.run_dir is not None
        name, width, height, fps = self.camera
        manifest = {
            "software": f"vospoof-companion {__version__}",
            "started_unix_s": round(self.clock(), 3),
            "camera": {"source": name, "width": width, "height": height, "fps": fps},
            "every_n": self.s.every_n,
            "tlog": TLOG,
            "video": "video-*.avi" if self.s.video else None,
        }
        self._write_text(MANIFEST, json.dumps(manifest, indent=2) + "\n")
        self._write_text("config.yaml", yaml.safe_dump(redacted(self.config), sort_keys=False))

    def _write_text(self, name: str, text: str) -> None:
        assert self.run_dir is not None
        path = self.run_dir / name
        path.write_text(text)
        os.chmod(path, FILE_MODE)

    def quota_mb(self) -> float:
        """record.max_mb, or where it is not set CARD_SHARE of the card the runs are on (0: none)."""
        if self.s.max_mb is not None:
            return self.s.max_mb
        assert self.run_dir is not None
        return CARD_SHARE * shutil.disk_usage(self.run_dir).total / 1e6

    def _enforce_quota(self) -> None:
        if self.run_dir is None:
            return
        quota = self.quota_mb()
        if quota <= 0:
            return
        runs = run_dirs(self.run_dir.parent)
        sizes = {r: sum(f.stat().st_size for f in r.iterdir() if f.is_file()) for r in runs}
        total = sum(sizes.values())
        for r in runs:
            if total <= quota * 1e6:
                return
            if r == self.run_dir:
                raise _QuotaFull(f"this run alone is over the recording quota ({quota:g} MB)")
            shutil.rmtree(r, ignore_errors=True)
            total -= sizes[r]
            self.stats.deleted_runs += 1
            log.warning("recording quota (%g MB): deleted the oldest run %s", quota, r.name)

    def _check_free(self) -> None:
        """record.min_free_mb stays free on the card while recording: the oldest runs go first, then
        this recording stops (the card is the companion's too)."""
        if self.s.min_free_mb <= 0 or self.run_dir is None:
            return
        for r in run_dirs(self.run_dir.parent):
            free_mb = shutil.disk_usage(self.run_dir).free / 1e6
            if free_mb >= self.s.min_free_mb:
                return
            if r == self.run_dir:
                break
            shutil.rmtree(r, ignore_errors=True)
            self.stats.deleted_runs += 1
            log.warning("%.0f MB free, below record.min_free_mb: deleted the oldest run %s", free_mb, r.name)
        free_mb = shutil.disk_usage(self.run_dir).free / 1e6
        if free_mb < self.s.min_free_mb:
            raise _QuotaFull(
                f"{free_mb:.0f} MB free on the card, below record.min_free_mb ({self.s.min_free_mb:g})"
            )

    # -- the writer thread --------------------------------------------------------------------------

    def _run(self) -> None:
        w = _Writers(self)
        try:
            self._enforce_quota()
            self._check_free()
            w.open()
            next_flush = time.monotonic() + FLUSH_S
            next_free = time.monotonic() + FREE_CHECK_S
            stop = False
            while not stop:
                for kind, item in take_queued(self._q, WRITER_NAP_S):
                    stop = stop or kind == "stop"
                    if not stop:
                        w.handle(kind, item)
                if time.monotonic() >= next_flush:
                    w.flush()
                    next_flush = time.monotonic() + FLUSH_S
                if time.monotonic() >= next_free or w.written > self.s.min_free_mb * 1e6 / 4:
                    self._check_free()  # often enough that a quarter of the reserve is the most used
                    next_free, w.written = time.monotonic() + FREE_CHECK_S, 0
            w.close(sync=True)
        except Exception as e:  # a full card, or anything else: said once, and detection goes on
            w.close(sync=False)
            self._failed(_why(e))


def take_queued(q: queue.Queue[tuple[str, Any]], nap_s: float) -> list[tuple[str, Any]]:
    """Everything `q` holds now; when it holds nothing, nothing, after a nap of `nap_s`: a writer that
    calls this in a loop wakes about 1/nap_s times a second, however many items come (`WRITER_NAP_S`)."""
    items: list[tuple[str, Any]] = []
    try:
        while True:
            items.append(q.get_nowait())
    except queue.Empty:
        pass
    if not items:
        time.sleep(nap_s)
    return items


class _QuotaFull(Exception):
    pass


def _why(e: Exception) -> str:
    if isinstance(e, _QuotaFull):
        return str(e.args[0])
    if isinstance(e, OSError) and e.strerror:
        return f"{e.strerror} ({e.filename or ''})"
    return f"{type(e).__name__}: {e}"  # a bug in the writer: said, never a silent thread's end


class _Writers:
    """The open files of a run (only the writer thread touches them)."""

    def __init__(self, r: Recorder) -> None:
        self.r = r
        self.tlog: TlogWriter | None = None
        self.windows: WindowsCsv | None = None
        self.events: EventsJsonl | None = None
        self.video: MjpegAviWriter | None = None
        self.times: TextIO | None = None
        self.times_csv: Any = None
        self.segment = -1
        self.segment_start = 0.0
        self.segment_frames = 0
        self.written = 0  # bytes since the free space was last checked

    def open(self) -> None:
        d = self.r.run_dir
        assert d is not None
        sysid, compid = self.r.identity
        self.tlog = TlogWriter(d / TLOG, sysid, compid)
        self.windows = WindowsCsv(d / "windows.csv")
        self.events = EventsJsonl(d / "events.jsonl")
        for name in (TLOG, "windows.csv", "events.jsonl"):
            os.chmod(d / name, FILE_MODE)

    def handle(self, kind: str, item: Any) -> None:
        if kind == "msg" and self.tlog is not None:
            self.tlog.write_raw(*item)
            self.written += 8 + len(item[1])
            self.r.stats.messages += 1
        elif kind == "frame":
            self._frame(*item)
        elif kind == "out" and self.windows is not None and self.events is not None:
            self.windows.write(item[0])
            self.events.write(item[1])

    def _frame(self, f: Frame, boot_s: float | None) -> None:
        jpeg = f.jpeg if f.jpeg is not None else _encode(f.image)
        if (
            self.video is None
            or f.time_s - self.segment_start >= self.r.s.segment_s
            or not self.video.room_for(len(jpeg))  # a new segment before the AVI's 32-bit sizes end
        ):
            self._next_segment(f)
        assert self.video is not None and self.times_csv is not None
        self.video.write(jpeg)
        self.written += len(jpeg) + 40
        self.times_csv.writerow(
            [
                self.segment_frames,
                f"{f.time_s:.6f}",
                "" if boot_s is None else f"{boot_s:.6f}",
                int(f.tracked),
            ]
        )
        self.segment_frames += 1
        self.r.stats.frames += 1

    def _next_segment(self, f: Frame) -> None:
        self._close_segment(sync=True)
        self.r._enforce_quota()
        d = self.r.run_dir
        assert d is not None
        self.segment += 1
        _, width, height, fps = self.r.camera
        if f.jpeg is None:  # encoded here, at the size it came (grey at 1/reduce: `Frame.reduce`)
            height, width = f.image.shape[:2]
        else:  # the JPEG's own size: the camera's, or the image's where `as_recorded` encoded it
            height, width = _jpeg_size(f.jpeg, (height, width))
        stem = f"video-{self.segment:04d}"
        self.video = MjpegAviWriter(d / f"{stem}.avi", width, height, fps, self.r.s.max_segment_bytes)
        self.times = (d / f"{stem}.times.csv").open("w", newline="")
        self.times_csv = csv.writer(self.times)
        self.times_csv.writerow(TIMES_HEADER)
        for name in (f"{stem}.avi", f"{stem}.times.csv"):
            os.chmod(d / name, FILE_MODE)
        self.segment_start, self.segment_frames = f.time_s, 0

    def flush(self) -> None:
        for f in (self.tlog, self.windows, self.events, self.times):
            if f is not None:
                f.flush()
        if self.video is not None:
            self.video.flush()

    def _close_segment(self, sync: bool) -> None:
        if self.video is not None:
            self.video.close()
            self.video = None
        if self.times is not None:
            self.times.flush()
            if sync:
                os.fsync(self.times.fileno())
            self.times.close()
            self.times = None

    def close(self, sync: bool) -> None:
        """At the end (sync: flushed to the card), or after a failure (best effort, quietly)."""
        try:
            self._close_segment(sync)
            if self.tlog is not None:
                self.tlog.close(sync=sync)
            for out in (self.windows, self.events):
                if out is not None:
                    out.close()
        except Exception:
            if sync:
                raise
        finally:
            self.tlog = self.windows = self.events = None


def _jpeg_size(jpeg: bytes, fallback: tuple[int, int]) -> tuple[int, int]:
    """(height, width) of a JPEG, decoded once a segment; `fallback` where it does not decode."""
    image = cv2().imdecode(np.frombuffer(jpeg, np.uint8), cv2().IMREAD_GRAYSCALE)
    return fallback if image is None else (int(image.shape[0]), int(image.shape[1]))


def _encode(image: Any) -> bytes:
    ok, buf = cv2().imencode(".jpg", image, [cv2().IMWRITE_JPEG_QUALITY, 90])
    if not ok:
        raise OSError("JPEG encoding failed")
    return bytes(buf)
