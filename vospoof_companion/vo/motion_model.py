"""From an image-plane similarity between two nadir keyframes to a `VoStep`.

In normalised nadir coordinates with y up (x right, y towards the nose), a ground point seen at z_A in
keyframe A is seen at z_B = a z_A + b in keyframe B, with a = (h_A / h_B) exp(-i beta) where beta is the
camera's rotation (counter-clockwise) from A to B. The point below camera B is z_B = 0, so the camera's
displacement in A's frame, in units of h_A, is -b / a.
"""

from __future__ import annotations

import cmath

from vospoof_companion.detection.types import StepQuality, VoStep


def step_from_similarity(a: complex, b: complex, quality: StepQuality) -> VoStep:
    """`a`, `b` in y-up normalised coordinates (see the module docstring)."""
    if a == 0 or not (cmath.isfinite(a) and cmath.isfinite(b)):
        return VoStep(0j, quality=quality.degrade("degenerate_motion"))
    return VoStep(translation=-b / a, rotation_rad=-cmath.phase(a), scale=1.0 / abs(a), quality=quality)


def similarity_y_up(m: tuple[float, float, float, float]) -> tuple[complex, complex]:
    """OpenCV's partial affine [[s c, -s s, tx], [s s, s c, ty]] in y-down image coordinates, given as
    (s c, s s, tx, ty), to (a, b) in y-up coordinates: conjugation flips the y axis."""
    sc, ss, tx, ty = m
    return complex(sc, ss).conjugate(), complex(tx, ty).conjugate()
