"""The daemon short of CPU: a simulated flight flown live by the daemon in a process of its own, held to
a share of one core by a CPU cgroup (v2 `cpu.max`, or v1 `cpu.cfs_quota_us`; root only), against the
simulated autopilot in another process outside the cgroup, as a Raspberry Pi that throttles or runs
other services would hold it. What it judged, sent and dropped comes back as a `ShortOfCpu`.

For `benchmarks/daemon.py` (the quota figures) and `tests/test_short_of_cpu.py`.
"""

from __future__ import annotations

import faulthandler
import itertools
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vospoof_companion.sim.simulate import SimulatedFlight

# The quota's accounting period: 20 ms, the shortest in which 5 % is still the kernel's least quota (1 ms).
# A slow or throttled CPU runs the daemon a little all the time; the default 100 ms period instead lets it
# run 5 ms and then holds it 95 ms, which a HEARTBEAT falling in the hold shows as a 1.1-1.2 s gap.
PERIOD_US = 20_000
# Its weight against whatever else runs: a hundred times the default, so that up to the quota it runs
# when it is ready, as on a Pi whose other services leave it that share: the quota, not the neighbours,
# is what is measured. At the default weight, in the suite beside two other engineers' jobs (load 8-9 on
# two cores), a 5 % daemon's HEARTBEAT once lapsed 2.2 s; beside eight busy loops, 1.22 s at the default
# weight and 1.14 s at this one (one run each).
V2_WEIGHT = 10_000  # cpu.weight: 1-10000, default 100
V1_SHARES = 102_400  # cpu.shares: default 1024
V2_ROOT = Path("/sys/fs/cgroup")
CHILD_MARGIN_S = 20.0  # the daemon's run may outlast the flight by this (its lead-in, the drain)
V1_CPU = Path("/sys/fs/cgroup/cpu")


class QuotaUnavailable(RuntimeError):
    """No CPU cgroup can be made here (not root, or no writable cgroup file system)."""


@dataclass(frozen=True)
class ShortOfCpu:
    """One flight flown in the cgroup: what the daemon did with the frames and what it said."""

    share: float  # of one core
    frames_grabbed: int  # by the camera at its rate
    frames_capped: int  # of those, passed over by `vo.max_fps` (VO needs no more; not a fault)
    frames_used: int  # reached the pipeline
    frames_dropped: int  # replaced at the source before the loop took them (newest kept)
    heartbeat_gaps_max_s: float  # between the daemon's own HEARTBEATs, as sent
    heartbeat_gaps_p95_s: float  # the same, less noisy than the largest of a run's ~50
    verdict_delays_s: list[float]
    declared_after_onset_s: float | None  # None: not declared
    declared_before_onset: bool
    statustexts: list[str]
    cpu_s: float  # the daemon process's CPU time over the run
    wall_s: float

    @property
    def frames_used_share(self) -> float:
        """Of the frames offered to track (the cap's taken), those the pipeline got."""
        return self.frames_used / max(1, self.frames_grabbed - self.frames_capped)


@contextmanager
def cpu_cgroup(share: float, name: str = "vospoof-short-of-cpu") -> Iterator[Path]:
    """A cgroup holding its processes to `share` of one core; yields its `cgroup.procs`. Removed after,
    its processes moved back to the cgroup this one runs in."""
    quota = str(max(1000, int(share * PERIOD_US)))
    made: Path | None = None
    try:
        v2 = V2_ROOT / "cgroup.controllers"
        if v2.exists() and "cpu" in v2.read_text().split():
            made = V2_ROOT / f"{name}-{os.getpid()}"
            made.mkdir()
            (made / "cpu.max").write_text(f"{quota} {PERIOD_US}")
            (made / "cpu.weight").write_text(str(V2_WEIGHT))
        elif (V1_CPU / "cpu.cfs_quota_us").exists():
            made = V1_CPU / f"{name}-{os.getpid()}"
            made.mkdir()
            (made / "cpu.cfs_period_us").write_text(str(PERIOD_US))
            (made / "cpu.cfs_quota_us").write_text(quota)
            (made / "cpu.shares").write_text(str(V1_SHARES))
        else:
            raise QuotaUnavailable("neither cgroup v2's cpu controller nor cgroup v1's cpu hierarchy is here")
    except OSError as e:
        raise QuotaUnavailable(f"cannot make a CPU cgroup: {e}") from e
    try:
        yield made / "cgroup.procs"
    finally:
        home = own_cgroup_procs(made.parent)
        for pid in (made / "cgroup.procs").read_text().split():
            try:
                home.write_text(pid)
            except OSError:
                pass
        for _ in range(50):
            try:
                made.rmdir()
                break
            except OSError:
                time.sleep(0.1)


def own_cgroup_procs(hierarchy: Path) -> Path:
    """The `cgroup.procs` of the cgroup this process is in, in `hierarchy` (v2's root, or v1's cpu)."""
    for line in Path("/proc/self/cgroup").read_text().splitlines():
        _id, controllers, path = line.split(":", 2)
        v2 = hierarchy == V2_ROOT and controllers == ""
        if v2 or "cpu" in controllers.split(","):
            return hierarchy / path.lstrip("/") / "cgroup.procs"
    return hierarchy / "cgroup.procs"


def fly_short_of_cpu(
    flight: SimulatedFlight,
    share: float,
    onset_s: float,
    reduce: int,
    overrides: dict[str, Any],
    until_declared: bool = True,
) -> ShortOfCpu:
    """Fly `flight` at real time with the daemon held to `share` of a core, its camera decoding at
    1/`reduce` of the size (`decode_reduction`); `onset_s` after the flight's start the spoofer takes
    over. `until_declared`: end 2 s after the declaration instead of at the video's end."""
    with cpu_cgroup(share) as procs:
        out = flight.out_dir.parent / f"short-of-cpu-{os.getpid()}-{time.monotonic_ns()}.json"
        fields = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(flight).items()}
        run = {"share": share, "onset_s": onset_s, "reduce": reduce, "until_declared": until_declared}
        args = [json.dumps(fields), str(procs), json.dumps(run), json.dumps(overrides)]
        home = own_cgroup_procs(procs.parent.parent)
        # the child's own limit is the flight plus its margin (`RunLimits.run_for_s`); past that plus a
        # minute it is stuck, and its threads' stacks (faulthandler, on its stderr) say where
        subprocess.run(
            [sys.executable, "-m", "vospoof_companion.daemon.cpu_quota", *args, str(out), str(home)],
            check=True,
            timeout=flight.duration_s + CHILD_MARGIN_S + 60.0,
        )
        got = json.loads(out.read_text())
        out.unlink()
    return ShortOfCpu(**got)


# -- the daemon's process --------------------------------------------------------------------------

PEER = """
import sys
from vospoof_companion.sim.autopilot import SimAutopilot
p = SimAutopilot(sys.argv[1], sys.argv[2], start_wall=float(sys.argv[3])).start()
p.finished.wait()
"""


def _child(argv: list[str]) -> None:
    import asyncio

    import numpy as np

    from vospoof_companion.camera.live import PacedFileCamera
    from vospoof_companion.daemon.app import DaemonStats, RunLimits
    from vospoof_companion.daemon.loopback import Loopback

    fields, procs, run_json, overrides, out, home = argv
    f = json.loads(fields)
    flight = SimulatedFlight(
        Path(f["out_dir"]),
        Path(f["tlog"]),
        Path(f["video"]),
        Path(f["truth"]),
        int(f["frames"]),
        float(f["duration_s"]),
        f["onset_unix_s"],
    )
    run = json.loads(run_json)
    declared_at: list[float] = []

    def done(stats: DaemonStats) -> bool:
        """Checked every 50 ms (`RunLimits.until`): notes when the attack was declared."""
        if stats.declared and not declared_at:
            declared_at.append(time.time())
        return bool(run["until_declared"]) and bool(declared_at) and time.time() > declared_at[0] + 2.0

    limits = RunLimits(run_for_s=flight.duration_s + CHILD_MARGIN_S, camera_done=True, until=done)
    # stuck well past that (seen once, beside four test workers), its threads' stacks go to stderr
    faulthandler.dump_traceback_later(flight.duration_s + CHILD_MARGIN_S + 45.0, exit=True)
    reduce = int(run["reduce"])
    loop = Loopback(
        flight,
        1.0,
        json.loads(overrides),
        lead_s=3.0,
        in_process=False,
        limits=limits,
        camera=lambda start_wall: PacedFileCamera(flight.video, start_wall=start_wall, reduce=reduce),
    )
    daemon = loop.build()
    beats: list[float] = []
    send = daemon.send

    def sending(msg: Any) -> None:
        if msg.get_type() == "HEARTBEAT":
            beats.append(time.monotonic())
        send(msg)

    daemon.send = sending  # type: ignore[method-assign]
    peers: list[subprocess.Popen[bytes]] = []

    def start_peer(lb: Loopback) -> None:
        cmd = [
            sys.executable,
            "-c",
            PEER,
            str(flight.tlog),
            f"udpout:127.0.0.1:{lb.port}",
            str(lb.wall_start),
        ]
        # the autopilot is not the companion: out of the cgroup before it runs a line
        peers.append(subprocess.Popen(cmd, preexec_fn=lambda: Path(home).write_text(str(os.getpid()))))

    Path(procs).write_text(str(os.getpid()))  # from here on, this process is held to the share
    cpu0, wall0 = time.process_time(), time.monotonic()
    asyncio.run(loop.fly(daemon, start_peer))
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    for p in peers:
        p.terminate()
        p.wait(timeout=30)
    onset_wall = loop.wall_start + float(run["onset_s"])
    gaps = [b - a for a, b in itertools.pairwise(beats)]
    declared = [e.time_s for e in daemon.stats.events if type(e.payload).__name__ == "SpoofingDeclared"]
    result = ShortOfCpu(
        share=float(run["share"]),
        frames_grabbed=daemon.camera.frames,
        frames_capped=daemon.camera.capped,
        frames_used=daemon.stats.frames,
        frames_dropped=daemon.camera.dropped,
        heartbeat_gaps_max_s=max(gaps, default=0.0),
        heartbeat_gaps_p95_s=float(np.percentile(gaps, 95)) if gaps else 0.0,
        verdict_delays_s=list(daemon.stats.verdict_latency_s),
        declared_after_onset_s=None if not declared_at else declared_at[0] - onset_wall,
        declared_before_onset=any(t < onset_wall for t in declared),
        statustexts=[s.text for s in daemon.stats.statustexts],
        cpu_s=cpu,
        wall_s=wall,
    )
    Path(out).write_text(json.dumps(asdict(result)))


if __name__ == "__main__":
    _child(sys.argv[1:])
