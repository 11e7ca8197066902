"""The GPS-to-camera time offset, estimated over the trusted period.

A GPS fix describes a moment 100-300 ms before its time stamp, and the camera has its own delay. A wrong
offset shifts every GPS position along the track by speed x error: harmless on a straight line at
constant speed, but at accelerations, stops and turns the GPS track's shape no longer matches the
camera's, and the measures rise. So the offset is the one that makes the trusted windows agree best:
the trusted keyframes are re-judged with their GPS positions taken at each candidate offset, and the
candidate with the smallest mean SEDCP per point (in metres) wins, if it beats the configured offset
clearly; on a straight constant-speed line the offset is not observable and the configured one stays.

Pure: fed keyframes and fixes with their times, no clock.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.detection.window import judge_window, to_arrays
from vospoof_companion.pipeline.telemetry import GpsSample, Series, interpolate_gps
from vospoof_companion.pipeline.timing import valley_half_width


@dataclass(frozen=True)
class LagParams:
    """`gps.estimate_latency` (defaults: config/default.yaml)."""

    enabled: bool
    min_s: float  # the search range of the total GPS latency
    max_s: float
    step_s: float
    trusted_s: float  # keyframes of this long after the first one are used
    min_gain: float = 0.05  # the best offset must cut the cost by this fraction, or the configured stays


@dataclass(frozen=True)
class LagEstimate:
    latency_s: float  # the total GPS latency to apply
    observable: bool  # False: the trusted period could not tell (straight, constant speed)
    cost_m: float  # mean SEDCP per point at the chosen latency, metres
    configured_cost_m: float
    windows: int
    # how far off latency_s may be, from the cost curve (`pipeline/timing.py`); nan when not observable
    uncertainty_s: float = math.nan


class LagEstimator:
    """Collects the trusted period's keyframes and fixes (as stamped: a candidate latency L takes each
    keyframe's GPS position at the stamp time keyframe time + L)."""

    def __init__(
        self, params: LagParams, detector: DetectorParams, configured_s: float, max_gap_s: float
    ) -> None:
        self.p, self._det, self._configured, self._max_gap = params, detector, configured_s, max_gap_s
        self._gps: Series[GpsSample] = Series(params.trusted_s + 30.0)
        self._kfs: list[Keyframe] = []
        self.result: LagEstimate | None = None

    @property
    def collecting(self) -> bool:
        return self.p.enabled and self.result is None

    def add_gps(self, s: GpsSample) -> None:
        if self.collecting:
            self._gps.add(s)

    def add_keyframe(self, kf: Keyframe) -> LagEstimate | None:
        """Feed a keyframe; returns the estimate once, when the trusted period is complete."""
        if not self.collecting:
            return None
        self._kfs.append(kf)
        if kf.time_s - self._kfs[0].time_s < self.p.trusted_s:
            return None
        self.result = self._estimate()
        self._kfs, self._gps = [], Series(1.0)
        return self.result

    def _estimate(self) -> LagEstimate:
        n = int(round((self.p.max_s - self.p.min_s) / self.p.step_s)) + 1
        candidates = [self.p.min_s + i * self.p.step_s for i in range(n)]
        configured = self._cost(self._configured)
        costs = [self._cost(c) for c in candidates]
        finite = [(c, lat) for c, lat in zip(costs, candidates, strict=True) if np.isfinite(c[0])]
        if not finite or not np.isfinite(configured[0]):
            return LagEstimate(self._configured, False, configured[0], configured[0], configured[1])
        (best, windows), lat = min(finite, key=lambda x: x[0][0])
        observable = best <= (1.0 - self.p.min_gain) * configured[0]
        curve = np.array([c[0] if np.isfinite(c[0]) else np.inf for c in costs])
        spread = (
            valley_half_width(np.array(candidates), curve, candidates.index(lat)) if observable else math.nan
        )
        return LagEstimate(
            lat if observable else self._configured,
            observable,
            best if observable else configured[0],
            configured[0],
            windows,
            spread,
        )

    def _cost(self, latency_s: float) -> tuple[float, int]:
        """Mean SEDCP per point (metres) over the trusted windows, GPS taken `latency_s` before stamps."""
        kfs = [
            dataclasses.replace(kf, gps=interpolate_gps(self._gps, kf.time_s + latency_s, self._max_gap))
            for kf in self._kfs
        ]
        arrays, k = to_arrays(kfs, self._det), self._det.window
        per_point = [
            w.sedcp_m / k
            for s in range(len(kfs) - k + 1)
            if (w := judge_window(arrays.window(s, s + k), self._det)).judged and w.sedcp_m is not None
        ]
        return (float(np.mean(per_point)) if len(per_point) >= 3 else float("nan")), len(per_point)
