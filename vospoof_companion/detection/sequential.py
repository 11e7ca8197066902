"""A two-sided CUSUM: small persistent departures add up, noise around zero does not; and where the
departure it accumulated began.

Page's cumulative sum: S+ <- max(0, S+ + x - allowance), S- <- max(0, S- - x - allowance). A departure
larger than the allowance grows one of the sums by its excess every sample, for as long as it lasts; a
genuine signal that wanders within the allowance keeps both sums near 0. Each sample is first clipped to
+-`clip`, so one outlier (a yaw sample from a turn, a GPS jump) adds at most `clip - allowance`: a
persistent departure still grows the sum without bound, an isolated one cannot declare alone.

The change point (a declaration's onset) is not where the sum last left zero: on noise the sum leaves
zero windows before a small departure begins, and keeps what it gathered (5-7.5 s early on surveys, 26 s
on a SITL jump). Each sample summarises a stretch of the track (`Span`: a window, or its newer half), so
a change at time tau reaches it in a known shape: a change of course or speed (the GPS displacements
turned or scaled from tau on) moves a window's value by the share of its stretch after tau (a ramp
over the windows that hold tau, then a plateau); a jump of the position (one GPS step) moves the value
of every window whose stretch holds tau, and of none after (a pulse). `estimate_change` fits both
shapes by least squares to the recent samples (a constant before tau, an unknown size added after it:
the maximum-likelihood change point under Gaussian noise) and keeps the better fit. Plain and fed in
order; no clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from vospoof_companion.detection.types import ChangePoint, Onset

# samples kept for the change point: a small departure takes tens of windows to declare (a 1 deg
# redirection on a survey, about 30), and the fit looks `lead` samples before the sum last left zero
HISTORY = 96
# the change point's lower bound: the earliest tau whose fit is within this many log-likelihood units of
# the best one's (2: about a 95 % interval)
BOUND_LOGLIK = 2.0


@dataclass(frozen=True)
class Span:
    """What one CUSUM sample summarises: the stretch of the track its value was measured over (data
    times) and the window's centre, a genuine fix while the change is after it."""

    start_s: float
    end_s: float
    where: Onset
    newest: Onset | None = None  # the window's newest keyframe


class Cusum:
    def __init__(self, allowance: float, clip: float = float("inf"), lead: int = 9) -> None:
        self.allowance = allowance
        self.clip = clip
        self.lead = lead
        self.high = 0.0
        self.low = 0.0
        self._history: deque[tuple[float, Span]] = deque(maxlen=HISTORY)
        self._since_zero = (0, 0)  # samples since the high (low) sum was last 0

    @property
    def value(self) -> float:
        """The larger of the two sums: how much evidence of a persistent departure, either sign."""
        return max(self.high, self.low)

    def update(self, x: float, span: Span | None = None, allowance: float | None = None) -> float:
        """Add the sample x, less `allowance` (the CUSUM's own where None: a sample measured over a
        stretch of its own length and duration may have its own)."""
        raw, x = x, min(self.clip, max(-self.clip, x))
        allowance = self.allowance if allowance is None else allowance
        self.high = max(0.0, self.high + x - allowance)
        self.low = max(0.0, self.low - x - allowance)
        hi, lo = self._since_zero
        self._since_zero = (hi + 1 if self.high > 0 else 0, lo + 1 if self.low > 0 else 0)
        if span is not None:
            self._history.append((raw, span))
        return self.value

    def reset(self) -> None:
        """Back to no evidence (a new flight segment): the sums and the history."""
        self.high = self.low = 0.0
        self._since_zero = (0, 0)
        self._history.clear()

    @property
    def change_point(self) -> ChangePoint | None:
        """Where the departure the larger sum holds began (`estimate_change` over the samples since that
        sum last left zero and `lead` before); None while both sums are 0 or no sample had a span."""
        if self.value == 0.0:
            return None
        sign, since = (1.0, self._since_zero[0]) if self.high >= self.low else (-1.0, self._since_zero[1])
        recent = list(self._history)[-(since + self.lead) :]
        if not recent:
            return None
        return estimate_change([x for x, _ in recent], [s for _, s in recent], sign, self.clip)


def estimate_change(xs: list[float], spans: list[Span], sign: float, clip: float) -> ChangePoint | None:
    """The maximum-likelihood change time of the samples `xs` (the departures as measured, before the
    CUSUM clipped them to +-`clip`) whose stretches are `spans`, for a departure of sign `sign`. Two
    shapes are fitted at every candidate time (the keyframe times of the stretches and the midpoints
    between them, from the first sample's centre on): a ramp to a plateau (course or speed changed at
    tau; a steady drift of the position is one too) and a pulse (the position jumped at tau), each by
    least squares with its size and an offset common to all samples (the learned reference's own error,
    which noise leaves in it); each residual's square is then capped at `clip` squared, so that an
    outlier costs no more than it could add to the sum. The time is the best fit's; its place the last
    keyframe at or before it, the last fix known genuine; its lower bound the earliest candidate of the
    same shape within `BOUND_LOGLIK` of the best, the noise's variance taken from what the best fit
    leaves."""
    return estimate_joint([Series(xs, spans, clip)], sign)


@dataclass(frozen=True)
class Series:
    """One measure's samples of a departure (as measured, unclipped), their stretches and their clip."""

    xs: list[float]
    spans: list[Span]
    clip: float


def estimate_joint(series: list[Series], sign: float) -> ChangePoint | None:
    """One change time fitted to several measures of the same departure at once (`estimate_change`'s
    fit for each, on common candidate times): each series' cost is divided by its own noise variance
    (what its best fit leaves), so that the sum is the joint log-likelihood's, and its minimum is the
    change. Two measures with independent errors (course's steps, each counted once, and its windows,
    whose overlap averages out a step's noise) pull the fit where both see the departure, where either
    alone is pulled by its own noise; the lower bound is the earliest candidate within `BOUND_LOGLIK`
    of the best."""
    series = [s for s in series if s.xs]
    if not series:
        return None
    first = min(s.spans[0].where.time_s for s in series)
    knots = np.unique(
        np.concatenate(
            [[t for sp in s.spans for t in (sp.start_s, sp.end_s, sp.where.time_s)] for s in series]
        )
    )
    knots = knots[knots >= first]
    tau = np.sort(np.concatenate([knots, (knots[1:] + knots[:-1]) / 2]))
    total = np.zeros((2, len(tau)))
    null = 0.0
    for s in series:
        cost, offset_only = _costs(s, tau, sign)
        var = max(float(cost.min()) / max(len(s.xs) - 3, 1), 1e-12)  # the noise's, from the best fit
        total += cost / var
        null += offset_only / var
    i, j = np.unravel_index(int(np.argmin(total)), total.shape)
    best = float(total[i, j])
    if not best < null:  # no change explains more than an offset
        return None
    plausible = tau[total[i] <= best + 2.0 * BOUND_LOGLIK]
    return ChangePoint(_place([sp for s in series for sp in s.spans], float(tau[j])), float(plausible.min()))


def _costs(s: Series, tau: np.ndarray, sign: float) -> tuple[np.ndarray, float]:
    """The series' least-squares cost (shape: ramp, pulse; candidate) of a change at each `tau`, its
    size of sign `sign` and its offset in closed form, each residual's square capped at the clip's;
    and the cost of an offset alone."""
    x = np.asarray(s.xs, dtype=np.float64)
    start = np.array([sp.start_s for sp in s.spans])
    end = np.array([sp.end_s for sp in s.spans])
    width = np.maximum(end - start, 1e-9)[:, None]
    shapes = np.stack(
        [
            np.clip((end[:, None] - tau) / width, 0.0, 1.0),  # ramp: the share of the stretch after tau
            ((start[:, None] < tau) & (tau <= end[:, None])).astype(np.float64),  # pulse: it holds tau
        ]
    )  # (shape, sample, tau)
    centred = shapes - shapes.mean(axis=1, keepdims=True)  # (shape, sample, tau)
    spread = np.einsum("kit,kit->kt", centred, centred)
    size = np.einsum("kit,i->kt", centred, x - x.mean()) / np.where(spread > 0, spread, 1.0)
    size = np.where(size * sign > 0, size, 0.0)
    residual = x[None, :, None] - size[:, None, :] * shapes
    sq = (residual - residual.mean(axis=1, keepdims=True)) ** 2
    if math.isfinite(s.clip):  # an outlier costs at most what it could add to the sum
        np.minimum(sq, s.clip * s.clip, out=sq)
    return sq.sum(axis=1), float(((x - x.mean()) ** 2).sum())


def _place(spans: list[Span], tau: float) -> Onset:
    """The estimated change at `tau`, placed at the last keyframe at or before it (the windows' centres
    and newest keyframes): the last fix known genuine."""
    fixes = [s.where for s in spans] + [s.newest for s in spans if s.newest is not None]
    at = max((o for o in fixes if o.time_s <= tau), key=lambda o: o.time_s)
    return Onset(at.index, tau, at.lat_deg, at.lon_deg)
