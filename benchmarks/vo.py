"""VO speed and accuracy: our front end (corners + LK + similarity, attitude-aided) beside the floor
(JPEG decode + grayscale + resize alone), the paper's SIFT front end (SIFT + ratio test + RANSAC
homography) and ORB (1000) + RANSAC homography, on the same rendered frames, one core.

Ours works on a 320 px wide image whatever the camera gives it, so SIFT and ORB run twice: on the full
640x480 frame and on the frame reduced to ours' working size (grey + INTER_AREA resize, timed, as ours
does), and the speed-ups are given against both, so that they do not rest on resolution alone.

Each front end makes --repeats passes over the frames, round robin with the others, and its fastest
pass is kept: the machines this runs on are shared, and a burst of load should not decide a ratio.

A 30 fps camera: ours on every frame against ours on the frames `vo.max_fps` takes (the daemon's cap,
`FrameRateCap`), the same render (gimbal, strapdown with sway, and a low fast gimbal flight at 20 m and
15 m/s), the keyframe steps' errors of both (the `fps30_` figures).

Run: python benchmarks/vo.py [--seconds-of-flight S] [--repeats N]
Prints a table and the ratios, then, last, one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import cmath
import functools
import itertools
import json
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from vospoof_companion.camera.frames import FrameRateCap
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.config.build import shipped_settings
from vospoof_companion.cvcompat import cv2 as opencv
from vospoof_companion.detection.types import StepQuality
from vospoof_companion.sim.ground import make_ground
from vospoof_companion.sim.motion import Leg, Motion, simulate_motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.synthetic_source import SyntheticSource, true_step
from vospoof_companion.vo.motion_model import similarity_y_up, step_from_similarity
from vospoof_companion.vo.odometry import VisualOdometry

T0 = 1.8e9
cv2 = opencv()
Jpegs = list[tuple[float, bytes]]  # (time, JPEG) per frame
Keyframes = list[tuple[float, complex | None]]  # (time, step into it; None when none or degraded)
Run = Callable[[], tuple[float, Keyframes]]  # one timed pass of a front end: ms per frame, keyframes


def render_jpegs(
    width: int,
    height: int,
    seconds: float,
    stabilized: bool,
    sway: float,
    fps: float = 10.0,
    agl: float = 60.0,
    speed: float = 10.0,
) -> tuple[Intrinsics, Motion, SyntheticSource, Jpegs]:
    intr = Intrinsics.nominal(width, height)
    motion = simulate_motion([Leg(400, 150, speed)], agl=agl, t0=T0, sway_deg=sway, seed=4)
    ground = make_ground((-80, 480), (-80, 230), seed=3)
    src = SyntheticSource(
        SyntheticCamera(ground, intr, stabilized=stabilized, noise_sigma=2.0, seed=3),
        motion,
        fps=fps,
        t0_s=T0 + 3.0,
        duration_s=seconds,
    )  # from cruise speed on
    frames = [
        (f.time_s, cv2.imencode(".jpg", f.image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
        for f in src.frames()
    ]
    return intr, motion, src, frames


def errors(motion: Motion, kfs: Keyframes) -> tuple[float, float, int]:
    """RMS heading error (deg) and RMS step-length error (%) of consecutive keyframe steps."""
    h: list[float] = []
    n: list[float] = []
    for (ta, _), (tb, step) in itertools.pairwise(kfs):
        truth = true_step(motion, ta, tb)
        if step is None or abs(truth) < 0.05:
            continue
        h.append(math.degrees(cmath.phase(step / truth)))
        n.append((abs(step) / abs(truth) - 1) * 100)
    return float(np.sqrt(np.mean(np.square(h)))), float(np.sqrt(np.mean(np.square(n)))), len(h)


def run_ours(
    intr: Intrinsics, frames: Jpegs, src: SyntheticSource, stabilized: bool
) -> tuple[float, Keyframes]:
    decoded = [(t, cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)) for t, b in frames]
    vo = VisualOdometry(intr, shipped_settings().vo, stabilized=stabilized)
    kfs: Keyframes = []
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


def run_floor(frames: Jpegs, work_width: int) -> float:
    t0 = time.perf_counter()
    for _, b in frames:
        g = cv2.cvtColor(cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)
        cv2.resize(g, (work_width, g.shape[0] * work_width // g.shape[1]), interpolation=cv2.INTER_AREA)
    return (time.perf_counter() - t0) / len(frames) * 1000


def run_feature_frontend(
    intr: Intrinsics, frames: Jpegs, kind: str, work_width: int | None = None
) -> tuple[float, Keyframes]:
    """Detect and describe every frame, match it against the current keyframe, RANSAC homography;
    a new keyframe when the homography says the overlap fell below 80 %. With `work_width`, each frame
    is first reduced to that width as ours reduces it (timed, like ours)."""
    if work_width is not None:
        intr = intr.scaled(work_width / intr.width)
    if kind == "sift":
        det = cv2.SIFT_create()
        matcher = cv2.BFMatcher(cv2.NORM_L2)
    else:
        det = cv2.ORB_create(1000)
        matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    k = intr.matrix()
    k_inv = np.linalg.inv(k)
    w, h = intr.width, intr.height
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float32).reshape(-1, 1, 2)
    decoded = [(t, cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)) for t, b in frames]
    kf = None
    kfs: Keyframes = []
    t0 = time.perf_counter()
    for t, img in decoded:
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if work_width is not None:
            gray = cv2.resize(gray, (w, h), interpolation=cv2.INTER_AREA)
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
        src_pts = np.array([kf[0][m.queryIdx].pt for m in good], np.float32).reshape(-1, 1, 2)
        dst_pts = np.array([kp[m.trainIdx].pt for m in good], np.float32).reshape(-1, 1, 2)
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


def run_floor_only(frames: Jpegs, work_width: int) -> tuple[float, Keyframes]:
    return run_floor(frames, work_width), []


def best_of(repeats: int, runs: dict[str, Run]) -> dict[str, tuple[float, Keyframes]]:
    """Each run `repeats` times, round robin, keeping its fastest pass: on a shared machine a burst of
    load then slows one pass of one front end instead of skewing the ratios."""
    best: dict[str, tuple[float, Keyframes]] = {}
    for _ in range(repeats):
        for name, run in runs.items():
            ms, kfs = run()
            if name not in best or ms < best[name][0]:
                best[name] = (ms, kfs)
    return best


def capped_at_30fps(seconds: float, rows: list[Any]) -> dict[str, float]:
    """Ours on a 30 fps camera's every frame, and on those `vo.max_fps` takes: the keyframe steps'
    errors (one pass each: accuracy, not speed)."""
    cap_fps = shipped_settings().vo.max_fps
    fig: dict[str, float] = {"fps30_max_fps": cap_fps}
    # the 60 m, 10 m/s flight, and a low fast one (20 m, 15 m/s: a frame moves 4.5 times as far
    # across the image), where fewer frames a second are hardest on LK
    cases = ((True, 0.0, "gimbal", 60.0, 10.0), (False, 3.0, "strapdown", 60.0, 10.0))
    for stabilized, sway, name, agl, speed in (*cases, (True, 0.0, "low_gimbal", 20.0, 15.0)):
        intr, motion, src, frames = render_jpegs(
            640, 480, seconds if agl == 60.0 else seconds / 2, stabilized, sway, 30.0, agl, speed
        )
        cap = FrameRateCap(cap_fps)
        for label, jpegs in (("every", frames), ("capped", [f for f in frames if cap.take(f[0])])):
            ms, kfs = run_ours(intr, jpegs, src, stabilized)
            he, le, n = errors(motion, kfs)
            rows.append((f"ours 640x480 30 fps, {name}, {label} ({len(jpegs)} frames)", ms, he, le, n))
            fig[f"fps30_{name}_{label}_heading_err_deg_rms"] = round(he, 4)
            fig[f"fps30_{name}_{label}_step_len_err_pct_rms"] = round(le, 4)
            fig[f"fps30_{name}_{label}_keyframes"] = n
    return fig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds-of-flight", type=float, default=25.0)
    ap.add_argument(
        "--repeats", type=int, default=3, help="passes of each front end, round robin; the fastest is kept"
    )
    args = ap.parse_args()
    cv2.setNumThreads(1)
    fig: dict[str, float] = {}
    rows = []
    # ours' working image of a 640x480 camera
    work = VisualOdometry(Intrinsics.nominal(), shipped_settings().vo).work
    small = f"{work.width}x{work.height}"
    for w, h in ((640, 480), (1280, 720)):
        intr, motion, src, frames = render_jpegs(w, h, args.seconds_of_flight, True, 0.0)
        runs: dict[str, Run] = {
            "ours": functools.partial(run_ours, intr, frames, src, True),
            "floor": functools.partial(run_floor_only, frames, work.width),
        }
        features = [
            (k, size, ww) for k in ("sift", "orb") for size, ww in ((f"{w}x{h}", None), (small, work.width))
        ]
        if w == 640:
            intr_s, motion_s, src_s, frames_s = render_jpegs(w, h, args.seconds_of_flight, False, 3.0)
            runs["strapdown"] = functools.partial(run_ours, intr_s, frames_s, src_s, False)
            for kind, size, work_width in features:
                runs[f"{kind} {size}"] = functools.partial(
                    run_feature_frontend, intr, frames, kind, work_width
                )
        best = best_of(args.repeats, runs)
        ours_ms, kfs = best["ours"]
        he, le, n = errors(motion, kfs)
        rows.append((f"ours {w}x{h} (gimbal; works at {work.width} px)", ours_ms, he, le, n))
        rows.append((f"floor {w}x{h} (decode+gray+resize)", best["floor"][0], math.nan, math.nan, 0))
        fig[f"ms_per_frame_{w}x{h}"] = round(ours_ms, 3)
        fig[f"floor_ms_{w}x{h}"] = round(best["floor"][0], 3)
        if w != 640:
            continue
        fig["heading_err_deg_rms"], fig["step_len_err_pct_rms"] = round(he, 4), round(le, 4)
        for kind, size, work_width in features:
            ms, kk = best[f"{kind} {size}"]
            khe, kle, kn = errors(motion, kk)
            how = "full frame" if work_width is None else f"{w}x{h} reduced like ours"
            rows.append((f"{kind} + RANSAC homography {size} ({how})", ms, khe, kle, kn))
            fig[f"{kind}_ms_per_frame_{size}"] = round(ms, 3)
            fig[f"{kind}_heading_err_deg_rms_{size}"] = round(khe, 4)
            fig[f"{kind}_step_len_err_pct_rms_{size}"] = round(kle, 4)
            fig[f"speedup_vs_{kind}_{size}"] = round(ms / ours_ms, 2)
        ms, kk = best["strapdown"]
        she, sle, sn = errors(motion_s, kk)
        rows.append((f"ours {w}x{h} (strapdown, +-3 deg sway)", ms, she, sle, sn))
        fig["strapdown_ms_per_frame_640x480"] = round(ms, 3)
        fig["strapdown_heading_err_deg_rms"] = round(she, 4)
    fig |= capped_at_30fps(args.seconds_of_flight, rows)
    fig["repeats"] = args.repeats
    print(f"{'front end':58s} {'ms/frame':>9s} {'heading rms deg':>16s} {'length rms %':>13s} {'steps':>6s}")
    for name, ms, he, le, n in rows:
        print(f"{name:58s} {ms:9.2f} {he:16.3f} {le:13.3f} {n:6d}")
    print(f"(ms/frame: the fastest of {args.repeats} passes, taken round robin)")
    for size in ("640x480", small):
        print(
            f"ours (640x480 in) vs SIFT at {size}: {fig[f'speedup_vs_sift_{size}']:.1f}x   "
            f"vs ORB at {size}: {fig[f'speedup_vs_orb_{size}']:.1f}x"
        )
    print(f"ours / floor at 640x480: {fig['ms_per_frame_640x480'] / fig['floor_ms_640x480']:.1f}x")
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
