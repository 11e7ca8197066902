"""The camera's clock against the telemetry's, from what the camera saw turn.

A companion stamps frames with its own clock; the autopilot stamps telemetry with its boot time, mapped
to some wall clock by SYSTEM_TIME (GPS-derived on ArduPilot) or by reception. The two can be seconds
apart (a Raspberry Pi has no real-time clock; a tlog's SYSTEM_TIME runs 1-2 s behind the recorder's), and
GPS time is the one clock a spoofer sets. So the offset is estimated from signals a spoofer does not
touch: the camera's own rotation about its optical axis (VO, `TrackResult.heading_rad`) against the
autopilot's yaw (ATTITUDE, the gyros and compass). While the vehicle turns, the two headings differ by
a constant only at the right offset.

`offset_s` is what to add to a frame's time to put it on the telemetry's time base. Pure: fed samples
with their times.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.pipeline.timing import valley_half_width

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ClockParams:
    # the offsets searched: -max .. +max (a tlog's SYSTEM_TIME runs 1-2 s behind its recorder's clock in
    # SITL, 16 s in one public log); a clock further off needs a rough --clock-offset first
    max_offset_s: float = 30.0
    min_turn_deg: float = 60.0  # the camera must have turned this much in all (sum of |changes|)
    coarse_step_s: float = 0.02
    fine_step_s: float = 0.001
    # the best offset must fit this much better than the median offset, or the flight cannot tell
    min_contrast: float = 4.0
    max_samples: int = 20_000  # of each kind, the newest kept (a long flight without a turn)


@dataclass(frozen=True)
class ClockOffset:
    offset_s: float  # telemetry time = frame time + offset_s
    observable: bool  # False: too little rotation (or no clear best), offset_s is then 0
    turn_deg: float  # how much the camera turned over the frames used
    residual_deg: float  # RMS heading disagreement at the offset
    frames: int
    why: str = ""  # when not observable, why
    # how far off offset_s may be (`pipeline/timing.py`: the cost curve's valley); nan when not observable
    uncertainty_s: float = math.nan
    # what it was told from: "heading" (the camera's rotation against the yaw, here) or "sway" (a
    # strapdown camera's image shifts against the roll and pitch, `pipeline/sway_clock.py`)
    method: str = "heading"


class ClockOffsetEstimator:
    """Collect frames' headings and the autopilot's yaw; `estimate()` when enough turning was seen."""

    def __init__(self, params: ClockParams | None = None) -> None:
        self.p = params or ClockParams()
        self._frames: deque[tuple[float, float, int]] = deque(maxlen=self.p.max_samples)  # t, yaw, chain
        self._att: deque[tuple[float, float]] = deque(maxlen=self.p.max_samples)  # (time, yaw deg)
        self._turn = 0.0

    def add_frame(self, time_s: float, heading_rad: float | None, chain: int) -> None:
        if heading_rad is None:
            return
        yaw = -math.degrees(heading_rad)  # VO turns counter-clockwise positive, the compass clockwise
        if self._frames and self._frames[-1][2] == chain:
            self._turn += abs(yaw - self._frames[-1][1])
        self._frames.append((time_s, yaw, chain))

    def add_attitude(self, time_s: float, yaw_deg: float) -> None:
        self._att.append((time_s, yaw_deg))

    @property
    def turn_deg(self) -> float:
        return self._turn

    def costs_at(self, offsets: FloatArray) -> FloatArray:
        """The heading's cost (`_costs`) at these offsets, however little the camera turned (inf where
        it cannot be computed): to choose between offsets another estimate cannot tell apart."""
        if len(self._att) < 10 or len(self._frames) < 10:
            return np.full(len(offsets), np.inf)
        t_att, yaw_att, fr = self._arrays()
        chains = np.unique(fr[:, 2], return_inverse=True)[1]
        return _costs(offsets, fr[:, 0], fr[:, 1], chains, t_att, yaw_att)

    def _arrays(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The attitude's times and unwrapped yaw (degrees), in time order, and the frames (time,
        heading, chain) as an array."""
        att = np.array(sorted(self._att))
        return att[:, 0], np.degrees(np.unwrap(np.radians(att[:, 1]))), np.array(self._frames)

    def estimate(self) -> ClockOffset:
        p = self.p
        if len(self._att) < 10 or len(self._frames) < 10:
            return ClockOffset(
                0.0, False, self._turn, math.nan, len(self._frames), "too few frames or ATTITUDE"
            )
        t_att, yaw_att, fr = self._arrays()
        same_chain = np.diff(fr[:, 2]) == 0
        turn = float(np.sum(np.abs(np.diff(fr[:, 1]))[same_chain]))
        if turn < p.min_turn_deg:
            why = f"the camera turned {turn:.0f} deg, {p.min_turn_deg:.0f} needed"
            return ClockOffset(0.0, False, turn, math.nan, len(fr), why)
        chains = np.unique(fr[:, 2], return_inverse=True)[1]
        coarse = np.arange(-p.max_offset_s, p.max_offset_s + 1e-9, p.coarse_step_s)
        costs = _costs(coarse, fr[:, 0], fr[:, 1], chains, t_att, yaw_att)
        i_best = int(np.argmin(costs))
        best = float(coarse[i_best])
        if i_best in (0, len(coarse) - 1) or not np.isfinite(costs[[i_best - 1, i_best + 1]]).all():
            why = f"the best offset is at the edge of the +-{p.max_offset_s:g} s searched"
            return ClockOffset(0.0, False, turn, math.sqrt(float(costs[i_best])), len(fr), why)
        fine = np.arange(best - 2 * p.coarse_step_s, best + 2 * p.coarse_step_s + 1e-12, p.fine_step_s)
        fine_costs = _costs(fine, fr[:, 0], fr[:, 1], chains, t_att, yaw_att)
        i = int(np.argmin(fine_costs))
        offset, cost = float(fine[i]), float(fine_costs[i])
        contrast = float(np.median(costs[np.isfinite(costs)])) / max(cost, 1e-12)
        if contrast < p.min_contrast:
            why = f"no clear best offset (contrast {contrast:.1f}, {p.min_contrast:g} needed)"
            return ClockOffset(0.0, False, turn, math.sqrt(cost), len(fr), why)
        rival = alias_minimum(coarse, costs, best)
        if rival is not None and costs[rival] < p.min_contrast * max(cost, 1e-12):
            why = (
                f"turns repeat: offsets {best:+.2f} s and {coarse[rival]:+.2f} s fit alike "
                "(give a rough camera.clock_offset_s, or fly a turn off the pattern)"
            )
            return ClockOffset(0.0, False, turn, math.sqrt(cost), len(fr), why)
        spread = valley_half_width(fine, fine_costs, i)
        if math.isinf(spread):  # wider than the fine search: the coarse curve bounds it
            spread = valley_half_width(coarse, costs, i_best)
        return ClockOffset(offset, True, turn, math.sqrt(cost), len(fr), uncertainty_s=spread)


def alias_minimum(offsets: FloatArray, costs: FloatArray, best: float, ridge: float = 2.0) -> int | None:
    """The lowest local minimum of the cost in a valley of its own (a cost `ridge` times higher
    between it and the best): a periodic flight's alias, if any. Ripples in the best one's valley
    (a slow turn's) do not count."""
    rivals = alias_minima(offsets, costs, best, ridge)
    return rivals[0] if rivals else None


def alias_minima(offsets: FloatArray, costs: FloatArray, best: float, ridge: float = 2.0) -> list[int]:
    """Every such minimum (`alias_minimum`), the lowest first."""
    c = costs
    i_best = int(np.argmin(np.abs(offsets - best)))
    minima = np.flatnonzero((c[1:-1] <= c[:-2]) & (c[1:-1] <= c[2:]) & np.isfinite(c[1:-1])) + 1
    rivals = []
    for i in (int(m) for m in minima):
        lo, hi = min(i, i_best), max(i, i_best)
        between = c[lo : hi + 1]
        peak = float(np.max(between[np.isfinite(between)]))
        if i != i_best and peak > ridge * max(float(c[i]), float(c[i_best])):
            rivals.append(i)
    return sorted(rivals, key=lambda i: float(c[i]))


def _costs(
    offsets: FloatArray,
    t: FloatArray,
    cam_yaw: FloatArray,
    chains: NDArray[np.intp],
    t_att: FloatArray,
    yaw_att: FloatArray,
) -> FloatArray:
    """Mean squared heading disagreement (deg^2) at each offset, each chain's constant removed, over
    the frames the attitude covers at that offset (inf where fewer than half are covered)."""
    out = np.full(len(offsets), np.inf)
    n_chains = int(chains.max()) + 1
    for j, d in enumerate(offsets):
        valid = (t + d >= t_att[0]) & (t + d <= t_att[-1])
        if valid.sum() < max(10, len(t) // 2):
            continue
        c = chains[valid]
        diff = np.interp(t[valid] + d, t_att, yaw_att) - cam_yaw[valid]
        counts = np.bincount(c, minlength=n_chains)
        mean = np.bincount(c, weights=diff, minlength=n_chains) / np.maximum(counts, 1)
        r = diff - mean[c]
        out[j] = float(np.mean(r * r))
    return out
