"""The daemon's cost on the companion: CPU share of one core and resident memory at 640x480, 30 fps,
and the delay from the capture of the frame that completes a window (its last keyframe) to the window's
verdict; the (k-1)/2 keyframes a centred window must wait for are not in it, by construction.

The daemon runs in this process (its reader and camera threads included in the CPU figure), against a
simulated autopilot in a child process on 127.0.0.1, with the simulated flight's video as a live
camera paced at 30 fps (decoding included: a USB camera's MJPG needs it too).

CPU share and frame rate are measured over the steady state only: from the camera grabbing its first
frame to the camera reaching the end of the video, by process CPU time (`time.process_time`: all
threads of this process, not the autopilot's) and wall time snapshots taken on the camera's thread;
each thread's share too (`thread_shares_30fps`, by `time.pthread_getcpuclockid`: MainThread is the
asyncio loop). Start-up (imports, config, link) and the 3 s the daemon waits for the last telemetry
are outside it.

The recording's cost is the difference between runs with and without it (`record.enabled`),
alternated in the same command, and the run directory's size a minute.

The camera's frames are decoded as the daemon decodes a USB camera's MJPG: straight to grey at half
size, VO's working width (`camera/files.py`, `decode_reduction`); and, alternated with those in the
same command, as before, in full colour for VO to convert and shrink (the `full_decode_` figures), so
that the two are compared under the same load on a shared machine.

OpenCV on one thread (the daemon's `app.OPENCV_THREADS`) against OpenCV's default thread pool, alternated
with those too (the `opencv_threads_default_` figure).

VO tracks at most `vo.max_fps` of the camera's 30 frames a second (the shipped default; the rest passed
over before they are decoded), against every frame tracked (`vo.max_fps: 0`, as before the cap),
alternated with those too (the `every_frame_` figures: CPU, keyframes, windows).

Short of CPU (`daemon/cpu_quota.py`, as root where a CPU cgroup can be made; the `quota_` figures are null
elsewhere): the daemon in a process of its own held to 10 % and then 5 % of one core, recording, with a
30 fps 640x480 camera on an attack flight (north at 10 m/s, redirected from 18 s), flown at real time
until 2 s after the declaration (or the video's end): the share of the frames to track (those
`vo.max_fps` takes of the camera's) it used (the rest dropped at the source), the verdict delay p99,
the largest HEARTBEAT gap, whether and when the attack was declared, and the "lost" lines (link, GPS)
it said, which would be false (the autopilot never went silent).

`--only-default`: only the default runs (no recording), `--repeats` of them, each run's figures: to
compare two trees run by run, alternated.

Run: python benchmarks/daemon.py [--seconds S] [--repeats N] [--no-quota | --only-quota | --only-default]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from vospoof_companion.camera.files import decode_reduction
from vospoof_companion.camera.live import PacedFileCamera
from vospoof_companion.config.build import shipped_settings
from vospoof_companion.daemon import app
from vospoof_companion.daemon.cpu_quota import QuotaUnavailable, cpu_cgroup, fly_short_of_cpu
from vospoof_companion.daemon.loopback import Loopback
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


def thread_cpu() -> dict[str, float]:
    """Each Python thread's CPU time so far, by its name (the camera's without its source)."""
    out = {}
    for t in threading.enumerate():
        if t.ident is not None:
            name = "camera" if t.name.startswith("camera-") else t.name
            out[name] = time.clock_gettime(time.pthread_getcpuclockid(t.ident))
    return out


class SteadyStateCamera(PacedFileCamera):
    """The benchmark's camera: the paced video, with (wall, process CPU) snapshots at its first frame
    and when it reaches the end of the video, the steady state between them, and each thread's CPU
    time at both (`thread_shares`)."""

    def __init__(self, *a: Any, **kw: Any) -> None:
        super().__init__(*a, **kw)
        self.first: tuple[float, float] | None = None
        self.last: tuple[float, float] | None = None
        self.frames_before_last = 0
        self.threads: list[dict[str, float]] = []

    def grab(self) -> Any:
        img = super().grab()
        if img is not None and self.first is None:
            self.threads.append(thread_cpu())
            self.first = (time.perf_counter(), time.process_time())
        elif img is None and self.last is None and self.finished:
            self.last = (time.perf_counter(), time.process_time())
            self.threads.append(thread_cpu())
            self.frames_before_last = self.frames
        return img

    def thread_shares(self) -> dict[str, float]:
        """Each thread's share of one core over the steady state (the loop is MainThread)."""
        assert self.first is not None and self.last is not None
        wall = self.last[0] - self.first[0]
        (a, b) = self.threads
        return {n: (b[n] - a.get(n, 0.0)) / wall for n in b}


@dataclass
class Measured:
    cpu_share: float  # steady state, of one core
    whole_share: float
    wall_s: float
    fps: float
    rss_peak_mb: float
    latency_ms: Any  # np.ndarray of verdict delays
    frames: int  # tracked
    keyframes: int
    windows: int
    record_bytes: int  # the run directory's size (0 without recording)
    grabbed: int  # by the camera
    threads: dict[str, float]  # each thread's share of one core over the steady state


def run_once(
    flight: Any,
    tmp: Path,
    record: bool,
    gps_extrapolate: float,
    reduce: int,
    cv_threads: int | None = 1,
    max_fps: float | None = None,
) -> Measured:
    app.OPENCV_THREADS = cv_threads  # the daemon's own setting (1), or OpenCV's default (None) to compare
    runs = tmp / f"runs-{time.monotonic_ns()}"
    loop = Loopback(
        flight,
        1.0,
        {
            "record.enabled": record,
            "record.dir": str(runs),
            "pipeline.gps_extrapolate_s": gps_extrapolate,
            **({} if max_fps is None else {"vo.max_fps": max_fps}),  # None: the shipped default
        },
        source="benchmark",
        lead_s=3.0,  # the autopilot (a process of its own) and the camera start their timelines together
        in_process=False,
        camera=lambda start_wall: SteadyStateCamera(flight.video, start_wall=start_wall, reduce=reduce),
    )
    daemon = loop.build()
    camera = daemon.camera
    assert isinstance(camera, SteadyStateCamera)
    peers: list[subprocess.Popen] = []

    def start_peer(lb: Loopback) -> None:
        connect = f"udpout:127.0.0.1:{lb.port}"
        cmd = [sys.executable, "-c", PEER, str(flight.tlog), connect, str(lb.wall_start)]
        peers.append(subprocess.Popen(cmd))

    peak = [rss_mb()]
    whole0 = (time.perf_counter(), time.process_time())  # for comparison: the whole run, as before

    async def run() -> None:
        async def sample() -> None:
            while True:
                peak.append(rss_mb())
                await asyncio.sleep(1.0)

        t = asyncio.create_task(sample())
        await loop.fly(daemon, start_peer)
        t.cancel()

    asyncio.run(run())
    whole = (time.perf_counter() - whole0[0], time.process_time() - whole0[1])
    for peer in peers:
        peer.wait(timeout=30)
    if camera.first is None or camera.last is None:
        sys.exit("the camera did not play the video to its end: no steady state to measure")
    wall = camera.last[0] - camera.first[0]
    cpu = camera.last[1] - camera.first[1]
    size = sum(f.stat().st_size for f in runs.rglob("*") if f.is_file()) if runs.exists() else 0
    return Measured(
        cpu / wall,
        whole[1] / whole[0],
        wall,
        (camera.frames_before_last - 1) / wall,
        max(peak),
        np.array(daemon.stats.verdict_latency_s) * 1000,
        daemon.stats.frames,
        daemon.pipeline.counts.keyframes,
        daemon.stats.windows,
        size,
        camera.frames,
        camera.thread_shares(),
    )


QUOTA_ONSET_S = 18.0


def short_of_cpu(tmp: Path, reduce: int) -> dict[str, Any]:
    """The `quota_` figures, null where no CPU cgroup can be made."""
    shares = {"10pct": 0.10, "5pct": 0.05}
    keys = ("frames_used_share", "verdict_p99_ms", "heartbeat_gap_max_s", "declared", "declared_after_s")
    try:
        with cpu_cgroup(0.1):
            pass
    except QuotaUnavailable as e:
        print(f"short of CPU: not measured ({e})")
        return {f"quota_{n}_{k}": None for n in shares for k in keys}
    sc = load_scenario(
        "redirection", {"flight.legs": [[0.0, 380.0]], "spoof.onset_s": QUOTA_ONSET_S, "camera.fps": 30.0}
    )
    flight = simulate(sc, tmp / "attack")
    fig: dict[str, Any] = {}
    for name, share in shares.items():
        cfg = {"record.enabled": True, "record.dir": str(tmp / f"runs-{name}")}
        r = fly_short_of_cpu(flight, share, QUOTA_ONSET_S, reduce, cfg)
        p99 = float(np.percentile(r.verdict_delays_s, 99)) * 1000 if r.verdict_delays_s else None
        lost = [s for s in r.statustexts if " lost" in s]
        fig |= {
            f"quota_{name}_frames_used_share": round(r.frames_used_share, 3),
            f"quota_{name}_verdict_p99_ms": None if p99 is None else round(p99, 1),
            f"quota_{name}_heartbeat_gap_max_s": round(r.heartbeat_gaps_max_s, 2),
            f"quota_{name}_heartbeat_gap_p95_s": round(r.heartbeat_gaps_p95_s, 3),
            f"quota_{name}_declared": r.declared_after_onset_s is not None and not r.declared_before_onset,
            f"quota_{name}_declared_after_s": None
            if r.declared_after_onset_s is None
            else round(r.declared_after_onset_s, 1),
            f"quota_{name}_false_lost": len(lost),
        }
        print(
            f"short of CPU, {share:.0%} of one core: {r.frames_used} of {r.frames_grabbed - r.frames_capped} "
            f"frames to track used ({r.frames_dropped} dropped at the source; {r.frames_capped} passed "
            f"over by vo.max_fps), verdict delay p99 {p99 and round(p99)} ms, "
            f"HEARTBEAT gaps up to {r.heartbeat_gaps_max_s:.2f} s (p95 {r.heartbeat_gaps_p95_s:.3f}), "
            "declared "
            + (f"{r.declared_after_onset_s:.1f} s after the onset" if r.declared_after_onset_s else "NOT")
            + (f", said {lost}" if lost else ", no false 'lost'")
            + f"; the daemon used {r.cpu_s / r.wall_s:.1%} of a core"
        )
    return fig


def default_runs(flight: Any, tmp: Path, n: int, gps_extrapolate: float, reduce: int) -> dict[str, Any]:
    """`--only-default`: n runs of the shipped settings without recording, each one's figures."""
    runs = [run_once(flight, tmp, False, gps_extrapolate, reduce) for _ in range(n)]
    for m in runs:
        print(
            f"CPU {m.cpu_share:.2%} of one core: "
            + ", ".join(f"{k} {v:.2%}" for k, v in m.threads.items())
            + f"; {m.frames} frames tracked, {m.keyframes} keyframes, {m.windows} windows"
        )
    return {
        "cpu_core_share_30fps_runs": [round(m.cpu_share, 4) for m in runs],
        "thread_shares_30fps_runs": [{k: round(v, 4) for k, v in m.threads.items()} for m in runs],
        "keyframes_runs": [m.keyframes for m in runs],
        "windows_runs": [m.windows for m in runs],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--repeats", type=int, default=2, help="runs with and without recording, alternated")
    ap.add_argument(
        "--gps-extrapolate",
        type=float,
        default=0.0,
        help="pipeline.gps_extrapolate_s: don't wait for the next GPS fix (0: interpolate)",
    )
    ap.add_argument("--no-quota", action="store_true", help="skip the short-of-CPU runs")
    ap.add_argument("--only-quota", action="store_true", help="only the short-of-CPU runs")
    ap.add_argument("--only-default", action="store_true", help="only the default runs, each one's figures")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sc = load_scenario("clean", {"flight.legs": [[0.0, 10.0 * args.seconds]], "camera.fps": 30.0})
        flight = simulate(sc, Path(tmp) / "flight")
        rss_before = rss_mb()
        cam = sc["camera"]
        reduced = decode_reduction(cam["width"], cam["height"], shipped_settings().vo.work_width)
        if args.only_default:
            print(json.dumps(default_runs(flight, Path(tmp), args.repeats, args.gps_extrapolate, reduced)))
            return
        off: list[Measured] = []
        on: list[Measured] = []
        full_off: list[Measured] = []
        full_on: list[Measured] = []
        threaded: list[Measured] = []
        every: list[Measured] = []
        for _ in range(0 if args.only_quota else args.repeats):  # alternated: a load burst hits all alike
            off.append(run_once(flight, Path(tmp), False, args.gps_extrapolate, reduced))
            full_off.append(run_once(flight, Path(tmp), False, args.gps_extrapolate, 1))
            on.append(run_once(flight, Path(tmp), True, args.gps_extrapolate, reduced))
            full_on.append(run_once(flight, Path(tmp), True, args.gps_extrapolate, 1))
            threaded.append(run_once(flight, Path(tmp), False, args.gps_extrapolate, reduced, None))
            every.append(run_once(flight, Path(tmp), False, args.gps_extrapolate, reduced, max_fps=0.0))
        quota = {} if args.no_quota else short_of_cpu(Path(tmp), reduced)
    if args.only_quota:
        print(json.dumps(quota))
        return
    base = off[0]
    lat = np.concatenate([m.latency_ms for m in off])
    share_off = float(np.mean([m.cpu_share for m in off]))
    share_on = float(np.mean([m.cpu_share for m in on]))
    mb_per_min = float(np.mean([m.record_bytes / 1e6 / (m.wall_s / 60.0) for m in on]))
    full_off_share = float(np.mean([m.cpu_share for m in full_off]))
    full_on_share = float(np.mean([m.cpu_share for m in full_on]))
    every_share = float(np.mean([m.cpu_share for m in every]))
    fig = {
        "cpu_core_share_30fps": round(share_off, 3),
        "cpu_core_share_whole_run": round(float(np.mean([m.whole_share for m in off])), 3),
        "record_cpu_core_share_30fps": round(share_on - share_off, 3),
        "record_mb_per_min": round(mb_per_min, 1),
        "decode_reduce": reduced,
        "full_decode_cpu_core_share_30fps": round(full_off_share, 3),
        "full_decode_record_cpu_core_share_30fps": round(full_on_share - full_off_share, 3),
        "decode_cpu_ratio": round(share_off / full_off_share, 2),
        "opencv_threads_default_cpu_core_share_30fps": round(
            float(np.mean([m.cpu_share for m in threaded])), 3
        ),
        "max_fps": shipped_settings().vo.max_fps,
        "every_frame_cpu_core_share_30fps": round(every_share, 3),
        "max_fps_cpu_ratio": round(share_off / every_share, 2),
        "keyframes": base.keyframes,
        "every_frame_keyframes": every[0].keyframes,
        "every_frame_windows": every[0].windows,
        "every_frame_frames": every[0].frames,
        "thread_shares_30fps": {
            n: round(float(np.mean([m.threads.get(n, 0.0) for m in off])), 4) for n in base.threads
        },
        "rss_mb": round(max(m.rss_peak_mb for m in off), 1),
        "rss_mb_recording": round(max(m.rss_peak_mb for m in on), 1),
        "rss_mb_before_start": round(rss_before, 1),
        "verdict_latency_ms_p50": round(float(np.percentile(lat, 50)), 1) if len(lat) else None,
        "verdict_latency_ms_p99": round(float(np.percentile(lat, 99)), 1) if len(lat) else None,
        "frames": base.frames,
        "frames_grabbed": base.grabbed,
        "steady_state_s": round(base.wall_s, 1),
        "fps": round(base.fps, 1),
        "windows": base.windows,
        "runs_each": args.repeats,
        "gps_extrapolate_s": args.gps_extrapolate,
        **quota,
    }
    print(
        f"{fig['frames']} frames of 640x480 per run; steady state (first frame to end of video) "
        f"{base.wall_s:.1f} s at {fig['fps']} fps: CPU {fig['cpu_core_share_30fps']:.1%} of one core "
        f"without recording (over the whole run, start-up and tail included: "
        f"{fig['cpu_core_share_whole_run']:.1%}); RSS {fig['rss_mb']} MB "
        f"(the process before the daemon started: {fig['rss_mb_before_start']} MB)"
    )
    print(
        f"recording (MJPG passed through, tlog, outputs): +{fig['record_cpu_core_share_30fps']:.1%} of one "
        f"core ({share_on:.1%} against {share_off:.1%}, {args.repeats} runs each, alternated), "
        f"{fig['record_mb_per_min']} MB a minute, RSS {fig['rss_mb_recording']} MB"
    )
    print(
        f"decode: grey at 1/{reduced} size {share_off:.1%} of one core against {full_off_share:.1%} "
        f"decoding in full colour (x{fig['decode_cpu_ratio']}); recording "
        f"{share_on:.1%} against {full_on_share:.1%}; same runs, alternated"
    )
    print(
        f"VO at most {fig['max_fps']:g} frames a second (vo.max_fps, the default): {share_off:.1%} of one "
        f"core, {base.frames} of {base.grabbed} frames tracked, {base.keyframes} keyframes, {base.windows} "
        f"windows; every frame tracked (vo.max_fps 0): {every_share:.1%} (x{fig['max_fps_cpu_ratio']}), "
        f"{every[0].frames} frames, {every[0].keyframes} keyframes, {every[0].windows} windows; same runs, "
        "alternated"
    )
    print(
        "per thread (no recording, the default): "
        + ", ".join(f"{n} {v:.2%}" for n, v in fig["thread_shares_30fps"].items())
        + " of one core (MainThread: the asyncio loop)"
    )
    print(
        f"OpenCV on one thread (the daemon's): {share_off:.1%} of one core against "
        f"{fig['opencv_threads_default_cpu_core_share_30fps']:.1%} with OpenCV's default thread pool; "
        "same runs, alternated"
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
