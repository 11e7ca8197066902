"""Live time base: the autopilot's boot time -> the companion's wall clock.

offset = the smallest (reception wall time - boot time) seen over the last minute: the message that
arrived fastest bounds the link delay, so boot + offset is when the autopilot stamped it, on our clock,
within the link's minimum delay. Frames are stamped on the same wall clock at capture.
"""

from __future__ import annotations

from collections import deque


class LiveTimeBase:
    def __init__(self, window_s: float = 60.0) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float]] = deque()  # (rx wall, rx - boot)
        self.offset_s: float | None = None

    def observe(self, rx_wall: float, boot_s: float) -> None:
        if self._samples and boot_s + 1.0 < self._samples[-1][0] - self._samples[-1][1]:
            self._samples.clear()  # the autopilot rebooted: start again
        self._samples.append((rx_wall, rx_wall - boot_s))
        while self._samples and self._samples[0][0] < rx_wall - self.window_s:
            self._samples.popleft()
        self.offset_s = min(d for _, d in self._samples)

    def to_wall(self, boot_s: float, rx_wall: float) -> float:
        """Wall time of a boot-stamped message (its reception time until an offset is known)."""
        return rx_wall if self.offset_s is None else min(rx_wall, boot_s + self.offset_s)
