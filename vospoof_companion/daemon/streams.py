"""The telemetry the daemon asks the autopilot for (MAV_CMD_SET_MESSAGE_INTERVAL) and the rates it gets.

An autopilot forgets requests when it reboots, and a ground station may ask for other rates, so the
requests are re-asserted every `reassert_s`; the rates are measured over the same period from the
messages counted. Pure: given the time and the counts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from vospoof_companion.mavlink.messages import message_id


@dataclass(frozen=True)
class StreamRequest:
    name: str
    message_id: int
    interval_us: float


class StreamRequests:
    def __init__(self, rates_hz: Mapping[str, float], reassert_s: float = 10.0) -> None:
        self.rates_hz: dict[str, float] = {}
        self.reassert_s = reassert_s
        self.add(rates_hz)
        self._last_counts: dict[str, int] | None = None
        self._last_t = 0.0

    def add(self, wanted: Mapping[str, float]) -> None:
        """More messages to ask for (those a camera needs); a rate already asked for is kept if higher."""
        for n, hz in wanted.items():
            if hz:
                message_id(n)  # an unknown name fails here, at start-up
                self.rates_hz[n] = max(self.rates_hz.get(n, 0.0), float(hz))

    @property
    def requests(self) -> list[StreamRequest]:
        return [StreamRequest(n, message_id(n), 1e6 / hz) for n, hz in self.rates_hz.items()]

    def measure(self, now: float, counts: Mapping[str, int]) -> dict[str, float] | None:
        """Rates (Hz) of the requested messages since the previous call (None on the first)."""
        current = {n: counts.get(n, 0) for n in self.rates_hz}
        previous, t0 = self._last_counts, self._last_t
        self._last_counts, self._last_t = current, now
        if previous is None:
            return None
        dt = max(1e-6, now - t0)
        return {n: (current[n] - previous[n]) / dt for n in self.rates_hz}
