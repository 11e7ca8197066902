"""An AVI (MJPG) written from JPEG bytes as they are, so a camera's own MJPG frames are recorded
without decoding and re-encoding (OpenCV's VideoWriter only takes decoded images).

Plain RIFF AVI 1.0 with one video stream, `00dc` chunks and an `idx1` index written at `close`, never
past `MAX_FILE_BYTES` (its sizes are 32 bits: a writer that went on would fail in `struct.pack`). Until
then `flush` keeps the header's sizes and frame count current, so a file cut short by a crash or a power
loss still opens (readers scan an AVI without an index) and loses at most what was not yet flushed.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

AVIF_HASINDEX = 0x10
AVIIF_KEYFRAME = 0x10
# RIFF sizes are 32 bits; readers that take them as signed stop at 2 GiB. A writer refuses to grow a
# file past this (the recorder starts a new segment before it); the index, 16 bytes a frame, fits in
# what is left below 2 GiB for 2^20 frames.
MAX_FILE_BYTES = 2**31 - 2**25


class AviFull(OSError):
    """One more frame would take the file past MAX_FILE_BYTES."""


def _chunk(fourcc: bytes, data: bytes) -> bytes:
    return fourcc + struct.pack("<I", len(data)) + data + (b"\0" if len(data) % 2 else b"")


def _list(kind: bytes, body: bytes) -> bytes:
    return b"LIST" + struct.pack("<I", len(body) + 4) + kind + body


class MjpegAviWriter:
    def __init__(
        self, path: str | Path, width: int, height: int, fps: float, max_bytes: int = MAX_FILE_BYTES
    ) -> None:
        if not fps > 0:
            raise ValueError(f"{path}: fps must be > 0, got {fps!r}")
        self.max_bytes = max_bytes
        self.path = Path(path)
        self.width, self.height, self.fps = width, height, fps
        self.frames = 0
        self._index: list[tuple[int, int]] = []  # (offset from 'movi', size)
        self._f: BinaryIO = self.path.open("wb")
        self._f.write(self._header())
        self._movi_start = self._f.tell() - 4  # the 'movi' fourcc: idx1 offsets count from it

    def room_for(self, jpeg_bytes: int) -> bool:
        """Whether one more frame of this size (and its index entry) keeps the file within the limit."""
        return self.size + 8 + jpeg_bytes + 1 + 16 * (len(self._index) + 1) + 8 <= self.max_bytes

    @property
    def size(self) -> int:
        return self._f.tell()

    def write(self, jpeg: bytes) -> None:
        """One frame, as the camera encoded it."""
        if not self.room_for(len(jpeg)):
            raise AviFull(f"{self.path}: one more frame would take it past {self.max_bytes} bytes")
        self._index.append((self._f.tell() - self._movi_start, len(jpeg)))
        self._f.write(_chunk(b"00dc", jpeg))
        self.frames += 1

    def flush(self) -> None:
        """Make what is written so far readable after a crash: sizes and count in the header, on disk."""
        end = self._f.tell()
        self._f.seek(0)
        self._f.write(self._header(movi_size=end - self._movi_start, riff_size=end - 8))
        self._f.seek(end)
        self._f.flush()

    def close(self) -> None:
        if self._f.closed:
            return
        end = self._f.tell()
        idx = b"".join(struct.pack("<4sIII", b"00dc", AVIIF_KEYFRAME, o, n) for o, n in self._index)
        self._f.write(_chunk(b"idx1", idx))
        total = self._f.tell()
        self._f.seek(0)
        self._f.write(self._header(movi_size=end - self._movi_start, riff_size=total - 8))
        self._f.close()

    def _header(self, movi_size: int = 4, riff_size: int = 0) -> bytes:
        us_per_frame = int(round(1e6 / self.fps))
        biggest = max((n for _, n in self._index), default=0)
        avih = struct.pack(
            "<14I",
            us_per_frame,
            0,
            0,
            AVIF_HASINDEX,
            self.frames,
            0,
            1,
            biggest,
            self.width,
            self.height,
            0,
            0,
            0,
            0,
        )
        rate, scale = int(round(self.fps * 1000)), 1000
        strh = struct.pack(
            "<4s4sIHHIIIIIIIIhhhh",
            b"vids",
            b"MJPG",
            0,
            0,
            0,
            0,
            scale,
            rate,
            0,
            self.frames,
            biggest,
            0xFFFFFFFF,
            0,
            0,
            0,
            self.width,
            self.height,
        )
        strf = struct.pack(
            "<IiiHH4sIiiII",
            40,
            self.width,
            self.height,
            1,
            24,
            b"MJPG",
            self.width * self.height * 3,
            0,
            0,
            0,
            0,
        )
        hdrl = _list(
            b"hdrl", _chunk(b"avih", avih) + _list(b"strl", _chunk(b"strh", strh) + _chunk(b"strf", strf))
        )
        # 'movi' LIST header: its size covers the fourcc and the chunks written so far
        movi = b"LIST" + struct.pack("<I", movi_size) + b"movi"
        return b"RIFF" + struct.pack("<I", riff_size) + b"AVI " + hdrl + movi
