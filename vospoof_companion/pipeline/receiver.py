"""The GNSS receivers' own spoofing flags over time (GNSS_INTEGRITY), for events and for the keyframes.

Each receiver's `spoofing_state` is tracked separately: a change is a transition (reported once, not
at every 1 Hz message). A keyframe takes the worst state any receiver reported since the keyframe
before it, or, when none came in between, the state each receiver last reported (a state holds until
the receiver says otherwise): a DETECTED between two keyframes is never lost.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from vospoof_companion.pipeline.telemetry import IntegritySample

SPAN_S = 60.0  # samples kept: keyframes are seconds apart, never a minute


@dataclass(frozen=True)
class Transition:
    time_s: float
    receiver: int
    state: int
    was: int | None  # None: the receiver's first report


class ReceiverFlags:
    def __init__(self) -> None:
        self._last: dict[int, int] = {}
        self._samples: deque[IntegritySample] = deque()

    @property
    def seen(self) -> bool:
        return bool(self._last)

    def add(self, s: IntegritySample) -> Transition | None:
        """Record one GNSS_INTEGRITY; the transition when this receiver's state changed."""
        self._samples.append(s)
        while self._samples and self._samples[0].time_s < s.time_s - SPAN_S:
            self._samples.popleft()
        was = self._last.get(s.receiver)
        self._last[s.receiver] = s.spoofing_state
        return None if was == s.spoofing_state else Transition(s.time_s, s.receiver, s.spoofing_state, was)

    def worst(self, after_s: float | None, until_s: float) -> int | None:
        """The worst state of any receiver over (after_s, until_s]: each receiver's worst report in
        that span, or its last report before it; None when no receiver has reported by `until_s`."""
        held: dict[int, int] = {}
        between: dict[int, int] = {}
        for s in self._samples:
            if s.time_s > until_s:
                break
            if after_s is not None and s.time_s > after_s:
                between[s.receiver] = max(s.spoofing_state, between.get(s.receiver, 0))
            else:
                held[s.receiver] = s.spoofing_state
        states = {**held, **between}
        return max(states.values()) if states else None
