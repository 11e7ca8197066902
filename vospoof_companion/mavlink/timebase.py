"""Put every message on one time base, the way the autopilot saw time: from a whole log (replay,
`TimeBase`) or as messages stream in (the daemon, `LiveTimeBase`).

A whole log: autopilot messages carry their own time (`time_boot_ms`, and `time_usec` since boot on
ArduPilot); SYSTEM_TIME gives the offset from boot time to Unix time. Reception times in a tlog add link
delay and jitter, and in a SITL run with speed-up they run at a different rate altogether. So:

- boot -> Unix: the median offset `time_unix_usec - time_boot_ms` over SYSTEM_TIME messages with a real
  Unix time; without any, the offset of the first boot-stamped message's reception. A SYSTEM_TIME
  outside `PLAUSIBLE_UNIX_S` (a crafted 2^63 us is the year 294,247) or whose offset is more than
  `AGREE_S` from the others' median is refused and counted (`rejected`), never the time base.
- messages without a boot time of their own (SIMSTATE, GPS_RAW_INT on some firmwares, frames) get one
  by interpolating reception time -> boot time between the nearest boot-stamped messages.

Live, there is no future to interpolate from and the companion's wall clock is the base: boot time maps
to wall time by the smallest (reception - boot) over the last minute, since the message that arrived
fastest bounds the link delay. The two differ because a log can be read twice and a stream cannot.
"""

from __future__ import annotations

import bisect
import statistics
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

PLAUSIBLE_UNIX_S = (946684800.0, 7258118400.0)  # 2000-01-01 to 2200-01-01
AGREE_S = 60.0  # SYSTEM_TIME's offset from boot is one number; a minute away is another clock


def plausible_unix(t: float) -> bool:
    return PLAUSIBLE_UNIX_S[0] <= t < PLAUSIBLE_UNIX_S[1]


@dataclass
class TimeBase:
    """Built from a whole log (replay) by `from_log`; `to_unix(rx, boot_s)` maps one message."""

    rx: list[float]
    boot: list[float]
    offset_s: float  # unix = boot + offset
    source: str  # "system_time" | "reception"
    rejected: int = 0  # SYSTEM_TIMEs refused: an implausible Unix time, or far from the others

    @classmethod
    def from_log(cls, samples: Iterable[tuple[float, float | None, float | None]]) -> TimeBase:
        """`samples`: (reception time, boot time of the message or None, SYSTEM_TIME unix or None)."""
        rx: list[float] = []
        boot: list[float] = []
        offsets: list[float] = []
        rejected = 0
        for t_rx, t_boot, unix in samples:
            if t_boot is None:
                continue
            if unix is not None and plausible_unix(unix):
                offsets.append(unix - t_boot)
            elif unix is not None:
                rejected += 1
            if rx and (t_rx < rx[-1] or t_boot < boot[-1]):
                continue  # keep the mapping monotonic (reboots, reordered packets)
            rx.append(t_rx)
            boot.append(t_boot)
        if offsets:
            middle = statistics.median(offsets)
            agreeing = [o for o in offsets if abs(o - middle) <= AGREE_S]
            rejected += len(offsets) - len(agreeing)
            return cls(rx, boot, statistics.median(agreeing), "system_time", rejected)
        offset = (rx[0] - boot[0]) if rx else 0.0
        return cls(rx, boot, offset, "reception", rejected)

    def boot_from_rx(self, t_rx: float) -> float:
        """Estimated boot time of a message received at `t_rx` (interpolated; clamped rate at the ends)."""
        if not self.rx:
            return t_rx - self.offset_s
        i = bisect.bisect_left(self.rx, t_rx)
        if i <= 0:
            return self.boot[0] + (t_rx - self.rx[0])
        if i >= len(self.rx):
            return self.boot[-1] + (t_rx - self.rx[-1])
        r0, r1, b0, b1 = self.rx[i - 1], self.rx[i], self.boot[i - 1], self.boot[i]
        return b0 if r1 == r0 else b0 + (b1 - b0) * (t_rx - r0) / (r1 - r0)

    def record_offset_s(self) -> float:
        """How far the recording machine's clock (the tlog's record stamps) runs ahead of this time base:
        the median of reception less the autopilot's own stamp, so link bursts and pauses average out."""
        if not self.rx:
            return 0.0
        return statistics.median(r - (b + self.offset_s) for r, b in zip(self.rx, self.boot, strict=True))

    def to_unix(self, t_rx: float, t_boot: float | None = None) -> float:
        return (t_boot if t_boot is not None else self.boot_from_rx(t_rx)) + self.offset_s


# the frequent boot-stamped messages the live time base learns its offset from
LIVE_TIMEBASE_TYPES = ("ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME")


class LiveTimeBase:
    """The autopilot's boot time -> the companion's wall clock, within the link's minimum delay."""

    def __init__(self, window_s: float = 60.0) -> None:
        self.window_s = window_s
        # (rx wall, rx - boot) in arrival order, each delay smaller than every one after it: the window's
        # minimum is the first, in constant time a message (a scan of the window's ~1,000 samples at
        # every ATTITUDE was 0.2 % of a core at 30 fps)
        self._samples: deque[tuple[float, float]] = deque()
        self.offset_s: float | None = None

    def observe(self, rx_wall: float, boot_s: float) -> None:
        if self._samples and boot_s + 1.0 < self._samples[-1][0] - self._samples[-1][1]:
            self._samples.clear()  # the autopilot rebooted: start again
        delay = rx_wall - boot_s
        while self._samples and self._samples[-1][1] >= delay:
            self._samples.pop()  # never the minimum again while this one is in the window
        self._samples.append((rx_wall, delay))
        while self._samples[0][0] < rx_wall - self.window_s:
            self._samples.popleft()
        self.offset_s = self._samples[0][1]

    def to_wall(self, boot_s: float | None, rx_wall: float) -> float:
        """Wall time of a message stamped `boot_s` (its reception time until an offset is known, or
        when it has no stamp of its own)."""
        if boot_s is None or self.offset_s is None:
            return rx_wall
        return min(rx_wall, boot_s + self.offset_s)
