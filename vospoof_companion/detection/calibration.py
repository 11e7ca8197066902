"""Thresholds from clean flights: a high quantile (by default the largest value) each measure reached
while GPS was genuine, times a margin. Pure: fed window results, returns thresholds for `DetectorParams`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import WindowResult

# Calibrated thresholds never go below these: a CUSUM that stayed at 0 on the clean flights would
# otherwise get a threshold of 0, and fire on its first positive step.
FLOORS = {
    "course": 0.5,
    "course_cusum": 2.0,  # metres: a clean flight's GPS wanders across its track by a metre or so
    "speed": 0.015,
    "speed_cusum": 2.0,  # metres: a clean flight's GPS track is a metre or two longer or shorter
    "turn": 0.5,
    "turn_cusum": 1.0,  # metres: one clean run of turning pairs adds 0.4-0.5 m of GPS error
}


def thresholds_from_clean(
    windows: Iterable[WindowResult],
    margin: float = 1.25,
    measures: Iterable[str] = MEASURES,
    quantile: float = 1.0,
) -> Mapping[str, float]:
    """`margin` x the `quantile` (1.0: the maximum) of each measure over judged clean windows.

    A quantile below 1 accepts that a few clean windows flag (at stops and turns, say): a declaration
    needs ceil(k/2) of k, so isolated flags do not declare. A measure no window carried (course and
    speed without ATTITUDE or altitude) is left out. Raises if no window was judged.
    """
    names = tuple(measures)
    values: dict[str, list[float]] = {m: [] for m in names}
    judged = 0
    for w in windows:
        if w.judged:
            judged += 1
            for m in names:
                if m in w.measures:
                    values[m].append(w.measures[m])
    if not judged:
        raise ValueError("no judged window in the clean flights: cannot calibrate thresholds")
    return {
        m: max(FLOORS.get(m, 0.0), float(np.quantile(v, quantile)) * margin) for m, v in values.items() if v
    }
