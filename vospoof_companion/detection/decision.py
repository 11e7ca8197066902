"""From flagged windows to a declaration (paper Step 7), and back to clear.

Default reading of the paper's "threshold of spoofing declaration k/2": spoofing is declared when at
least ceil(k/2) of the last k judged windows vote, a window voting when any (or all, configurable) of the
declaration measures flag it. Unjudged windows do not vote either way: blindness neither raises nor
clears an alarm.

The sequential tests (`declare_immediate`, the course, speed and turn CUSUMs) have already accumulated
their evidence over many windows: any of them over its threshold declares at once, and counts as a vote.

Once declared, it clears after `clear_run` consecutive clean judged windows *and* once every declaring
CUSUM has drained back to 0: the declaration is held while any evidence of the departure remains. A
clear therefore means the GPS has moved as the camera does for long enough to cancel what had
accumulated, and the next declaration needs a full threshold of new evidence (two windows at least,
each clipped), never a CUSUM still sitting near its threshold. A spoofer who holds a departure just
under the threshold keeps the alarm on instead of making it flap; one who wants it quiet has to make the
GPS agree with the camera. (Resetting the sums at a clear was the alternative: it throws away evidence a
spoofer can rebuild from zero on the same schedule, and lets one that stays just under the threshold
clear the alarm every `clear_run` windows.)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

from vospoof_companion.detection.course_speed import CUSUMS
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import ChangePoint, Onset, StateChange, WindowResult

ChangePoints = Callable[[str], ChangePoint | None] | None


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

    def update(self, w: WindowResult, change_point: ChangePoints = None) -> StateChange | None:
        """The window's vote; at a declaration by a CUSUM, `change_point(name)` is where its departure
        began (`CourseSpeed.change_point`)."""
        if not w.judged:
            return None
        v = self.vote(w)
        self._votes.append((v, w))
        if not self._declared:
            count = sum(1 for flag, _ in self._votes if flag)
            if count >= self._p.votes or self.immediate(w):
                self._declared = True
                self._clean_run = 0
                return self._change("spoofing_declared", w, *self._onset(w, change_point), count)
            return None
        self._clean_run = 0 if v else self._clean_run + 1
        if self._clean_run >= self._p.clear_run and self._drained(w):
            self._declared = False
            self._votes.clear()
            return self._change("spoofing_cleared", w, None, None, "", 0)
        return None

    def _drained(self, w: WindowResult) -> bool:
        """Every declaring CUSUM is back at 0 (a CUSUM at 0 is not among the window's measures; a
        per-window measure made immediate holds nothing over)."""
        return all(w.measures.get(m, 0.0) == 0.0 for m in self._p.declare_immediate if m in CUSUMS)

    def _onset(self, w: WindowResult, change_point: ChangePoints) -> tuple[Onset, float, str]:
        """The onset, the earliest it could be, and their source. Declared by a CUSUM: the change point
        of the one that fired by the most (the most evidence, the best fit), and the earliest lower bound
        of those that fired. By votes: the same from the CUSUMs beside the measures that voted (course's
        votes: course_cusum), which sum the same departure and hold evidence short of their threshold
        (a 3 deg survey redirection votes by course before course_cusum reaches 3 m); without one, the
        first voting window's centre and its start (its fake positions can be anywhere in it: a course
        vote's centre was 4.7 s before the onset on the surveys)."""
        fired = self._change_points(w, change_point, lambda m: w.flags.get(m, False))
        source = "cusum"
        if not fired:
            voted = {m for flag, win in self._votes if flag for m, f in win.flags.items() if f}
            fired = self._change_points(w, change_point, lambda m: m.removesuffix("_cusum") in voted)
        if fired:
            best = max(fired, key=lambda f: f[0])[1]
            return best.onset, min(cp.earliest_s for _, cp in fired), source
        first = next(win for flag, win in self._votes if flag)
        return first.where, first.start_time_s, "votes"

    def _change_points(
        self, w: WindowResult, change_point: ChangePoints, chosen: Callable[[str], bool]
    ) -> list[tuple[float, ChangePoint]]:
        """The chosen declaring CUSUMs' change points, each with its evidence (value over threshold)."""
        if change_point is None:
            return []
        return [
            (w.measures.get(m, 0.0) / self._p.thresholds[m], cp)
            for m in self._p.declare_immediate
            if chosen(m) and m in self._p.thresholds and (cp := change_point(m))
        ]

    def _change(
        self,
        kind: str,
        w: WindowResult,
        onset: Onset | None,
        earliest_s: float | None,
        source: str,
        count: int,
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
            onset_earliest_s=earliest_s,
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
