"""VO speed and accuracy: our front end (corners + LK + similarity, attitude-aided) beside the floor
(JPEG decode + grayscale + resize alone), the paper's SIFT front end (SIFT + ratio test + RANSAC
homography) and ORB (1000) + RANSAC homography, on the same rendered frames, one core.

Run: python benchmarks/vo.py [--seconds-of-flight S]
Prints a table and the ratios, then, last, one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import cmath
import itertools
import json
import math
import time

import cv2
import numpy as np
from numpy.typing import NDArray
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.detection.types import StepQuality
from vospoof_companion.sim.ground import make_ground
from vospoof_companion.sim.motion import Leg, simulate_motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.synthetic_source import SyntheticSource, true_step
from vospoof_companion.vo.motion_model import similarity_y_up, step_from_similarity
from vospoof_companion.vo.odometry import VisualOdometry

T0 = 1.8e9


def render_jpegs(width: int, height: int, seconds: float, stabilized: bool, sway: float):
    intr = Intrinsics.nominal(width, height)
    motion = simulate_motion([Leg(400, 150, 10.0)], agl=60.0, t0=T0, sway_deg=sway, seed=4)
    ground = make_ground((-80, 480), (-80, 230), seed=3)
    src = SyntheticSource(
        SyntheticCamera(ground, intr, stabilized=stabilized, noise_sigma=2.0, seed=3),
        motion,
        fps=10.0,
        t0_s=T0 + 3.0,
        duration_s=seconds,
    )  # from cruise speed on
    frames = [
        (f.time_s, cv2.imencode(".jpg", f.image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
        for f in src.frames()
    ]
    return intr, motion, src, frames


def errors(motion, kfs):
    """RMS heading error (deg) and RMS step-length error (%) of consecutive keyframe steps."""
    h, n = [], []
    for (ta, _), (tb, step) in itertools.pairwise(kfs):
        truth = true_step(motion, ta, tb)
        if step is None or abs(truth) < 0.05:
            continue
        h.append(math.degrees(cmath.phase(step / truth)))
        n.append((abs(step) / abs(truth) - 1) * 100)
    return float(np.sqrt(np.mean(np.square(h)))), float(np.sqrt(np.mean(np.square(n)))), len(h)


def decode(jpeg: bytes) -> NDArray[np.uint8]:
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("a rendered frame did not decode")
    return np.asarray(img, dtype=np.uint8)


def run_ours(intr, frames, src, stabilized):
    decoded = [(t, decode(b)) for t, b in frames]
    vo = VisualOdometry(intr, stabilized=stabilized)
    kfs = []
    t0 = time.perf_counter()
    for t, img in decoded:
        r = vo.track(img, t, src.attitude(t))
        if r.keyframe is not None:
            kfs.append(
                (
                    t,
                    None
                    if r.keyframe.step is None or r.keyframe.step.quality.degraded
                    else r.keyframe.step.translation,
                )
            )
    return (time.perf_counter() - t0) / len(decoded) * 1000, kfs


def run_floor(frames, work_width=320):
    t0 = time.perf_counter()
    for _, b in frames:
        g = cv2.cvtColor(decode(b), cv2.COLOR_BGR2GRAY)
        cv2.resize(g, (work_width, g.shape[0] * work_width // g.shape[1]), interpolation=cv2.INTER_AREA)
    return (time.perf_counter() - t0) / len(frames) * 1000


def run_feature_frontend(intr, frames, kind):
    """Detect and describe every frame, match it against the current keyframe, RANSAC homography;
    a new keyframe when the homography says the overlap fell below 80 %."""
    det: cv2.Feature2D
    if kind == "sift":
        det = cv2.SIFT.create()
        matcher = cv2.BFMatcher(cv2.NORM_L2)
    else:
        det = cv2.ORB.create(1000)
        matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    k = intr.matrix()
    k_inv = np.linalg.inv(k)
    w, h = intr.width, intr.height
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float32).reshape(-1, 1, 2)
    decoded = [(t, decode(b)) for t, b in frames]
    kf = None
    kfs: list[tuple[float, complex | None]] = []
    t0 = time.perf_counter()
    for t, img in decoded:
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        kp, des = det.detectAndCompute(gray, None)
        if kf is None:
            kf = (kp, des)
            kfs.append((t, None))
            continue
        pairs = matcher.knnMatch(kf[1], des, k=2)
        good = [m for m, *rest in pairs if rest and m.distance < 0.75 * rest[0].distance]
        if len(good) < 8:
            kf = (kp, des)
            kfs.append((t, None))
            continue
        src_pts = np.array([kf[0][m.queryIdx].pt for m in good], dtype=np.float32).reshape(-1, 1, 2)
        dst_pts = np.array([kp[m.trainIdx].pt for m in good], dtype=np.float32).reshape(-1, 1, 2)
        hmg, _ = cv2.findHomography(src_pts, dst_pts, cv2.RANSAC, 2.0)
        if hmg is None:
            continue
        area, _ = cv2.intersectConvexConvex(
            corners.reshape(-1, 2), cv2.perspectiveTransform(corners, hmg).reshape(-1, 2)
        )
        if area / (w * h) >= 0.8:
            continue
        hn = k_inv @ hmg @ k
        hn /= hn[2, 2]
        a, b = similarity_y_up(((hn[0, 0] + hn[1, 1]) / 2, (hn[1, 0] - hn[0, 1]) / 2, hn[0, 2], hn[1, 2]))
        kfs.append((t, step_from_similarity(a, b, StepQuality()).translation))
        kf = (kp, des)
    return (time.perf_counter() - t0) / len(decoded) * 1000, kfs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds-of-flight", type=float, default=25.0)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    fig: dict[str, float] = {}
    rows = []
    for w, h in ((640, 480), (1280, 720)):
        intr, motion, src, frames = render_jpegs(w, h, args.seconds_of_flight, True, 0.0)
        floor = run_floor(frames)
        ours_ms, kfs = run_ours(intr, frames, src, True)
        he, le, n = errors(motion, kfs)
        rows.append((f"ours {w}x{h} (gimbal)", ours_ms, he, le, n))
        rows.append((f"floor {w}x{h} (decode+gray+resize)", floor, math.nan, math.nan, 0))
        fig[f"ms_per_frame_{w}x{h}"] = round(ours_ms, 3)
        fig[f"floor_ms_{w}x{h}"] = round(floor, 3)
        if w == 640:
            fig["heading_err_deg_rms"], fig["step_len_err_pct_rms"] = round(he, 4), round(le, 4)
            for kind in ("sift", "orb"):
                ms, kk = run_feature_frontend(intr, frames, kind)
                khe, kle, kn = errors(motion, kk)
                rows.append((f"{kind} + RANSAC homography {w}x{h}", ms, khe, kle, kn))
                fig[f"{kind}_ms_per_frame_{w}x{h}"] = round(ms, 3)
                fig[f"{kind}_heading_err_deg_rms"] = round(khe, 4)
                fig[f"{kind}_step_len_err_pct_rms"] = round(kle, 4)
            intr_s, motion_s, src_s, frames_s = render_jpegs(w, h, args.seconds_of_flight, False, 3.0)
            ms, kk = run_ours(intr_s, frames_s, src_s, False)
            she, sle, sn = errors(motion_s, kk)
            rows.append((f"ours {w}x{h} (strapdown, +-3 deg sway)", ms, she, sle, sn))
            fig["strapdown_ms_per_frame_640x480"] = round(ms, 3)
            fig["strapdown_heading_err_deg_rms"] = round(she, 4)
    fig["speedup_vs_sift"] = round(fig["sift_ms_per_frame_640x480"] / fig["ms_per_frame_640x480"], 2)
    fig["speedup_vs_orb"] = round(fig["orb_ms_per_frame_640x480"] / fig["ms_per_frame_640x480"], 2)
    print(f"{'front end':44s} {'ms/frame':>9s} {'heading rms deg':>16s} {'length rms %':>13s} {'steps':>6s}")
    for name, ms, he, le, n in rows:
        print(f"{name:44s} {ms:9.2f} {he:16.3f} {le:13.3f} {n:6d}")
    print(
        f"speed-up vs SIFT: {fig['speedup_vs_sift']:.1f}x   vs ORB: {fig['speedup_vs_orb']:.1f}x   "
        f"(ours / floor at 640x480: {fig['ms_per_frame_640x480'] / fig['floor_ms_640x480']:.1f}x)"
    )
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
