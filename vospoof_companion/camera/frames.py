"""A frame and the protocol every camera source follows."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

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


class FrameSource(Protocol):
    """Yields frames in time order; `close` releases the device or file. Iteration ends at the end of
    a file; a live source ends only when closed."""

    def frames(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


class FrameSourceError(RuntimeError):
    """A camera source cannot be opened or read; the message names the source."""
