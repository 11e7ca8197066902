"""How well the camera-to-GPS time offset is known: what decides whether turns are judged.

The offset is the camera clock's (`camera.clock_offset_s`, or estimated from the camera's rotation
against ATTITUDE yaw: `pipeline/clock.py`) plus the GPS latency (`gps.latency_s`, or estimated over the
trusted period: `pipeline/lag.py`). In a turn, an offset error of dt turns the GPS course by the turn
rate times dt, and where the turn rate or the speed changes, the heading change per step too; so the
turn check runs only where the sum of the two uncertainties is within `detector.turn.max_timing_s`.

Each estimator's uncertainty comes from its own cost curve: the offsets whose cost is within
`COST_RISE` of the best one's are ones it cannot tell from the best (the latency estimator already
calls a 5 % cut the least that counts), so the uncertainty is how far the farthest of them is from the
best, plus half the grid step. A configured offset is known exactly (the user has said so). Pure: no
clock; the pipeline stamps each keyframe with the bound in force (`Keyframe.timing_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.pipeline.events import ClockAligned

# a cost within this fraction of the best is one the estimator cannot tell from it (LagParams.min_gain)
COST_RISE = 0.05


@dataclass(frozen=True)
class OffsetKnown:
    """One part of the camera-to-GPS time offset: how well it is known (None: not known), and how."""

    uncertainty_s: float | None
    source: str  # configured | estimated | search range | synthetic | recorded | unknown
    why: str = ""  # when not known: why

    @classmethod
    def unknown(cls, why: str) -> OffsetKnown:
        return cls(None, "unknown", why)


@dataclass(frozen=True)
class TimingStatus:
    """Whether turns are judged now, from the two parts; `why` says what is missing or too loose."""

    camera_clock: OffsetKnown
    gps_latency: OffsetKnown
    max_s: float

    @property
    def bound_s(self) -> float | None:
        """The sum of the two uncertainties (a bound on the offset's error); None if either is unknown."""
        c, g = self.camera_clock.uncertainty_s, self.gps_latency.uncertainty_s
        return None if c is None or g is None else c + g

    @property
    def on(self) -> bool:
        b = self.bound_s
        return b is not None and b <= self.max_s

    @property
    def why(self) -> str:
        if self.on:
            return ""
        for name, part in (("camera clock", self.camera_clock), ("GPS latency", self.gps_latency)):
            if part.uncertainty_s is None:
                return f"{name} offset not known: {part.why}"
        b = self.bound_s or 0.0
        return f"time offset known to {1000 * b:.0f} ms, {1000 * self.max_s:.0f} ms needed"


def clock_known(c: ClockAligned) -> OffsetKnown:
    """The camera clock's part, from its alignment (`ClockAligned.uncertainty_s`: 0 configured, the
    cost curve's when estimated, nan when not known)."""
    if math.isfinite(c.uncertainty_s):
        return OffsetKnown(c.uncertainty_s, c.source)
    if not c.observable:
        return OffsetKnown.unknown(c.why)
    if c.source == "recorded":
        return live_clock_known(None)
    return OffsetKnown.unknown("the clock alignment's cost curve does not bound it")


def live_clock_known(configured_s: float | None) -> OffsetKnown:
    """The live daemon's camera clock (and so a recording's): the camera's capture delay against the
    telemetry's time base is known only where configured; the daemon's own estimate is reported, not
    applied, so that a recording replays exactly."""
    if configured_s is not None:
        return OffsetKnown(0.0, "configured")
    return OffsetKnown.unknown("the live camera's clock offset is not configured (camera.clock_offset_s)")


def search_range_known(applied_s: float, min_s: float, max_s: float) -> OffsetKnown:
    """The GPS latency's part where no estimate bounds it better: the latency estimator's search range
    (`gps.estimate_latency.min_s` .. `max_s`) is where the user says the receiver's latency lies, so
    the error of the one applied is at most its distance to the farther end (0.3 s for the default
    0.1 s in 0 .. 0.4 s). Used while the latency is being estimated, where the flight could not tell
    it, and where SEDCP chose it: its cost curve is GPS noise, and on the simulated orbit it chose
    0.24 s against a true 0.10 s while its curve said 130 ms. Too loose for every turn
    (`max_timing_s`), it is what the per-pair timing gate (`detection/window.py`,
    `_timing_error_deg`) judges steady turns with. An applied latency outside the range: not known."""
    if not min_s <= applied_s <= max_s:
        return OffsetKnown.unknown(
            f"the latency applied ({applied_s:.2f} s) is outside the search range {min_s:.2f}-{max_s:.2f} s"
        )
    return OffsetKnown(max(applied_s - min_s, max_s - applied_s), "search range")


def valley_half_width(offsets: NDArray[np.float64], costs: NDArray[np.float64], best: int) -> float:
    """How far from offsets[best] the cost stays within `COST_RISE` of its minimum (contiguously, on
    the wider side), plus half a grid step: the estimate's uncertainty. inf where the best or that
    valley reaches an end of the curve (the curve cannot bound it: a GPS latency above the search's
    `max_s` has its best at the end, still falling)."""
    if len(costs) < 2 or best in (0, len(costs) - 1):
        return math.inf  # a best at the end of the search may lie beyond it
    limit = costs[best] * (1.0 + COST_RISE)
    ok = np.isfinite(costs) & (costs <= limit)
    lo = hi = best
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(costs) - 1 and ok[hi + 1]:
        hi += 1
    if lo == 0 or hi == len(costs) - 1:
        return math.inf
    step = float(offsets[1] - offsets[0])
    return max(float(offsets[best] - offsets[lo]), float(offsets[hi] - offsets[best])) + step / 2
