"""Frame sources that read files: a video with its frame-times CSV, or a directory of images.

Frame times are Unix seconds in a CSV with the header `frame,time_unix_s` (one row per frame, frame
numbers from 0), by default `<video stem>.times.csv` beside the video. The simulator writes the same
format (`VideoWriter`), so a recorded or simulated flight replays with its true timing.
"""

from __future__ import annotations

import csv
import functools
import logging
import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.camera.frames import Frame, FrameRateCap, FrameSourceError, ReadAhead
from vospoof_companion.cvcompat import cv2

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def default_times_path(video: Path) -> Path:
    return video.with_name(video.stem + ".times.csv")


def read_times_csv(
    path: Path, torn_tail: list[str] | None = None, untracked: set[int] | None = None
) -> list[float]:
    """Frame times from `frame,time_unix_s`; errors name the file and the line.

    `torn_tail`: a recording's last row may be torn by a power cut; given a list, a bad last row is
    dropped (and said there) instead of failing the whole file: everything up to it is kept.
    `untracked`: given a set, the frames a recording's `tracked` column marks 0 are added to it (the
    live daemon passed over them, `vo.max_fps`); a file without the column has none.
    """
    if not path.is_file():  # a FIFO, or a link to /dev/zero, would never end
        raise FrameSourceError(f"{path}: cannot read frame times: no such regular file")
    try:
        text = path.read_text()
    except OSError as e:
        raise FrameSourceError(f"{path}: cannot read frame times: {e.strerror or e}") from e
    except UnicodeDecodeError as e:
        raise FrameSourceError(f"{path}: not a text (CSV) file: {e.reason} at byte {e.start}") from e
    rows = list(csv.reader(text.splitlines()))
    if not rows or [c.strip() for c in rows[0][:2]] != ["frame", "time_unix_s"]:
        raise FrameSourceError(
            f"{path}: expected the header 'frame,time_unix_s', got {rows[0] if rows else 'nothing'}"
        )
    last = max((i for i, row in enumerate(rows) if "".join(row).strip()), default=0)
    header = [c.strip() for c in rows[0]]
    tracked_col = header.index("tracked") if "tracked" in header else None
    times: list[float] = []
    for line_no, row in enumerate(rows[1:], start=2):
        if not row or not "".join(row).strip():
            continue
        try:
            times.append(_time_row(path, line_no, row, times))
        except FrameSourceError as e:
            if torn_tail is None or line_no != last + 1:
                raise
            torn_tail.append(f"{e} (the last row, torn: dropped, the {len(times)} before it kept)")
            continue
        if untracked is not None and tracked_col is not None and row[tracked_col:][:1] == ["0"]:
            untracked.add(len(times) - 1)
    if not times:
        raise FrameSourceError(f"{path}: no frame times")
    return times


def _time_row(path: Path, line_no: int, row: list[str], times: list[float]) -> float:
    """One row's time, after the previous row's."""
    try:
        frame, t = int(row[0]), float(row[1])
    except (ValueError, IndexError) as e:
        raise FrameSourceError(f"{path}:{line_no}: expected 'frame,time_unix_s', got {row!r}") from e
    if frame != len(times):
        raise FrameSourceError(f"{path}:{line_no}: frame {frame} out of sequence (expected {len(times)})")
    if not math.isfinite(t) or (times and t <= times[-1]):
        raise FrameSourceError(f"{path}:{line_no}: time {t} is not after the previous frame's")
    return t


def write_times_csv(path: Path, times: list[float]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "time_unix_s"])
        for i, t in enumerate(times):
            w.writerow([i, f"{t:.6f}"])


REDUCED_GRAY = {
    2: "IMREAD_REDUCED_GRAYSCALE_2",
    4: "IMREAD_REDUCED_GRAYSCALE_4",
    8: "IMREAD_REDUCED_GRAYSCALE_8",
}


def decode_reduction(width: int, height: int, work_width: int) -> int:
    """The largest of 1/8, 1/4, 1/2 of the camera's size that is still VO's working width or wider
    (1 if none): VO works on grey at `work_width` and would shrink a full decode anyway, and libjpeg
    decodes to grey at those sizes from the DCT data directly, several times cheaper (`docs/daemon.md`)."""
    for r in (8, 4, 2):
        if width % r == 0 and height % r == 0 and width // r >= work_width:
            return r
    return 1


def decode_jpeg(data: NDArray[np.uint8], reduce: int = 1) -> NDArray[np.uint8] | None:
    """JPEG bytes (a 1-D uint8 array) to BGR at full size (`reduce` 1), or grey at 1/reduce of it;
    None when they do not decode."""
    cv = cv2()
    flag = cv.IMREAD_COLOR if reduce == 1 else getattr(cv, REDUCED_GRAY[reduce])
    out = cv.imdecode(data.reshape(-1), flag)
    return None if out is None else np.asarray(out, dtype=np.uint8)


class VideoFileSource:
    """A video file (anything OpenCV's FFmpeg backend reads) with its frame times.

    `reduce` = 2, 4 or 8 asks for grey frames at that fraction of the size, decoded straight from the JPEG
    data at the reduced size (libjpeg's DCT scaling, about twice as fast as a full decode, grey conversion
    and resize) when the video is MJPG; other codecs are decoded in full and reduced afterwards.

    An MJPG video is always read as its JPEG data and decoded by libjpeg (`cv2.imdecode`), whatever
    `reduce`, and each frame carries its JPEG bytes: a live file camera and a replay of its recording
    then decode the same bytes the same way, so the replay reproduces the live run.
    """

    def __init__(
        self,
        video: str | Path,
        times_csv: str | Path | None = None,
        reduce: int = 1,
        recorded: bool = False,
        max_fps: float = 0.0,
    ) -> None:
        """`recorded`: a segment the daemon wrote, whose last times row a power cut may have torn
        (dropped, and said in `notes`), and whose frames the live daemon passed over (its `tracked`
        column) are passed over here too. `max_fps`: at most that many frames a second, passed over
        by their times as a live camera's cap does (`FrameRateCap`; 0: every frame). Frames passed
        over are read but not decoded, and not yielded."""
        self.path = Path(video)
        if not self.path.is_file():
            raise FrameSourceError(f"{self.path}: no such video file (or not a regular file)")
        self.times_path = Path(times_csv) if times_csv else default_times_path(self.path)
        self.notes: list[str] = []
        self.untracked: set[int] = set()
        self.times = read_times_csv(
            self.times_path, self.notes if recorded else None, self.untracked if recorded else None
        )
        self.max_fps = max_fps
        cv = cv2()
        self._cap = cv.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise FrameSourceError(f"{self.path}: OpenCV cannot open this video")
        self.decode_errors = 0
        if reduce not in (1, *REDUCED_GRAY):
            raise ValueError(f"reduce must be 1, 2, 4 or 8, got {reduce}")
        self.reduce = reduce
        self.width = int(self._cap.get(cv.CAP_PROP_FRAME_WIDTH))  # the container's, 0 when it says none
        fourcc = int(self._cap.get(cv.CAP_PROP_FOURCC)).to_bytes(4, "little").decode("ascii", "replace")
        self._raw_jpeg = fourcc.upper() == "MJPG" and bool(self._cap.set(cv.CAP_PROP_FORMAT, -1))
        self._jpeg: bytes | None = None
        self._ahead: ReadAhead[Frame] | None = None

    def _read(self, defer: bool = False) -> tuple[bool, NDArray[np.uint8] | None]:
        """(False, None) at the end; (True, None) for a frame that does not decode (skipped, counted).
        `defer`: an MJPG frame is not decoded here (its JPEG is `self._jpeg`, the image an empty array)."""
        cv = cv2()
        ok, img = self._cap.read()
        self._jpeg = None
        if not ok:
            return False, None
        if self._raw_jpeg:
            self._jpeg = img.reshape(-1).tobytes()
            if defer:
                return True, np.zeros((0, 0), np.uint8)
            out = decode_jpeg(img, self.reduce)
            if out is None:
                self.decode_errors += 1
                log.warning("%s: a frame does not decode; skipped (%d so far)", self.path, self.decode_errors)
            return True, out
        if self.reduce == 1:
            return True, img
        gray = cv.cvtColor(img, cv.COLOR_BGR2GRAY)
        h, w = gray.shape
        return True, cv.resize(gray, (w // self.reduce, h // self.reduce), interpolation=cv.INTER_AREA)

    def frames(self, ahead: int = 0) -> Iterator[Frame]:
        """`ahead` > 0: read and decoded in a thread of their own, up to that many frames ahead
        (`ReadAhead`; replay: the decode beside VO's tracking); the frames are the same."""
        frames = (frame for frame, _ in self._frames(defer=False))
        if ahead <= 0:
            return frames
        self._ahead = ReadAhead(frames, ahead, name=f"read {self.path.name}")
        return iter(self._ahead)

    def frames_deferred(self) -> Iterator[tuple[Frame, Callable[[], NDArray[np.uint8] | None] | None]]:
        """As `frames`, but an MJPG frame comes undecoded (its image empty) with the function that
        decodes it, for a live file camera that decodes only the frames its loop takes."""
        return self._frames(defer=True)

    def _frames(self, defer: bool) -> Iterator[tuple[Frame, Callable[[], NDArray[np.uint8] | None] | None]]:
        cap = FrameRateCap(self.max_fps)
        for i, t in enumerate(self.times):
            tracked = i not in self.untracked and cap.take(t)
            ok, img = self._read(defer or not tracked)
            if not ok:
                log.warning(
                    "%s: video ends after %d frames; %s lists %d",
                    self.path,
                    i,
                    self.times_path,
                    len(self.times),
                )
                return
            if img is None or not tracked:
                continue
            jpeg, reduce = self._jpeg, self.reduce
            if defer and jpeg is not None:
                data = np.frombuffer(jpeg, np.uint8)
                yield Frame(i, t, img, jpeg, reduce=reduce), functools.partial(decode_jpeg, data, reduce)
            else:
                yield Frame(i, t, img, jpeg, reduce=reduce), None
        ok, _ = self._read()
        if ok:
            log.warning(
                "%s: more frames than times in %s; the extra frames are ignored", self.path, self.times_path
            )

    def close(self) -> None:
        if self._ahead is not None:
            self._ahead.close()  # its thread reads the capture: stopped first
        self._cap.release()


class ImageDirSource:
    """A directory of images, in name order, with `times.csv` in it (or the one given)."""

    def __init__(self, directory: str | Path, times_csv: str | Path | None = None) -> None:
        self.path = Path(directory)
        if not self.path.is_dir():
            raise FrameSourceError(f"{self.path}: no such directory")
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise FrameSourceError(f"{self.path}: no images ({', '.join(IMAGE_SUFFIXES)})")
        self.times = read_times_csv(Path(times_csv) if times_csv else self.path / "times.csv")
        if len(self.times) < len(self.files):
            raise FrameSourceError(
                f"{self.path}: {len(self.files)} images but only {len(self.times)} frame times"
            )

    def frames(self) -> Iterator[Frame]:
        cv = cv2()
        for i, (p, t) in enumerate(zip(self.files, self.times, strict=False)):
            img = cv.imread(str(p), cv.IMREAD_COLOR)
            if img is None:
                raise FrameSourceError(f"{p}: cannot decode this image")
            yield Frame(i, t, img)

    def close(self) -> None:
        pass


class VideoWriter:
    """Writes frames to an AVI (MJPG) and their times to `<stem>.times.csv`."""

    def __init__(self, path: str | Path, width: int, height: int, fps: float, quality: int = 90) -> None:
        cv = cv2()
        self.path = Path(path)
        self._w = cv.VideoWriter(str(self.path), cv.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
        if not self._w.isOpened():
            raise FrameSourceError(f"{self.path}: OpenCV cannot write this video")
        self._w.set(cv.VIDEOWRITER_PROP_QUALITY, quality)
        self.times: list[float] = []

    def write(self, image: NDArray[np.uint8], time_s: float) -> None:
        self._w.write(image)
        self.times.append(time_s)

    def close(self) -> None:
        self._w.release()
        write_times_csv(default_times_path(self.path), self.times)
