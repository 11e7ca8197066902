"""The daemon's cost on the companion: CPU share of one core and resident memory at 640x480, 30 fps,
and the delay from the capture of the frame that completes a window (its last keyframe) to the window's
verdict; the (k-1)/2 keyframes a centred window must wait for are not in it, by construction.

The daemon runs in this process (its reader and camera threads included in the CPU figure), against a
simulated autopilot in a child process on 127.0.0.1, with the simulated flight's video as a live
camera paced at 30 fps (decoding included: a USB camera's MJPG needs it too).

Run: python benchmarks/daemon.py [--seconds S]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from vospoof_companion.camera.live import PacedFileCamera
from vospoof_companion.config import load_config
from vospoof_companion.daemon.app import Daemon
from vospoof_companion.daemon.demo import free_udp_port
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

PEER = """
import sys, time
from vospoof_companion.sim.autopilot import SimAutopilot
p = SimAutopilot(sys.argv[1], sys.argv[2], start_wall=float(sys.argv[3])).start()
p.finished.wait()
"""


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument(
        "--gps-extrapolate",
        type=float,
        default=0.0,
        help="pipeline.gps_extrapolate_s: don't wait for the next GPS fix (0: interpolate)",
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sc = load_scenario("clean", {"flight.legs": [[0.0, 10.0 * args.seconds]], "camera.fps": 30.0})
        flight = simulate(sc, Path(tmp) / "flight")
        rss_before = rss_mb()
        port = free_udp_port()
        cfg = load_config(
            flight.out_dir / "replay.yaml",
            {
                "mavlink.connect": f"udpin:127.0.0.1:{port}",
                "camera.source": f"file:{flight.video}",
                "record.dir": str(Path(tmp) / "runs"),
                "pipeline.gps_extrapolate_s": args.gps_extrapolate,
            },
        )
        start_wall = time.time() + 3.0  # the autopilot and the camera start their timelines together
        peer = subprocess.Popen(
            [sys.executable, "-c", PEER, str(flight.tlog), f"udpout:127.0.0.1:{port}", str(start_wall)]
        )
        daemon = Daemon(
            cfg,
            "benchmark",
            camera=PacedFileCamera(flight.video, start_wall=start_wall),
            stop_when_camera_done=True,
            run_for_s=flight.duration_s + 30,
        )
        wall0, cpu0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
        peak = [rss_mb()]

        async def run() -> None:
            async def sample() -> None:
                while True:
                    peak.append(rss_mb())
                    await asyncio.sleep(1.0)

            t = asyncio.create_task(sample())
            await daemon.run()
            t.cancel()

        asyncio.run(run())
        wall = time.perf_counter() - wall0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
        peer.wait(timeout=30)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    lat = np.array(daemon.stats.verdict_latency_s) * 1000
    fig = {
        "cpu_core_share_30fps": round(cpu / wall, 3),
        "rss_mb": round(max(peak), 1),
        "rss_mb_before_start": round(rss_before, 1),
        "verdict_latency_ms_p50": round(float(np.percentile(lat, 50)), 1) if len(lat) else None,
        "verdict_latency_ms_p99": round(float(np.percentile(lat, 99)), 1) if len(lat) else None,
        "frames": daemon.stats.frames,
        "fps": round(daemon.stats.frames / wall, 1),
        "windows": daemon.stats.windows,
        "gps_extrapolate_s": args.gps_extrapolate,
    }
    print(
        f"{fig['frames']} frames of 640x480 in {wall:.1f} s ({fig['fps']} fps): CPU {cpu:.1f} s = "
        f"{fig['cpu_core_share_30fps']:.0%} of one core; RSS {fig['rss_mb']} MB "
        f"(the process before the daemon started: {fig['rss_mb_before_start']} MB)"
    )
    print(
        f"verdict delay over {len(lat)} windows: p50 {fig['verdict_latency_ms_p50']} ms, "
        f"p99 {fig['verdict_latency_ms_p99']} ms"
        + (
            " (most of it waiting for the GPS fix after the keyframe: see --gps-extrapolate)"
            if not args.gps_extrapolate
            else f" (GPS carried forward up to {args.gps_extrapolate} s)"
        )
    )
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
