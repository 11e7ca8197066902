"""Roll/pitch compensation for a camera fixed to the airframe.

A strapdown camera tilts with the airframe: at 60 m, 3 degrees of sway moves the image by about 3 m,
a quarter of a keyframe step. Tracked points are therefore mapped, before any motion is estimated, into
a virtual camera with the same position and yaw that looks straight down (a rotation-only homography,
applied to the points, not the image, so it costs microseconds).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

# camera axes in body axes (x forward, y right, z down): camera x = right, y = back, z = down
R_BODY_CAMERA = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def tilt_to_nadir(roll_deg: float, pitch_deg: float) -> NDArray[np.float64]:
    """Rotation taking a ray in the tilted camera's frame to the virtual nadir camera's frame.

    With R_nb = Rz(yaw) Ry(pitch) Rx(roll) (ArduPilot's ATTITUDE convention), the yaw cancels:
    R = R_bc^T Ry(pitch) Rx(roll) R_bc.
    """
    p, r = math.radians(pitch_deg), math.radians(roll_deg)
    cp, sp, cr, sr = math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return R_BODY_CAMERA.T @ ry @ rx @ R_BODY_CAMERA


def to_nadir(points_norm: NDArray[np.float64], roll_deg: float, pitch_deg: float) -> NDArray[np.float64]:
    """Map (n, 2) normalised image points of the tilted camera to the virtual nadir camera."""
    r = tilt_to_nadir(roll_deg, pitch_deg)
    rays = points_norm @ r[:, :2].T + r[:, 2]
    return rays[:, :2] / rays[:, 2:3]


def from_nadir(points_norm: NDArray[np.float64], roll_deg: float, pitch_deg: float) -> NDArray[np.float64]:
    """Inverse of `to_nadir`: virtual nadir camera -> the tilted camera."""
    r = tilt_to_nadir(roll_deg, pitch_deg).T
    rays = points_norm @ r[:, :2].T + r[:, 2]
    return rays[:, :2] / rays[:, 2:3]
