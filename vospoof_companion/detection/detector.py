"""The incremental detector (`Detector.update`) and its batch twin (`detect_flight`).

A window centred on keyframe i needs (k-1)/2 keyframes after i, so the window for keyframe i comes
out when keyframe i + (k-1)/2 is fed: that delay is inherent to the method (paper Section 4).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence

from vospoof_companion.detection.course_speed import CourseSpeed
from vospoof_companion.detection.decision import Declarer
from vospoof_companion.detection.params import DetectorParams, shipped
from vospoof_companion.detection.receiver import with_receiver_vote
from vospoof_companion.detection.types import DetectorOutput, Keyframe, WindowResult
from vospoof_companion.detection.window import RingArrays, judge_window, to_arrays


class Detector:
    """Fed keyframes one at a time, in time order; holds only the last k of them."""

    def __init__(self, params: DetectorParams | None = None) -> None:
        self.params = params or shipped()
        self._ring = RingArrays(self.params.window, self.params)
        self._declarer = Declarer(self.params)
        self._course_speed = CourseSpeed(self.params)
        self._last_time: float | None = None
        self._receiver: deque[int | None] = deque(maxlen=self.params.window)
        self._receiver_seen = False

    @property
    def declared(self) -> bool:
        return self._declarer.declared

    def update(self, kf: Keyframe) -> DetectorOutput:
        if self._last_time is not None and not kf.time_s > self._last_time:
            raise ValueError(
                f"keyframe {kf.index} at {kf.time_s} is not after the previous one "
                f"({self._last_time}); keyframes must arrive in time order"
            )
        self._last_time = kf.time_s
        self._ring.push(kf)
        self._receiver.append(kf.gnss_spoofing)
        self._receiver_seen |= kf.gnss_spoofing is not None
        if not self._ring.full():
            return DetectorOutput()
        w = judge_window(self._ring.window(), self.params)
        if self._receiver_seen:
            w = with_receiver_vote(w, self._receiver, self.params)
        return _decide(w, self._course_speed, self._declarer)


def detect_flight(
    keyframes: Iterable[Keyframe], params: DetectorParams | None = None
) -> list[DetectorOutput]:
    """Judge a whole recorded flight at once: flatten once, slice every window, then decide in order.

    Gives exactly what feeding `Detector.update` one keyframe at a time gives (a test holds this);
    it returns only the outputs that carry a window.
    """
    p = params or shipped()
    kfs: Sequence[Keyframe] = list(keyframes)
    arrays = to_arrays(kfs, p)
    declarer, course_speed = Declarer(p), CourseSpeed(p)
    receiver = [kf.gnss_spoofing for kf in kfs]
    seen = any(s is not None for s in receiver)
    out = []
    for start in range(len(kfs) - p.window + 1):
        w = judge_window(arrays.window(start, start + p.window), p)
        if seen:
            w = with_receiver_vote(w, receiver[start : start + p.window], p)
        out.append(_decide(w, course_speed, declarer))
    return out


def _decide(w: WindowResult, course_speed: CourseSpeed, declarer: Declarer) -> DetectorOutput:
    """The sequential part shared by both paths: course and speed against their references, then the
    declaration."""
    w = course_speed.update(w)
    return DetectorOutput(
        window=w,
        change=declarer.update(w, course_speed.change_point),
        learned=course_speed.just_learned or None,
        not_learned=course_speed.not_learned or None,
    )
