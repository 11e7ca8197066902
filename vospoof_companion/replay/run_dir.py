"""A run directory the daemon recorded (`daemon/recording.py`), read back for replay and calibrate.

Its video segments play as one video, its frames at their capture times on the companion's clock; the
tlog's telemetry is stamped as the live daemon stamped it (`load_log(live_clock=True)`), so the replay
sees what the live run saw and no clock estimate is needed.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vospoof_companion.camera.files import VideoFileSource, decode_reduction
from vospoof_companion.camera.frames import Frame, FrameSourceError

MANIFEST = "run.json"  # as daemon/recording.py writes it


@dataclass(frozen=True)
class RecordedRun:
    path: Path
    tlog: Path
    config: Path
    segments: list[Path]  # video-NNNN.avi, in order
    manifest: dict[str, Any]


def is_run_dir(path: str | Path) -> bool:
    return (Path(path) / MANIFEST).is_file()


def load_run(path: str | Path) -> RecordedRun:
    p = Path(path)
    try:
        manifest = json.loads((p / MANIFEST).read_text())
    except (OSError, ValueError) as e:
        raise FrameSourceError(f"{p / MANIFEST}: not a run manifest: {e}") from e
    tlog = p / str(manifest.get("tlog") or "flight.tlog")
    if not tlog.is_file():
        raise FileNotFoundError(f"{tlog}: the run's tlog is missing")
    segments = sorted(p.glob("video-*.avi"))
    return RecordedRun(p, tlog, p / "config.yaml", segments, manifest)


class RecordedVideo:
    """The run's segments as one frame source (frame indices run on across segments), decoded as the
    live daemon decoded them: a camera's own MJPG (full size in the segment) straight to grey at
    `decode_reduction` of the camera's size; the frames of a camera that delivered them grey at the
    working size (GStreamer, picamera2: recorded at that size) at their own size."""

    def __init__(self, run: RecordedRun, width: int, height: int, work_width: int) -> None:
        if not run.segments:
            raise FrameSourceError(f"{run.path}: the run recorded no video (record.video was false?)")
        self.run, self.width = run, width
        self.reduce = decode_reduction(width, height, work_width)
        self.decode_errors = 0
        self._current: VideoFileSource | None = None

    def frames(self) -> Iterator[Frame]:
        index = 0
        for seg in self.run.segments:
            try:
                src = VideoFileSource(seg)
            except FrameSourceError:
                continue  # a segment cut short before its first frame was flushed
            small = 0 < src.width < self.width  # recorded as delivered, at 1/scale of the camera's size
            scale = self.width // src.width if small else 1
            src.reduce = 1 if small else self.reduce
            self._current = src
            for f in src.frames():
                yield Frame(index, f.time_s, f.image, f.jpeg, reduce=scale * f.reduce)
                index += 1
            self.decode_errors += src.decode_errors
            src.close()
            self._current = None

    def close(self) -> None:
        if self._current is not None:
            self._current.close()
