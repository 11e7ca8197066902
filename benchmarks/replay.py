"""Replay speed at 640x480: frames per second through the whole pipeline, the share of its CPU time spent
decoding, in VO and in the rest (tlog parsing, merging, GPS interpolation, the detection core), and the
multiple of real time for a 10 fps camera. OpenCV on one thread (cv2.setNumThreads(1)); replay reads and
decodes the video in a thread of its own, `READ_AHEAD` frames ahead of VO (`replay/replay.py`), so where
a second core is free the wall clock (`realtime_factor_10fps`) runs ahead of the CPU time. The multiple
by the process's CPU time (`realtime_factor_10fps_cpu`, both threads) is what one core would give: on a
shared machine the wall clock also counts the other processes' turns.

Run: python benchmarks/replay.py [--seconds S] [--repeats N]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import statistics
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
    """CPU seconds to decode the video as replay does (grey, at VO's working size straight from the JPEG
    data) and run VO on each frame, when given; in line, one thread."""
    c0 = time.process_time()
    src = VideoFileSource(video, reduce=2)
    for f in src.frames():
        if vo is not None:
            vo.track(f.image, f.time_s)
    src.close()
    return time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the simulated flight")
    ap.add_argument(
        "--repeats", type=int, default=1, help="replays of the flight; the figures are their medians"
    )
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
        walls, cpus = [], []
        for _ in range(max(1, args.repeats)):
            t0, c0 = time.perf_counter(), time.process_time()
            out = Path(tmp) / "out"
            r = replay(flight.tlog, cfg, out, video=flight.video, show_progress=False, plots=False)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        total_s, cpu_s = statistics.median(walls), statistics.median(cpus)
    n = r.frames
    fps = n / total_s
    rest_s = max(0.0, cpu_s - decode_s - vo_s)  # tlog parsing, merging, interpolation, the core
    fig = {
        "replay_fps_640x480": round(fps, 1),
        "realtime_factor_10fps": round(fps / 10.0, 1),
        "realtime_factor_10fps_cpu": round(n / cpu_s / 10.0, 1),
        "decode_share": round(decode_s / cpu_s, 3),  # of the replay's CPU time
        "vo_share": round(vo_s / cpu_s, 3),
        "rest_share": round(rest_s / cpu_s, 3),
        "frames": n,
        "windows": len(r.windows),
        "declared": len(r.declarations),
    }
    print(
        f"{n} frames of 640x480 in {total_s:.2f} s: {fps:.0f} frames/s = {fps / 10:.1f}x real time at 10 fps"
    )
    print(
        f"  {n / cpu_s / 10:.1f}x by the CPU time; of it decode {fig['decode_share']:.0%}, VO "
        f"{fig['vo_share']:.0%}, rest (tlog, merge, core) {fig['rest_share']:.0%}; {len(r.windows)} "
        f"windows, {len(r.declarations)} declaration(s)"
    )
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
