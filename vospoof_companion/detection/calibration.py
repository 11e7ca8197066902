"""Thresholds from clean flights: the largest value each measure reached while GPS was genuine,
times a margin. Pure: fed window results, returns a thresholds mapping for `DetectorParams`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import WindowResult


def thresholds_from_clean(
    windows: Iterable[WindowResult], margin: float = 1.25, measures: Iterable[str] = MEASURES
) -> Mapping[str, float]:
    """`margin` x the maximum of each measure over judged clean windows; raises if none was judged."""
    names = tuple(measures)
    peak = dict.fromkeys(names, 0.0)
    judged = 0
    for w in windows:
        if not w.judged:
            continue
        judged += 1
        for m in names:
            peak[m] = max(peak[m], w.measures[m])
    if judged == 0:
        raise ValueError("no judged window in the clean flights: cannot calibrate thresholds")
    return {m: peak[m] * margin for m in names}
