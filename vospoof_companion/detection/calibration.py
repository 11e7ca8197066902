"""Thresholds from clean flights: a high quantile (by default the largest value) each measure reached
while GPS was genuine, times a margin. Pure: fed window results, returns thresholds for `DetectorParams`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import WindowResult


def thresholds_from_clean(
    windows: Iterable[WindowResult],
    margin: float = 1.25,
    measures: Iterable[str] = MEASURES,
    quantile: float = 1.0,
) -> Mapping[str, float]:
    """`margin` x the `quantile` (1.0: the maximum) of each measure over judged clean windows.

    A quantile below 1 accepts that a few clean windows flag (at stops and turns, say): a declaration
    needs ceil(k/2) of k, so isolated flags do not declare. Raises if no window was judged.
    """
    names = tuple(measures)
    values: dict[str, list[float]] = {m: [] for m in names}
    for w in windows:
        if w.judged:
            for m in names:
                values[m].append(w.measures[m])
    if not values[names[0]]:
        raise ValueError("no judged window in the clean flights: cannot calibrate thresholds")
    return {m: float(np.quantile(v, quantile)) * margin for m, v in values.items()}
