"""From flagged windows to a declaration (paper Step 7), and back to clear.

Default reading of the paper's "threshold of spoofing declaration k/2": spoofing is declared when at
least ceil(k/2) of the last k judged windows vote, a window voting when any (or all, configurable) of the
declaration measures flag it. Unjudged windows do not vote either way: blindness neither raises nor
clears an alarm. Once declared, it clears after `clear_run` consecutive clean judged windows.

The sequential tests (`declare_immediate`, the course and speed CUSUMs) have already accumulated their
evidence over many windows: any of them over its threshold declares at once, and counts as a vote.
"""

from __future__ import annotations

import math
from collections import deque

from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import Onset, StateChange, WindowResult


class Declarer:
    """Plain state machine fed window results in order; returns a StateChange when the state flips."""

    def __init__(self, params: DetectorParams) -> None:
        self._p = params
        self._votes: deque[tuple[bool, WindowResult]] = deque(maxlen=params.history)
        self._declared = False
        self._clean_run = 0

    @property
    def declared(self) -> bool:
        return self._declared

    def vote(self, w: WindowResult) -> bool:
        if self.immediate(w):
            return True
        flags = w.flags
        if self._p.declare_combine == "any":
            return any([flags.get(m, False) for m in self._p.declare_measures])
        return all([flags.get(m, False) for m in self._p.declare_measures])

    def immediate(self, w: WindowResult) -> bool:
        flags = w.flags
        return any([flags.get(m, False) for m in self._p.declare_immediate])

    def update(self, w: WindowResult) -> StateChange | None:
        if not w.judged:
            return None
        v = self.vote(w)
        self._votes.append((v, w))
        if not self._declared:
            count = sum(1 for flag, _ in self._votes if flag)
            if count >= self._p.votes or self.immediate(w):
                self._declared = True
                self._clean_run = 0
                return self._change("spoofing_declared", w, *self._onset(w, count), count)
            return None
        self._clean_run = 0 if v else self._clean_run + 1
        if self._clean_run >= self._p.clear_run:
            self._declared = False
            self._votes.clear()
            return self._change("spoofing_cleared", w, None, "", 0)
        return None

    def _onset(self, w: WindowResult, count: int) -> tuple[Onset, str]:
        """Declared by a CUSUM (alone): where its sum last left zero, the earliest of those that fired;
        by votes: the first voting window in the history."""
        points = [
            cp for m in self._p.declare_immediate if w.flags.get(m, False) and (cp := w.change_points.get(m))
        ]
        if points:
            return min(points, key=lambda o: o.time_s), "cusum"
        return next(win for flag, win in self._votes if flag).where, "votes"

    def _change(
        self, kind: str, w: WindowResult, onset: Onset | None, source: str, count: int
    ) -> StateChange:
        return StateChange(
            kind=kind,
            time_s=w.center_time_s,
            lat_deg=w.lat_deg,
            lon_deg=w.lon_deg,
            center_index=w.center_index,
            onset_time_s=onset.time_s if onset else None,
            onset_lat_deg=onset.lat_deg if onset else None,
            onset_lon_deg=onset.lon_deg if onset else None,
            onset_index=onset.index if onset else None,
            onset_source=source,
            votes=count,
            of=len(self._votes),
            measures=tuple(m for m in self._declaring if w.flags.get(m, False)),
            fired={
                m: (w.measures.get(m, math.nan), self._p.thresholds[m])
                for m in self._declaring
                if w.flags.get(m, False)
            },
            immediate=kind == "spoofing_declared" and self.immediate(w) and count < self._p.votes,
        )

    @property
    def _declaring(self) -> tuple[str, ...]:
        return self._p.declare_measures + tuple(
            m for m in self._p.declare_immediate if m not in self._p.declare_measures
        )
