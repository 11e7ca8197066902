"""Dissimilarity measures between two 2D trajectories (paper Eq. 7-14).

Trajectories are complex arrays (x + iy). The HOD azimuth is measured from +Y clockwise (Eq. 9,
`atan2(dx, dy)`), and each displacement is split between its two nearest bins by angular distance:
the paper's Eq. 10 prints `(BN - 1) x BI` where the angle of the bin being filled is meant (see
`../shared/paper/NOTES.md`); the last bin's neighbour wraps to the first.
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Sequence
from typing import cast

import numpy as np
from numpy.typing import NDArray

ComplexArray = NDArray[np.complex128]
FloatArray = NDArray[np.float64]


def sedcp(ct: ComplexArray, tgt: ComplexArray) -> float:
    """Sum of Euclidean distances between corresponding points (Eq. 7)."""
    return float(np.abs(tgt - ct).sum())


def hod(points: ComplexArray, bins: int = 8) -> FloatArray:
    """The paper's modified Histogram of Oriented Displacements (Eq. 8-12) of a trajectory.

    `points` may be (n,) for one trajectory or (m, n) for m trajectories (one histogram per row).
    """
    pts = np.atleast_2d(points)
    out = hod_of_displacements(pts[:, 1:] - pts[:, :-1], bins)
    return out if np.ndim(points) == 2 else out[0]


def hod_of_displacements(d: ComplexArray, bins: int = 8) -> FloatArray:
    """HOD rows from displacement rows (m, n-1)."""
    return hod_from_polar(np.arctan2(d.real, d.imag), np.abs(d), bins)


def hod_from_polar(azimuth: FloatArray, length: FloatArray, bins: int = 8) -> FloatArray:
    """HOD rows from the displacements' azimuths (radians clockwise from +Y) and lengths, (m, n-1)
    each: the window's hot path, which needs both for other things too, so written with few numpy calls
    (on arrays this small each call's overhead is most of its cost). Each row's positions are offset
    into a range of their own (`_bin_tables`), so one truncation floors them all and one lookup gives
    both bins of every displacement, the row's wrap included, for a single `bincount`."""
    rows = azimuth.shape[0]
    offsets, bin_of = _bin_tables(rows, bins)
    pos = azimuth * (bins / (2.0 * math.pi))
    pos += offsets
    frac, lower = np.modf(pos)
    weights = np.empty((2, *pos.shape))  # to the lower bin, to the upper one
    np.multiply(length, frac, out=weights[1])
    np.subtract(length, weights[1], out=weights[0])
    index = bin_of.take(lower.astype(np.intp), axis=1, mode="clip")  # a NaN azimuth: NaN weights
    out = np.bincount(index.reshape(-1), weights.reshape(-1), rows * bins)
    return cast(FloatArray, out.reshape(rows, bins))


@functools.cache
def _bin_tables(rows: int, bins: int) -> tuple[FloatArray, NDArray[np.intp]]:
    """Row r's positions (azimuth in bins, in [-bins/2, bins/2]) are moved to [2 r bins + bins/2,
    2 r bins + 3 bins/2]: positive, so truncation is the floor, and apart from the other rows'. Then
    `bin_of[0, v]` is the flat output index of the lower bin at truncated position v and `bin_of[1, v]`
    that of the upper one, which for the last bin is the first (Eq. 12)."""
    offsets = (np.arange(rows, dtype=np.float64) * (2.0 * bins) + bins)[:, None]
    v = np.arange(2 * rows * bins + 1)
    row, b = v // (2 * bins), v % bins
    bin_of = np.stack((row * bins + b, row * bins + (b + 1) % bins)).astype(np.intp)
    return offsets, bin_of


def hod_ad(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle distance between histograms (Eq. 13), in [0, 1].

    Computed as 2 atan2(|u - v|, |u + v|) of the unit vectors, which equals acos(<u, v>) but keeps its
    precision for the tiny angles the 0.002 threshold is about. Two empty histograms are identical (0);
    an empty one against a non-empty one is as far apart as two non-negative histograms can be (0.5).
    Plain floats, `math.dist` and `math.hypot`: for a few bins that beats numpy's per-call overhead.
    """
    na, nb = math.hypot(*a), math.hypot(*b)
    if na == 0.0 and nb == 0.0:
        return 0.0
    if na == 0.0 or nb == 0.0:
        return 0.5
    u = [x / na for x in a]
    v = [y / nb for y in b]
    return 2.0 * math.atan2(math.dist(u, v), math.hypot(*map(operator.add, u, v))) / math.pi


def hod_td(a: Sequence[float], b: Sequence[float]) -> float:
    """Taxicab distance between histograms (Eq. 14)."""
    return sum(map(abs, map(operator.sub, a, b)))
