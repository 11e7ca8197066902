"""Telemetry that cannot be the vehicle's stream: stale copies, replays, time stamps that jump.

Anyone who reaches the port can send valid MAVLink with the vehicle's system id: old GPS_RAW_INT frames
recorded earlier (or carried inside halves of other frames) parse and pass the CRC. Each message type's
own time stamps must move on with the stream, whatever clock they are on (`messages.stream_stamp_s`:
the autopilot's boot time, or a receiver's Unix time in GPS_RAW_INT, which the time base does not use):
a stamp not after the last accepted one, or one
further ahead of the stream's own clock mapping (the smallest reception-less-stamp of the last minute)
than `max_lead_s`, is refused and counted; copies sent faster than real time are caught as their lead
builds up. (A forged stream that is there before the vehicle's cannot be told by time alone: that is
what MAVLink 2 signing is for.)
If nothing at all has been accepted for `reset_after_s` (the autopilot rebooted, its clock restarted,
a receiver's Unix clock stepped), the guard accepts the new stream. Pure: given the reception time.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field


@dataclass
class _Stream:
    boot_s: float  # the last accepted stamp
    rx: float  # when it came
    offsets: deque[tuple[float, float]] = field(default_factory=deque)  # (rx, rx - boot), the last minute
    # the smallest settled offset kept as a sliding minimum: the offsets' first `_settled` are settled,
    # `_mins` the ones among them no later one undercuts (offsets increasing); while receptions come in
    # time order (`_ordered`) that is the minimum without a scan of the minute, 40 messages a second
    _settled: int = 0
    _mins: deque[tuple[float, float]] = field(default_factory=deque)
    _ordered: bool = True
    _latest: float = -math.inf  # the latest reception (or `now`) seen

    def add(self, rx: float, offset: float, window_s: float) -> None:
        """An accepted message's (reception, reception less stamp); the minute before `rx` is kept."""
        self._seen(rx)
        self.offsets.append((rx, offset))
        while self.offsets[0][0] < rx - window_s:
            gone = self.offsets.popleft()
            if self._settled:
                self._settled -= 1
                if self._mins and self._mins[0] is gone:
                    self._mins.popleft()

    def fastest(self, now: float, settle_s: float) -> float:
        """The smallest reception-less-stamp of the last minute but the last `settle_s` (all while the
        stream is younger): the stream's own clock mapping, which a burst of faster-than-real copies
        cannot drag along with it."""
        self._seen(now)
        if not self._ordered:  # the wall clock stepped back: scanned, as the definition says
            settled = [d for t, d in self.offsets if t <= now - settle_s]
            return min(settled) if settled else min(d for _, d in self.offsets)
        while self._settled < len(self.offsets) and self.offsets[self._settled][0] <= now - settle_s:
            entry = self.offsets[self._settled]
            while self._mins and self._mins[-1][1] >= entry[1]:
                self._mins.pop()
            self._mins.append(entry)
            self._settled += 1
        return self._mins[0][1] if self._settled else min(d for _, d in self.offsets)

    def _seen(self, t: float) -> None:
        if t < self._latest:
            self._ordered = False
        self._latest = max(self._latest, t)


@dataclass
class StreamGuard:
    # a genuine message is never ahead of the fastest mapping but by the jitter of the first messages
    max_lead_s: float = 0.25
    reset_after_s: float = 3.0
    window_s: float = 60.0
    settle_s: float = 5.0
    refused: Counter[str] = field(default_factory=Counter)
    _streams: dict[str, _Stream] = field(default_factory=dict)

    def accept(self, kind: str, boot_s: float | None, rx: float) -> bool:
        if boot_s is None:
            return True  # nothing to judge it by (a stamp-less message)
        st = self._streams.get(kind)
        if st is None or rx - st.rx >= self.reset_after_s:
            st = self._streams[kind] = _Stream(boot_s, rx)  # a new stream, or the autopilot rebooted
            st.add(rx, rx - boot_s, self.window_s)
            return True
        elif boot_s <= st.boot_s:
            self.refused[f"{kind} stale"] += 1
            return False
        elif st.fastest(rx, self.settle_s) - (rx - boot_s) > self.max_lead_s:
            self.refused[f"{kind} ahead of the stream"] += 1  # stamped ahead of the stream's own clock
            return False
        st.boot_s, st.rx = boot_s, rx
        st.add(rx, rx - boot_s, self.window_s)
        return True
