"""A frame and the protocol every camera source follows."""

from __future__ import annotations

import math
import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Frame:
    """One image and the Unix time it was taken (from the data: a times CSV, the capture, a simulation)."""

    index: int
    time_s: float
    image: NDArray[np.uint8]  # BGR (h, w, 3) or gray (h, w)
    # the image as the camera encoded it (MJPG), when it did: recorded as it is, never re-encoded
    jpeg: bytes | None = None
    # the time is only when the frame was grabbed, and frames came in a burst (queued in the driver
    # after a stall): when it was exposed is unknown, so VO does not use it
    time_uncertain: bool = False
    # the image is 1/reduce of the camera's size, grey: decoded straight at VO's working size or larger
    # (`files.decode_reduction`), or delivered so by the camera; the camera's size is the config's
    reduce: int = 1
    # VO tracks it: False for a frame the rate cap (`FrameRateCap`) passed over, which is only recorded
    tracked: bool = True


CAP_SLACK = 0.25  # a frame up to this part of a slot early still takes it (a camera's jitter)


class FrameRateCap:
    """At most `max_fps` frames a second for VO to track (`vo.max_fps`; 0: every frame), chosen by the
    frames' own times, so that a live camera and a replay of its video pass over the same frames.

    Keyframes go by overlap, and at 10 m/s 60 m up a frame moves a few pixels in 1/15 s: tracking all
    30 of a camera's frames a second decodes and tracks twice what the physics needs. The slots are
    1/max_fps apart from the first frame; a frame takes the next slot when it is at or after it (less
    `CAP_SLACK` of a slot), the others are passed over. A frame more than a slot late starts the slots
    again from itself; one earlier than the last taken (the wall clock stepped back) too, so a clock
    step never starves VO."""

    def __init__(self, max_fps: float) -> None:
        self.period = 1.0 / max_fps if max_fps > 0 else 0.0
        self._due: float | None = None  # the next slot
        self._last = -math.inf  # the last frame taken

    def take(self, time_s: float) -> bool:
        """Whether VO tracks the frame taken at `time_s`; frames come in time order."""
        if self.period == 0.0:
            return True
        if self._due is not None and self._last <= time_s < self._due - CAP_SLACK * self.period:
            return False
        due = (time_s if self._due is None or time_s < self._last else self._due) + self.period
        self._due = due if due > time_s else time_s + self.period
        self._last = time_s
        return True


class FrameSource(Protocol):
    """Yields frames in time order; `close` releases the device or file. Iteration ends at the end of
    a file; a live source ends only when closed."""

    def frames(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


class FrameSourceError(RuntimeError):
    """A camera source cannot be opened or read; the message names the source."""


T = TypeVar("T")


class ReadAhead(Generic[T]):
    """An iterator run in its own thread, up to `n` items ahead of the one consuming them: a replay's
    video is read and decoded (OpenCV lets go of the GIL) while VO tracks the frames before, on a second
    core where there is one. The items and their order are the iterator's own, so a replay's results
    are the same; its exception is raised to the consumer, in its place. `close` stops the thread and
    waits for it, so the iterator's resources (a video file) can be released after it."""

    def __init__(self, items: Iterator[T], n: int, name: str = "read-ahead") -> None:
        self._q: queue.Queue[tuple[str, object]] = queue.Queue(maxsize=max(1, n))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(items,), name=name, daemon=True)
        self._thread.start()

    def _run(self, items: Iterator[T]) -> None:
        try:
            for item in items:
                if not self._put(("item", item)):
                    return
        except BaseException as e:  # raised to the consumer, where it would have been
            self._put(("error", e))
            return
        self._put(("end", None))

    def _put(self, entry: tuple[str, object]) -> bool:
        """False once closed (the consumer is gone)."""
        while not self._stop.is_set():
            try:
                self._q.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def __iter__(self) -> Iterator[T]:
        while not self._stop.is_set():
            kind, value = self._q.get()
            if kind == "end":
                return
            if kind == "error":
                assert isinstance(value, BaseException)
                raise value
            yield value  # type: ignore[misc]

    def close(self) -> None:
        self._stop.set()
        while self._thread.is_alive():
            try:  # unblock a put that waits for room
                self._q.get(timeout=0.05)
            except queue.Empty:
                pass
        self._thread.join()
