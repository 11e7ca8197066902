"""The GNSS receiver's own spoofing flag as one more vote of a window, beside the camera's measures.

The receiver sees the RF (GNSS_INTEGRITY.spoofing_state: UNKNOWN 0, NOT_SPOOFED 1, MITIGATED 2,
DETECTED 3), the camera sees the ground; neither alone is the whole story. Each keyframe carries the
worst state any receiver reported since the keyframe before (None: no GNSS_INTEGRITY at all). A judged
window's measure `gnss_spoofing` is the worst over its keyframes, and it flags when that exceeds its
threshold (2: DETECTED; 1: MITIGATED too). It votes only where `declare.measures` names it, and, as
every vote, only in judged windows: it is not a measure of ours, so it is never calibrated.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import WindowResult

MEASURE = "gnss_spoofing"


def with_receiver_vote(w: WindowResult, states: Iterable[int | None], params: DetectorParams) -> WindowResult:
    """`w` with the receiver's measure and flag added (unchanged without a threshold or any state)."""
    threshold = params.thresholds.get(MEASURE)
    known = [s for s in states if s is not None]
    if threshold is None or not known or not w.judged:
        return w
    worst = float(max(known))
    return dataclasses.replace(
        w, measures={**w.measures, MEASURE: worst}, flags={**w.flags, MEASURE: worst > threshold}
    )
