"""A run directory the daemon recorded (`daemon/recording.py`), read back for replay and calibrate.

Its video segments play as one video, its frames at their capture times on the companion's clock; the
tlog's telemetry is stamped as the live daemon stamped it (`load_log(live_clock=True)`), so the replay
sees what the live run saw and no clock estimate is needed.

A run may end in a power cut: the last row of the last times CSV torn, the last AVI frame cut short.
Everything up to the last good row is kept; a segment that cannot be read at all is skipped, and every
file skipped or cut is named, with why, in `RecordedVideo.skipped` (replay's summary and events).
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


class RunDirError(FrameSourceError):
    """A run directory that cannot be read back, or a replay that would overwrite its record."""


@dataclass(frozen=True)
class Skipped:
    """A file of a recording not (or not all) replayed, and why."""

    file: str  # its name in the run directory
    why: str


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
    except (OSError, ValueError, RecursionError) as e:
        raise RunDirError(f"{p / MANIFEST}: not a run manifest: {_why(e)}") from e
    if not isinstance(manifest, dict):
        raise RunDirError(
            f"{p / MANIFEST}: not a run manifest: a JSON {type(manifest).__name__}, not an object"
        )
    name = manifest.get("tlog") or "flight.tlog"
    if not isinstance(name, str) or Path(name).name != name:
        raise RunDirError(f"{p / MANIFEST}: 'tlog' must be a file name in the run directory, got {name!r}")
    tlog = p / name
    if not tlog.is_file():
        raise FileNotFoundError(f"{tlog}: the run's tlog is missing")
    segments = sorted(p.glob("video-*.avi"))
    return RecordedRun(p, tlog, p / "config.yaml", segments, manifest)


def _why(e: BaseException) -> str:
    return "nested too deep" if isinstance(e, RecursionError) else str(e)


RECORD_FILES = ("windows.csv", "events.jsonl", "report.png", "track.png")  # what replay writes


def refuse_own_record(run: Path, out: Path) -> None:
    """`replay RUN --out RUN` would overwrite the live verdicts the run recorded: refuse an output
    directory that is the run's, or that holds one of its files (a link to it) under a name replay
    writes."""
    if out.resolve() == run.resolve():
        raise RunDirError(
            f"--out {out} is the run directory itself: its live windows.csv and "
            "events.jsonl would be overwritten; give another directory"
        )
    for name in RECORD_FILES:
        target = out / name
        if target.exists() and target.resolve().parent == run.resolve():
            raise RunDirError(
                f"--out {out}: {name} there is the run's own {target.resolve().name}: "
                "it would be overwritten; give another directory"
            )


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
        self.skipped: list[Skipped] = []  # in the order met
        self._current: VideoFileSource | None = None

    def frames(self) -> Iterator[Frame]:
        """The frames the live daemon tracked (those it passed over, `vo.max_fps`, are passed over
        here, undecoded), numbered over all the recorded ones."""
        index = 0
        for seg in self.run.segments:
            try:
                src = VideoFileSource(seg, recorded=True)
            except FrameSourceError as e:  # e.g. a segment cut short before its first frame was flushed
                self.skipped.append(Skipped(seg.name, f"skipped: {_short(e, self.run.path)}"))
                continue
            small = 0 < src.width < self.width  # recorded as delivered, at 1/scale of the camera's size
            scale = self.width // src.width if small else 1
            src.reduce = 1 if small else self.reduce
            self._current = src
            self.skipped += [Skipped(src.times_path.name, _short(n, self.run.path)) for n in src.notes]
            for f in src.frames():
                yield Frame(index + f.index, f.time_s, f.image, f.jpeg, reduce=scale * f.reduce)
            index += len(src.times)
            if src.decode_errors:
                self.skipped.append(Skipped(seg.name, f"{src.decode_errors} frames do not decode: skipped"))
            self.decode_errors += src.decode_errors
            src.close()
            self._current = None

    def close(self) -> None:
        if self._current is not None:
            self._current.close()


def _short(e: BaseException | str, run: Path) -> str:
    """A message without the run directory's path (the file is named beside it)."""
    return str(e).replace(f"{run}/", "")
