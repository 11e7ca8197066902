"""Frame-to-frame tracking, keyframes by image overlap, robust keyframe-to-keyframe motion.

- Corners (Shi-Tomasi) are detected at each keyframe on a reduced image (`work_width`, default 320 px)
  and tracked frame to frame with pyramidal Lucas-Kanade, so motion between keyframes is never large.
- With a strapdown camera (`stabilized=False`), each frame's points are mapped into a virtual nadir
  camera using the roll and pitch at the frame's time (`attitude.to_nadir`).
- Keyframe to current frame motion is a similarity (4 dof) fitted by RANSAC in normalised nadir
  coordinates: for near-planar ground seen from above it is the exact model up to perspective, and it
  does not degenerate on planar scenes as the essential matrix does.
- A new keyframe is taken when the overlap with the last one falls below `keyframe_overlap` (default
  0.8, as the paper's images overlapped), never by GPS distance, which a spoofer controls.
- Any bad frame (dark, saturated, textureless, frozen) or a tracking failure between two keyframes
  makes that step degraded; the detector never judges a window that contains one.

Pure: frames come in with their time (and attitude); nothing reads a clock or a device.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.cvcompat import cv2
from vospoof_companion.detection.types import StepQuality, VoStep
from vospoof_companion.vo.attitude import from_nadir, to_nadir
from vospoof_companion.vo.motion_model import similarity_y_up, step_from_similarity
from vospoof_companion.vo.quality import QualityLimits, frame_problem

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VoParams:
    """The `vo` section's keys have their defaults in config/default.yaml only (`config.build.shipped`);
    the rest are the tracker's own constants."""

    work_width: int
    max_corners: int
    min_corners: int  # fewer corners than this at a keyframe: the view is too poor to track
    keyframe_overlap: float
    max_fps: float  # the frames a second VO tracks at most (`camera.frames.FrameRateCap`; 0: all)
    corner_quality: float = 0.01
    min_distance_px: int = 10
    lk_window_px: int = 13
    lk_levels: int = 2
    min_tracked: int = 30  # fewer tracked points than this: take a keyframe now (or declare loss)
    min_inliers: int = 20
    min_inlier_ratio: float = 0.5
    ransac_px: float = 1.0  # RANSAC threshold in work-image pixels
    limits: QualityLimits = field(default_factory=QualityLimits)


@dataclass(frozen=True)
class KeyframeStep:
    """A new keyframe and the VO step into it from the previous one (None for the very first)."""

    frame_index: int
    time_s: float
    step: VoStep | None


@dataclass(frozen=True)
class TrackResult:
    """What one frame produced. `keyframe` is set when this frame became a keyframe."""

    frame_index: int
    time_s: float
    tracked: int
    overlap: float
    problem: str  # "" when the frame was fine
    keyframe: KeyframeStep | None = None
    # the camera's rotation about its optical axis (counter-clockwise positive, as VoStep's) since the
    # start of an unbroken chain of tracking (`chain` counts the restarts); None on a bad frame. It is
    # what the camera saw turn, to align the camera's clock with the autopilot's yaw (pipeline/clock.py)
    heading_rad: float | None = None
    chain: int = 0
    # the camera's motion from the current keyframe to this frame (as a keyframe step is: in the
    # keyframe's frame and height units), so a navigation estimate can follow the vehicle at the frame
    # rate between keyframes (nav/estimator.py); None on a bad frame, a new keyframe or a lost track
    since_keyframe: VoStep | None = None


@dataclass(frozen=True)
class TrackedFrame:
    """A frame VO has already tracked, its result standing in for its image: replay tracks a video once,
    aligns the camera clock from the tracks, then feeds them on. Only for a stabilized camera: a
    strapdown one's tracking needs the attitude at the frame's time, which the offset decides."""

    result: TrackResult

    @property
    def time_s(self) -> float:
        return self.result.time_s

    def shifted(self, offset_s: float) -> TrackedFrame:
        """The same tracks, on a clock `offset_s` later (the frame's time and its keyframe's)."""
        r = self.result
        kf = (
            None
            if r.keyframe is None
            else dataclasses.replace(r.keyframe, time_s=r.keyframe.time_s + offset_s)
        )
        return TrackedFrame(dataclasses.replace(r, time_s=r.time_s + offset_s, keyframe=kf))


class VisualOdometry:
    """Feed frames in time order with `track`; it returns a `TrackResult` per frame."""

    def __init__(self, intrinsics: Intrinsics, params: VoParams, stabilized: bool = True) -> None:
        self._cv = cv2()
        self.p = params
        self.stabilized = stabilized
        self.full = intrinsics
        self.work = intrinsics.scaled(self.p.work_width / intrinsics.width)
        self._k = self.work.matrix()
        self._k_inv = np.linalg.inv(self._k)
        # the work image's corners, in pixels and in normalised coordinates: `_overlap` maps them at
        # every frame (four small array operations a frame, saved)
        w, h = self.work.width, self.work.height
        view = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64)
        self._view_px = view.astype(np.float32)
        self._view_norm = view @ self._k_inv[:2, :2].T + self._k_inv[:2, 2]
        self._lk = dict(
            winSize=(self.p.lk_window_px, self.p.lk_window_px),
            maxLevel=self.p.lk_levels,
            criteria=(self._cv.TERM_CRITERIA_EPS | self._cv.TERM_CRITERIA_COUNT, 20, 0.03),
        )
        self._undistort = bool(intrinsics.dist)
        self._frame = -1
        self._prev: NDArray[np.uint8] | None = None
        self._identical = 0
        self._kf_norm: FloatArray | None = None  # keyframe points, normalised nadir coordinates
        self._pts: NDArray[np.float32] | None = None  # the same points tracked into the last frame
        self._has_keyframe = False  # a keyframe ever (the first step is None, later restarts degraded)
        self._interval_problem = ""  # first problem since the last keyframe
        self._prev_att: tuple[float, float] | None = None
        self._heading = 0.0  # the current keyframe's rotation from the chain's first
        self._rot_since_kf = 0.0  # the last frame's rotation from the current keyframe
        self._chain = 0
        self._since_kf: VoStep | None = None  # this frame's motion from the keyframe (`_follow`)

    # -- public -------------------------------------------------------------------------------------

    def track(
        self,
        image: NDArray[np.uint8],
        time_s: float,
        attitude_deg: tuple[float, float] | None = None,
        blind: str = "",
    ) -> TrackResult:
        """`attitude_deg` is (roll, pitch) at the frame's time; needed unless the camera is stabilized.
        `blind`: a reason not to use this frame at all (its time is uncertain): treated as a bad frame."""
        self._frame += 1
        gray = self._prepare(image)
        problem, self._identical = frame_problem(gray, self._prev, self._identical, self.p.limits)
        problem = blind or problem
        if not problem and not self.stabilized and attitude_deg is None:
            problem = "no_attitude"
        tracked, overlap, kf = 0, 0.0, None
        self._since_kf = None
        if problem:
            self._interval_problem = self._interval_problem or problem
            self._kf_norm = self._pts = None  # tracks cannot survive a blind frame
        elif self._kf_norm is None or self._pts is None:
            kf = self._start_keyframe(gray, time_s, attitude_deg, step=None)
        else:
            tracked, overlap, kf = self._follow(gray, time_s, attitude_deg)
        self._prev = gray
        self._prev_att = attitude_deg
        heading = None if problem or self._kf_norm is None else self._heading + self._rot_since_kf
        since = None if kf is not None else self._since_kf
        return TrackResult(self._frame, time_s, tracked, overlap, problem, kf, heading, self._chain, since)

    # -- internals ----------------------------------------------------------------------------------

    def _prepare(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        cv = self._cv
        gray = cv.cvtColor(image, cv.COLOR_BGR2GRAY) if image.ndim == 3 else image
        if gray.shape[1] != self.work.width or gray.shape[0] != self.work.height:
            gray = cv.resize(gray, (self.work.width, self.work.height), interpolation=cv.INTER_AREA)
        return np.asarray(gray, dtype=np.uint8)

    def _normalise(self, pts: NDArray[np.float32], attitude_deg: tuple[float, float] | None) -> FloatArray:
        """Work-image pixels -> normalised coordinates of the virtual nadir camera (y still down)."""
        if self._undistort:
            und = self._cv.undistortPoints(pts.reshape(-1, 1, 2), self._k, np.array(self.full.dist))
            norm = und.reshape(-1, 2).astype(np.float64)
        else:
            norm = pts.reshape(-1, 2).astype(np.float64) @ self._k_inv[:2, :2].T + self._k_inv[:2, 2]
        if not self.stabilized and attitude_deg is not None:
            norm = to_nadir(norm, attitude_deg[0], attitude_deg[1])
        return norm

    def _start_keyframe(
        self,
        gray: NDArray[np.uint8],
        time_s: float,
        attitude_deg: tuple[float, float] | None,
        step: VoStep | None,
    ) -> KeyframeStep | None:
        cv = self._cv
        corners = cv.goodFeaturesToTrack(
            gray, self.p.max_corners, self.p.corner_quality, self.p.min_distance_px, blockSize=5
        )
        if corners is None or len(corners) < self.p.min_corners:
            self._interval_problem = self._interval_problem or "too_few_features"
            self._kf_norm = self._pts = None
            return None
        pts = corners.astype(np.float32).reshape(-1, 1, 2)
        self._pts = pts
        self._kf_norm = self._normalise(pts, attitude_deg)
        if step is None and self._has_keyframe:
            # VO restarts after a blind stretch: the motion across the gap is unknown
            unknown = StepQuality(inlier_ratio=0.0).degrade(self._interval_problem or "restart")
            step = VoStep(0j, quality=unknown)
        elif step is not None and self._interval_problem:
            step = dataclasses.replace(step, quality=step.quality.degrade(self._interval_problem))
        self._has_keyframe = True
        self._interval_problem = ""
        if step is None or step.quality.degraded:
            self._chain, self._heading = self._chain + 1, 0.0  # the rotation across is unknown
        else:
            self._heading += step.rotation_rad
        self._rot_since_kf = 0.0
        return KeyframeStep(self._frame, time_s, step)

    def _follow(
        self, gray: NDArray[np.uint8], time_s: float, attitude_deg: tuple[float, float] | None
    ) -> tuple[int, float, KeyframeStep | None]:
        cv = self._cv
        assert self._prev is not None and self._pts is not None and self._kf_norm is not None
        guess = self._predict(self._pts, attitude_deg)
        if guess is None:
            nxt, status, _err = cv.calcOpticalFlowPyrLK(self._prev, gray, self._pts, None, **self._lk)
        else:
            nxt, status, _err = cv.calcOpticalFlowPyrLK(
                self._prev, gray, self._pts, guess, flags=cv.OPTFLOW_USE_INITIAL_FLOW, **self._lk
            )
        ok = status.reshape(-1).astype(bool)
        n_ok = int(np.count_nonzero(ok))
        if nxt is None or n_ok < self.p.min_inliers:
            self._interval_problem = self._interval_problem or "tracking_lost"
            return 0, 0.0, self._start_keyframe(gray, time_s, attitude_deg, step=None)
        self._pts = nxt[ok]
        self._kf_norm = self._kf_norm[ok]
        cur_norm = self._normalise(self._pts, attitude_deg)
        m, inl = cv.estimateAffinePartial2D(
            self._kf_norm,
            cur_norm,
            method=cv.RANSAC,
            ransacReprojThreshold=self.p.ransac_px / self.work.fx,
            maxIters=200,
            confidence=0.995,
            refineIters=10,
        )
        if m is None:
            self._interval_problem = self._interval_problem or "no_motion_model"
            return n_ok, 0.0, self._start_keyframe(gray, time_s, attitude_deg, step=None)
        inliers = inl.reshape(-1).astype(bool)
        n_in = int(np.count_nonzero(inliers))
        overlap = self._overlap(m)
        self._rot_since_kf = math.atan2(float(m[1, 0]), float(m[0, 0]))  # VoStep's sign: similarity_y_up
        a, b = similarity_y_up((float(m[0, 0]), float(m[1, 0]), float(m[0, 2]), float(m[1, 2])))
        if overlap >= self.p.keyframe_overlap and n_in >= self.p.min_tracked:
            # keep only the tracks that agree with the motion: a bad track never recovers
            self._pts, self._kf_norm = self._pts[inliers], self._kf_norm[inliers]
            if not self._interval_problem:
                ratio = n_in / max(1, len(inliers))
                self._since_kf = step_from_similarity(a, b, StepQuality(inliers=n_in, inlier_ratio=ratio))
            return n_in, overlap, None
        resid = cur_norm[inliers] - (self._kf_norm[inliers] @ m[:, :2].T + m[:, 2])
        quality = StepQuality(
            inliers=n_in,
            inlier_ratio=n_in / max(1, len(inliers)),
            residual_px=float(np.sqrt(np.mean(np.sum(resid * resid, axis=1)))) * self.full.fx
            if n_in
            else math.inf,
        )
        if n_in < self.p.min_inliers or quality.inlier_ratio < self.p.min_inlier_ratio:
            quality = quality.degrade("few_inliers")
        step = step_from_similarity(a, b, quality)
        return len(self._pts), overlap, self._start_keyframe(gray, time_s, attitude_deg, step=step)

    def _predict(
        self, pts: NDArray[np.float32], attitude_deg: tuple[float, float] | None
    ) -> NDArray[np.float32] | None:
        """Where the attitude change alone moves the points (gyro-aided tracking): a strapdown camera's
        image jumps by tens of pixels when the airframe pitches to brake, more than LK should search."""
        if self.stabilized or attitude_deg is None or self._prev_att is None or self._undistort:
            return None
        if max(abs(attitude_deg[0] - self._prev_att[0]), abs(attitude_deg[1] - self._prev_att[1])) < 0.5:
            return None
        k_inv, k = self._k_inv, self._k
        norm = pts.reshape(-1, 2).astype(np.float64) @ k_inv[:2, :2].T + k_inv[:2, 2]
        moved = from_nadir(to_nadir(norm, *self._prev_att), *attitude_deg)
        return (moved @ k[:2, :2].T + k[:2, 2]).astype(np.float32).reshape(-1, 1, 2)

    def _overlap(self, m: NDArray[np.float64]) -> float:
        """Share of the keyframe's view still in the current view, from the fitted similarity. Computed in
        work-image pixels: OpenCV's polygon intersection has pixel-sized tolerances."""
        k = self._k
        mapped = (self._view_norm @ m[:, :2].T + m[:, 2]) @ k[:2, :2].T + k[:2, 2]  # in current pixels
        area, _ = self._cv.intersectConvexConvex(self._view_px, mapped.astype(np.float32))
        return max(0.0, min(1.0, float(area) / float(self.work.width * self.work.height)))
