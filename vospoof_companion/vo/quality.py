"""Cheap per-frame checks for the conditions VO cannot see through: dark, saturated, textureless or
frozen frames. A bad frame makes the keyframe step it belongs to degraded, never a measurement."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.cvcompat import cv2


@dataclass(frozen=True)
class QualityLimits:
    dark_mean: float = 25.0  # mean grey level below which the frame is too dark
    bright_mean: float = 235.0  # ... above which it is saturated
    min_contrast: float = 6.0  # std of the grey levels below which the frame has no texture
    frozen_frames: int = 3  # this many bit-identical frames in a row: the camera has frozen


def frame_problem(
    gray: NDArray[np.uint8], prev: NDArray[np.uint8] | None, identical_run: int, limits: QualityLimits
) -> tuple[str, int]:
    """Return (reason or "", the updated count of consecutive identical frames)."""
    cv = cv2()
    mean, std = cv.meanStdDev(gray)
    m, s = float(mean[0, 0]), float(std[0, 0])
    same = prev is not None and prev.shape == gray.shape and not cv.norm(gray, prev, cv.NORM_INF)
    identical_run = identical_run + 1 if same else 0
    if identical_run >= limits.frozen_frames - 1:
        return "frozen", identical_run
    if m < limits.dark_mean:
        return "dark", identical_run
    if m > limits.bright_mean:
        return "saturated", identical_run
    if s < limits.min_contrast:
        return "textureless", identical_run
    return "", identical_run
