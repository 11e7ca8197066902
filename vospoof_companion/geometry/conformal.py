"""The 2D conformal (similarity) transform of the paper's Eq. 5: TG = X0 + rho R(phi) G.

Points are complex numbers (x + iy) so that rotation-and-scale is a single complex factor
`a = rho * exp(i phi)`; this keeps the fit exact, short and fast. A fit whose control points coincide
(hover, a closed loop) is reported as `None`, never as a division by zero or a NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class Similarity2D:
    """Maps source points onto target points: target = translation + scale * R(rotation) * source."""

    a: complex  # scale * exp(i * rotation)
    translation: complex

    @property
    def scale(self) -> float:
        return abs(self.a)

    @property
    def rotation_rad(self) -> float:
        """Counter-clockwise rotation from the source frame to the target frame, in (-pi, pi]."""
        return math.atan2(self.a.imag, self.a.real)

    def apply(self, points: ComplexArray) -> ComplexArray:
        return self.translation + self.a * points


def fit_endpoints(src: ComplexArray, dst: ComplexArray, min_span: float) -> Similarity2D | None:
    """Fit on the first and last points, as the paper does.

    `min_span` is the smallest usable distance between the two source control points (same units
    as `src`); below it the transform is undetermined and None is returned.
    """
    return similarity_from_pairs(
        complex(src[0]), complex(src[-1]), complex(dst[0]), complex(dst[-1]), min_span
    )


def similarity_from_pairs(
    src0: complex, src1: complex, dst0: complex, dst1: complex, min_span: float
) -> Similarity2D | None:
    """The similarity taking src0 -> dst0 and src1 -> dst1; None when it is undetermined."""
    d_src = src1 - src0
    d_dst = dst1 - dst0
    if not (abs(d_src) > min_span and abs(d_dst) > 0.0) or not math.isfinite(abs(d_src) + abs(d_dst)):
        return None
    a = d_dst / d_src
    return Similarity2D(a=a, translation=dst0 - a * src0)


def fit_least_squares(src: ComplexArray, dst: ComplexArray, min_span: float) -> Similarity2D | None:
    """Least-squares similarity over all points (no reflection); None when `src` has no extent."""
    mu_s = src.mean()
    mu_d = dst.mean()
    s = src - mu_s
    d = dst - mu_d
    spread = float(np.sqrt(np.mean(np.abs(s) ** 2)))
    denom = float(np.vdot(s, s).real)
    if not (spread > min_span / 2.0 and denom > 0.0) or not math.isfinite(denom):
        return None
    a = complex(np.vdot(s, d)) / denom
    if a == 0:
        return None
    return Similarity2D(a=a, translation=complex(mu_d) - a * complex(mu_s))
