"""Replay speed at 640x480: frames per second through the whole pipeline, the share spent decoding,
in VO and in the rest (tlog parsing, merging, GPS interpolation, the detection core), and the multiple
of real time for a 10 fps camera. One core (cv2.setNumThreads(1)). The same multiple by the process's
CPU time (`realtime_factor_10fps_cpu`) is what a quiet machine's wall clock would show: on a shared
machine, the wall clock also counts the other processes' turns.

Run: python benchmarks/replay.py [--seconds S]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.config import load_config
from vospoof_companion.config.build import vo_params
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate
from vospoof_companion.vo.odometry import VisualOdometry


def decode_and_vo(video: Path, vo: VisualOdometry | None) -> float:
    """Seconds to decode the video as replay does (grey, at VO's working size straight from the JPEG
    data) and run VO on each frame, when given."""
    t0 = time.perf_counter()
    src = VideoFileSource(video, reduce=2)
    for f in src.frames():
        if vo is not None:
            vo.track(f.image, f.time_s)
    src.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the simulated flight")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        legs = [[0.0, 10.0 * args.seconds]]
        flight = simulate(
            load_scenario("redirection", {"flight.legs": legs, "spoof.onset_s": args.seconds / 2}),
            Path(tmp) / "sim",
        )
        cfg = load_config(flight.out_dir / "replay.yaml")
        decode_s = decode_and_vo(flight.video, None)
        vo_s = (
            decode_and_vo(
                flight.video, VisualOdometry(Intrinsics.from_mapping(cfg["camera"]), vo_params(cfg))
            )
            - decode_s
        )
        t0, c0 = time.perf_counter(), time.process_time()
        r = replay(flight.tlog, cfg, Path(tmp) / "out", video=flight.video, show_progress=False, plots=False)
        total_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    n = r.frames
    fps = n / total_s
    rest_s = max(0.0, total_s - decode_s - vo_s)  # tlog parsing, merging, interpolation, the core
    fig = {
        "replay_fps_640x480": round(fps, 1),
        "realtime_factor_10fps": round(fps / 10.0, 1),
        "realtime_factor_10fps_cpu": round(n / cpu_s / 10.0, 1),
        "decode_share": round(decode_s / total_s, 3),
        "vo_share": round(vo_s / total_s, 3),
        "rest_share": round(rest_s / total_s, 3),
        "frames": n,
        "windows": len(r.windows),
        "declared": len(r.declarations),
    }
    print(
        f"{n} frames of 640x480 in {total_s:.2f} s: {fps:.0f} frames/s = {fps / 10:.1f}x real time at 10 fps"
    )
    print(
        f"  decode {fig['decode_share']:.0%}, VO {fig['vo_share']:.0%}, rest (tlog, merge, core) "
        f"{fig['rest_share']:.0%}; {len(r.windows)} windows, {len(r.declarations)} declaration(s)"
    )
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
