"""The synthetic downward camera: the exact pinhole view of the flat procedural ground from a pose.

For flat ground the view is a plane-to-plane homography per frame, so rendering is exact. Camera
convention: looking down; image top towards the airframe's nose; a gimballed camera (`stabilized`)
stays nadir whatever the airframe's roll and pitch, a strapdown one tilts with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.cvcompat import cv2
from vospoof_companion.sim.ground import GroundMap
from vospoof_companion.vo.attitude import R_BODY_CAMERA  # the one camera mounting, shared with VO

# (east, north, 1) -> (north, east, 1)
_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraPose:
    east: float
    north: float
    agl: float  # height of the camera above the (flat) ground
    yaw_deg: float  # nose heading, clockwise from north
    roll_deg: float = 0.0
    pitch_deg: float = 0.0


def body_to_ned(yaw_deg: float, pitch_deg: float, roll_deg: float) -> NDArray[np.float64]:
    """Aerospace ZYX rotation R_nb (body -> NED), as ArduPilot's ATTITUDE angles define it."""
    y, p, r = (math.radians(v) for v in (yaw_deg, pitch_deg, roll_deg))
    cy, sy, cp, sp, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def ground_to_image(pose: CameraPose, intr: Intrinsics, stabilized: bool) -> NDArray[np.float64]:
    """Homography taking ground (east, north, 1) metres to image pixels."""
    roll, pitch = (0.0, 0.0) if stabilized else (pose.roll_deg, pose.pitch_deg)
    r_cn = (body_to_ned(pose.yaw_deg, pitch, roll) @ R_BODY_CAMERA).T
    c = np.array([pose.north, pose.east, -pose.agl])
    h = intr.matrix() @ np.column_stack((r_cn[:, 0], r_cn[:, 1], -r_cn @ c))
    return h @ _SWAP


@dataclass
class SyntheticCamera:
    ground: GroundMap
    intrinsics: Intrinsics
    stabilized: bool = True
    noise_sigma: float = 0.0  # sensor noise, grey levels
    blur_sigma_px: float = 0.0
    brightness_drift: float = 0.0  # amplitude of a slow gain change (0.1 = +-10 %)
    brightness_period_s: float = 60.0
    seed: int = 0

    def __post_init__(self) -> None:
        cv = cv2()
        self._cv = cv
        self._undistort_maps: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None
        if self.intrinsics.dist:
            k = self.intrinsics.matrix()
            w, h = self.intrinsics.width, self.intrinsics.height
            grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)), -1)
            und = cv.undistortPoints(grid.reshape(-1, 1, 2), k, np.array(self.intrinsics.dist), P=k)
            und = und.reshape(h, w, 2)
            self._undistort_maps = (und[..., 0].copy(), und[..., 1].copy())
        self._map_to_ground = np.linalg.inv(self.ground.pixel_from_ground())
        self._noise = np.empty((self.intrinsics.height, self.intrinsics.width, 3), dtype=np.int16)

    def _tile_to_ground(self, ground_to_img: NDArray[np.float64]) -> NDArray[np.float64]:
        """Detail-tile pixel -> ground, shifted by whole periods so the frame's footprint lies in the
        tile's first period (the tile holds two periods each way, so no wrap-around is needed)."""
        r, period = self.ground.detail_res_m, self.ground.detail_period_px
        w, h = self.intrinsics.width, self.intrinsics.height
        corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], dtype=np.float64).T
        g = np.linalg.solve(ground_to_img, corners)
        east, north = g[0] / g[2], g[1] / g[2]
        col0 = math.floor(east.min() / r / period) * period
        row0 = math.floor(-north.max() / r / period) * period
        return np.array([[r, 0, col0 * r], [0, -r, -row0 * r], [0, 0, 1.0]])

    def render(self, pose: CameraPose, time_s: float = 0.0, index: int = 0) -> NDArray[np.uint8]:
        cv = self._cv
        w, h = self.intrinsics.width, self.intrinsics.height
        g2i = ground_to_image(pose, self.intrinsics, self.stabilized)
        img = cv.warpPerspective(
            self.ground.image,
            g2i @ self._map_to_ground,
            (w, h),
            flags=cv.INTER_LINEAR,
            borderMode=cv.BORDER_REFLECT,
        )
        detail = cv.warpPerspective(
            self.ground.detail,
            g2i @ self._tile_to_ground(g2i),
            (w, h),
            flags=cv.INTER_LINEAR,
            borderMode=cv.BORDER_REFLECT,
        )
        gain = 1.0 + self.brightness_drift * math.sin(2 * math.pi * time_s / self.brightness_period_s)
        out = cv.multiply(img, cv.merge((detail, detail, detail)), scale=gain / 128.0)
        if self._undistort_maps is not None:
            out = cv.remap(out, *self._undistort_maps, cv.INTER_LINEAR, borderMode=cv.BORDER_REFLECT)
        if self.blur_sigma_px > 0:
            out = cv.GaussianBlur(out, (0, 0), self.blur_sigma_px)
        if self.noise_sigma > 0:
            cv.setRNGSeed(hash((self.seed, index)) & 0x7FFFFFFF)
            cv.randn(self._noise, 0.0, self.noise_sigma)
            out = cv.add(out, self._noise, dtype=cv.CV_8U)
        return np.asarray(out, dtype=np.uint8)
