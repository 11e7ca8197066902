"""A simulated fleet for the audit's tests and benchmark: short flights of the shipped scenarios, with and
without attacks, laid out as an operator's disk would hold them, plus flights broken on purpose.

Flights are small (320x240 at 5 frames a second, 40 s along a line) so a dozen render in seconds.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav
from vospoof_companion.mavlink.tlog import TlogWriter, read_tlog
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import BOOT_BEFORE_START_S, simulate, video_inputs

SMALL = {"camera.width": 320, "camera.height": 240, "camera.fps": 5.0, "flight.legs": [[0.0, 400.0]]}

# (flight directory, scenario, overrides): eight flights, four of them attacked 20 s after the start
FLIGHTS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("drone1/clean-north", "clean", {}),
    ("drone1/clean-east", "clean", {"seed": 2, "flight.legs": [[400.0, 0.0]]}),
    ("drone1/redirection", "redirection", {"spoof.onset_s": 20.0}),
    ("drone1/velocity", "velocity_1_3", {"spoof.onset_s": 20.0}),
    ("drone2/clean-slow", "clean", {"seed": 3, "flight.speed_mps": 8.0, "flight.legs": [[0.0, 340.0]]}),
    ("drone2/clean-low", "clean", {"seed": 4, "flight.agl_m": 80.0}),
    ("drone2/redirection-10", "redirection", {"spoof.onset_s": 20.0, "spoof.rotation_deg": 10.0, "seed": 5}),
    ("drone2/drift", "drift_1", {"spoof.onset_s": 20.0, "spoof.rotation_deg": 5.0, "seed": 6}),
)
# the redirection again, as the daemon would have recorded it: a run directory
RUN = "drone3/run-000001-20260601-100000"
ATTACKED = {"drone1/redirection", "drone1/velocity", "drone2/redirection-10", "drone2/drift", RUN}
# flights that cannot be judged, and the words their error must contain
BROKEN = {
    "drone3/corrupt-video": "opencv cannot open",
    "drone3/truncated-tlog": "nothing was judged",
    "drone3/no-gps": "no usable gps fix",
    "drone3/loose/lonely": "no video",
}


def _simulate(args: tuple[str, str, dict[str, Any], Path, bool]) -> Path:
    rel, name, overrides, root, video = args
    sc = load_scenario(name, {**SMALL, **overrides})
    return simulate(sc, root / rel, video=video).out_dir


def _video_sources() -> list[str]:
    """Each flight's first flight of the same video (the same camera and motion; drone1's clean line,
    its redirection and its velocity spoof are one): rendered once, copied to the others."""
    inputs = [video_inputs(load_scenario(n, {**SMALL, **o})) for _, n, o in FLIGHTS]
    return [FLIGHTS[inputs.index(k)][0] for k in inputs]


def make_fleet(root: Path, workers: int = 2, broken: bool = True) -> Path:
    """The fleet under `root/fleet`: `FLIGHTS`, one more as a tlog + video pair by stem, one as a run
    directory (`RUN`), and `BROKEN`."""
    fleet = root / "fleet"
    sources = _video_sources()
    jobs = [(rel, n, o, fleet, src == rel) for (rel, n, o), src in zip(FLIGHTS, sources, strict=True)]
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_simulate, jobs))
    for (rel, _, _), first in zip(FLIGHTS, sources, strict=True):
        if first != rel:
            for video_file in ("camera.avi", "camera.times.csv"):
                shutil.copy(fleet / first / video_file, fleet / rel / video_file)
    loose = fleet / "drone3" / "loose"
    loose.mkdir(parents=True)
    src = fleet / "drone1" / "clean-north"
    for name, dst in (
        ("flight.tlog", "pair.tlog"),
        ("camera.avi", "pair.avi"),
        ("camera.times.csv", "pair.times.csv"),
        ("replay.yaml", "pair.yaml"),
    ):
        shutil.copy(src / name, loose / dst)
    _as_run(fleet / "drone1" / "redirection", fleet / RUN)
    if broken:
        _break(src, fleet / "drone3")
    return fleet


def _as_run(src: Path, run: Path) -> None:
    """A simulated flight laid out as the daemon records a run: run.json, config.yaml, flight.tlog, and
    the video as a segment whose times map each frame to the autopilot's boot time."""
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"software": "tests/fleet.py", "tlog": "flight.tlog"}))
    shutil.copy(src / "replay.yaml", run / "config.yaml")
    shutil.copy(src / "flight.tlog", run / "flight.tlog")
    shutil.copy(src / "camera.avi", run / "video-0000.avi")
    boot_at = float(load_scenario("clean")["start_unix_s"]) - BOOT_BEFORE_START_S  # Unix time of boot
    with (src / "camera.times.csv").open() as f, (run / "video-0000.times.csv").open("w") as out:
        rows = list(csv.reader(f))[1:]
        out.write("frame,time_unix_s,autopilot_boot_s\n")
        for i, t in rows:
            out.write(f"{i},{t},{float(t) - boot_at:.6f}\n")


def _break(src: Path, into: Path) -> None:
    for rel in ("corrupt-video", "truncated-tlog", "no-gps"):
        shutil.copytree(src, into / rel, ignore=shutil.ignore_patterns("replay"))
    video = into / "corrupt-video" / "camera.avi"
    video.write_bytes(b"not a video at all " * 4096)
    tlog = into / "truncated-tlog" / "flight.tlog"
    data = tlog.read_bytes()
    tlog.write_bytes(data[: len(data) // 4 + 7])  # a quarter of the flight, cut inside a packet
    _without_fix(src / "flight.tlog", into / "no-gps" / "flight.tlog")
    shutil.copy(src / "flight.tlog", into / "loose" / "lonely.tlog")


def _without_fix(src: Path, dst: Path) -> None:
    """The same log, with the receiver never getting a fix (GPS_FIX_TYPE_NO_FIX throughout)."""
    with TlogWriter(dst, 1, 1) as w:
        for t, msg in read_tlog(src):
            if msg.get_type() == "GPS_RAW_INT":
                msg.fix_type = mav.GPS_FIX_TYPE_NO_FIX
            w.mav.srcSystem, w.mav.srcComponent = msg.get_srcSystem(), msg.get_srcComponent()
            w.write(t, msg)


def worker_pids() -> list[int]:
    """This process's spawned pool workers (not the resource tracker)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == os.getpid() and b"spawn_main" in cmd:
            pids.append(int(d.name))
    return pids


def kill_a_worker_while_busy(done: threading.Event, killed: list[int], out: Path) -> None:
    """SIGKILL one worker of the pool (as the OOM killer would), once, as soon as the first flight's
    result is in `out`: the others are then being judged or waiting. (A fixed 1.5 s after the pool was
    up came after the whole audit once replays had got faster, and killed nothing.)"""
    deadline = time.monotonic() + 60
    while not done.is_set() and time.monotonic() < deadline:
        pids = worker_pids()
        if len(pids) >= 2 and next(out.rglob("audit.json"), None) is not None:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])
            return
        time.sleep(0.02)
