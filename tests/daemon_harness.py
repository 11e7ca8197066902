"""Run the real daemon against a SimAutopilot peer over loopback sockets, with a paced video camera."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vospoof_companion.daemon.app import Daemon, DaemonStats, RunLimits
from vospoof_companion.daemon.loopback import Loopback
from vospoof_companion.daemon.sdnotify import SystemdNotifier
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import SimulatedFlight, simulate

SPEED = 4.0


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


SMALL = {"camera.width": 320, "camera.height": 240}  # the daemon tests' frames


def small_flight(out: Path, name: str, **overrides: Any) -> SimulatedFlight:
    return simulate(load_scenario(name, {**SMALL, **overrides}), out)


def small_telemetry(out: Path, name: str, **overrides: Any) -> SimulatedFlight:
    """`small_flight` without its video (`simulate(..., video=False)`)."""
    return simulate(load_scenario(name, {**SMALL, **overrides}), out, video=False)


@dataclass(frozen=True)
class Links:
    """Explicit wiring: the simulated autopilot's channels (each a pymavlink string it opens) and the
    daemon's connection string."""

    autopilot: list[str]
    daemon: str


@dataclass
class Run:
    daemon: Daemon
    stats: DaemonStats
    peers: list[SimAutopilot]
    wall_start: float

    @property
    def seen_statustexts(self) -> list[tuple[int, str]]:
        return [s for p in self.peers for s in p.seen.statustexts]

    @property
    def seen_commands(self) -> list[Any]:  # COMMAND_LONG messages, as pymavlink decoded them
        return [c for p in self.peers for c in p.seen.commands]


def run_daemon(
    flight: SimulatedFlight,
    tmp: Path,
    *,
    transport: str = "udp",
    peer_kw: dict | None = None,
    cfg: dict | None = None,
    restart_at_s: float | None = None,
    gap_s: float = 4.0,
    notifier: SystemdNotifier | None = None,
    garbage: bool = False,
    intruder: Callable[[int, threading.Event], None] | None = None,
    links: Links | None = None,
    ground: Callable[[], AbstractContextManager[Any]] | None = None,
    until: Callable[[DaemonStats], bool] | None = None,
    drain_s: float = 1.0,
) -> Run:
    """Fly `flight` at SPEED x real time, to its end (`drain_s` after the camera's last frame) or until
    `until` holds (the outcome the test is about: `declared`, `confirmed`, `windows(n)`, ...).

    Optionally stop the autopilot at `restart_at_s` of flight time and start a new one `gap_s` (wall)
    later, from where the flight then is (over udp or tcp: a `pair` joins one autopilot). `transport`
    is the daemon's link: "udp", "tcp", or "pair" (in-process, no port). `links` wires the autopilot's
    channels and the daemon explicitly; `ground` is entered once the autopilot listens and before the
    daemon starts (a ground station and what stands between it and the autopilot). `intruder` is another
    sender on the daemon's UDP port: it is given the port and a stop event."""
    loop = Loopback(
        flight,
        SPEED,
        {
            "gps.latency_s": 0.1 / SPEED,
            "record.dir": str(tmp / "runs"),
            "log.statustext_rate_hz": 20.0,
            **(cfg or {}),
        },
        transport="tcp" if links is not None else transport,
        peer_kw=peer_kw or {},
        limits=RunLimits(
            run_for_s=flight.duration_s / SPEED + 20, camera_done=True, drain_s=drain_s, until=until
        ),
        notifier=notifier,
        source="test",
        # the autopilot and the camera start their timelines together, after the ground side is up
        lead_s=1.0 if ground is None else 6.0,
        channels=None if links is None else links.autopilot,
        connect=None if links is None else links.daemon,
    )
    stop_senders = threading.Event()

    def listening(lb: Loopback) -> None:
        if garbage or intruder is not None:
            assert lb.port is not None and transport == "udp", "senders on the daemon's UDP port only"
        if garbage:
            threading.Thread(target=_spray, args=(lb.port, stop_senders), daemon=True).start()
        if intruder is not None:
            threading.Thread(target=intruder, args=(lb.port, stop_senders), daemon=True).start()
        if restart_at_s is not None:
            threading.Thread(target=_restart, args=(lb, restart_at_s, gap_s), daemon=True).start()

    try:
        daemon = loop.build()  # a TCP autopilot listens from here on
        with ground() if ground is not None else nullcontext():
            asyncio.run(loop.fly(daemon, listening))
    finally:
        stop_senders.set()
        loop.stop_peers()
    return Run(daemon, daemon.stats, loop.peers, loop.wall_start)


def _restart(lb: Loopback, at_s: float, gap_s: float) -> None:
    time.sleep(max(0.0, lb.wall_start + at_s / SPEED - time.time()))
    lb.peers[0].stop()
    time.sleep(gap_s)
    lb.peers.append(lb.peer(start_at_s=at_s + gap_s * SPEED).start())


# -- outcomes a run can end at ---------------------------------------------------------------------------


def declared(stats: DaemonStats) -> bool:
    return stats.declared > 0


def said(needle: str) -> Callable[[DaemonStats], bool]:
    """A STATUSTEXT containing `needle` has been sent."""
    return lambda stats: any(needle in s.text for s in stats.statustexts)


def confirmed(stats: DaemonStats) -> bool:
    """The failsafe's mode change was confirmed by the autopilot's HEARTBEAT."""
    return said("confirmed by heartbeat")(stats)


def windows(n: int) -> Callable[[DaemonStats], bool]:
    return lambda stats: stats.windows >= n


def both(*conditions: Callable[[DaemonStats], bool]) -> Callable[[DaemonStats], bool]:
    return lambda stats: all(c(stats) for c in conditions)


def then_for(condition: Callable[[DaemonStats], bool], wall_s: float) -> Callable[[DaemonStats], bool]:
    """`condition`, and `wall_s` more seconds after it first held (to see that nothing more happens)."""
    since: list[float] = []

    def check(stats: DaemonStats) -> bool:
        if not since and condition(stats):
            since.append(time.monotonic())
        return bool(since) and time.monotonic() - since[0] >= wall_s

    return check


def _spray(port: int, stop: threading.Event) -> None:
    """Random bytes at the daemon's UDP port, between the autopilot's packets (a noisy radio)."""
    import os

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        while not stop.wait(0.05):
            s.sendto(os.urandom(40), ("127.0.0.1", port))


@dataclass
class Started:
    """A daemon process that has said it runs (its signal handlers are set, its link is open), and its
    standard error, read to the end by a thread (`err` once the process has ended), so that the pipe
    never fills."""

    process: subprocess.Popen
    lines: list[str]
    reader: threading.Thread

    @property
    def err(self) -> str:
        self.reader.join(10.0)
        return "".join(self.lines)


def started(p: subprocess.Popen, deadline_s: float = 60.0) -> Started:
    """Wait (bounded) for `daemon_process(..., stderr=PIPE, text=True)` to log that it runs: a fixed
    sleep is too short when the machine is busy and the process still imports."""
    lines: list[str] = []
    end = time.monotonic() + deadline_s
    assert p.stderr is not None
    while time.monotonic() < end:
        line = p.stderr.readline()
        if not line:
            raise AssertionError(f"the daemon exited before it ran: {''.join(lines)}")
        lines.append(line)
        if "vospoof-companion running" in line:
            break
    else:
        raise AssertionError(f"the daemon did not run within {deadline_s} s: {''.join(lines)}")
    stream = p.stderr
    reader = threading.Thread(target=lambda: lines.extend(stream), daemon=True)
    reader.start()
    return Started(p, lines, reader)


def daemon_process(flight: SimulatedFlight, runs: Path, **popen: Any) -> subprocess.Popen:
    """The daemon as systemd runs it, a process of its own: listening on loopback port 0 (a free port; it
    logs the one it got), the flight's video as its camera, recording under `runs` (320x240 flights, as
    `small_flight` makes)."""
    cmd = [sys.executable, "-m", "vospoof_companion", "--connect", "udpin:127.0.0.1:0"]
    for setting in (f"camera.source=file:{flight.video}", "camera.width=320", "camera.height=240"):
        cmd += ["--set", setting]
    return subprocess.Popen([*cmd, "--set", f"record.dir={runs}"], **popen)
