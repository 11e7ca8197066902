"""Put every message on one Unix time base, the way the autopilot saw time.

Autopilot messages carry their own time (`time_boot_ms`, and `time_usec` since boot on ArduPilot);
SYSTEM_TIME gives the offset from boot time to Unix time. Reception times in a tlog add link delay and
jitter, and in a SITL run with speed-up they run at a different rate altogether. So:

- boot -> Unix: the median offset `time_unix_usec - time_boot_ms` over SYSTEM_TIME messages with a real
  Unix time; without any, the offset of the first boot-stamped message's reception.
- messages without a boot time of their own (SIMSTATE, GPS_RAW_INT on some firmwares, frames) get one
  by interpolating reception time -> boot time between the nearest boot-stamped messages.
"""

from __future__ import annotations

import bisect
import statistics
from collections.abc import Iterable
from dataclasses import dataclass

UNIX_VALID_US = 1_000_000_000 * 1_000_000  # 2001-09-09: anything later is a real Unix time


@dataclass
class TimeBase:
    """Built from a whole log (replay) by `from_log`; `to_unix(rx, boot_s)` maps one message."""

    rx: list[float]
    boot: list[float]
    offset_s: float  # unix = boot + offset
    source: str  # "system_time" | "reception"

    @classmethod
    def from_log(cls, samples: Iterable[tuple[float, float | None, float | None]]) -> TimeBase:
        """`samples`: (reception time, boot time of the message or None, SYSTEM_TIME unix or None)."""
        rx: list[float] = []
        boot: list[float] = []
        offsets: list[float] = []
        for t_rx, t_boot, unix in samples:
            if t_boot is None:
                continue
            if unix is not None:
                offsets.append(unix - t_boot)
            if rx and (t_rx < rx[-1] or t_boot < boot[-1]):
                continue  # keep the mapping monotonic (reboots, reordered packets)
            rx.append(t_rx)
            boot.append(t_boot)
        if offsets:
            return cls(rx, boot, statistics.median(offsets), "system_time")
        offset = (rx[0] - boot[0]) if rx else 0.0
        return cls(rx, boot, offset, "reception")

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

    def to_unix(self, t_rx: float, t_boot: float | None = None) -> float:
        return (t_boot if t_boot is not None else self.boot_from_rx(t_rx)) + self.offset_s
