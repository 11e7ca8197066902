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

from vospoof_companion.camera.live import PacedFileCamera
from vospoof_companion.config import load_config
from vospoof_companion.daemon.app import Daemon, DaemonStats, RunLimits
from vospoof_companion.daemon.sdnotify import SystemdNotifier
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import SimulatedFlight, simulate

SPEED = 4.0


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def small_flight(out: Path, name: str, **overrides: Any) -> SimulatedFlight:
    return simulate(load_scenario(name, {"camera.width": 320, "camera.height": 240, **overrides}), out)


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
) -> Run:
    """Fly `flight` at SPEED x real time; optionally stop the autopilot at `restart_at_s` of flight time
    and start a new one `gap_s` (wall) later, from where the flight then is. `links` wires the autopilot's
    channels and the daemon explicitly; `ground` is entered once the autopilot listens and before the
    daemon starts (a ground station and what stands between it and the autopilot)."""
    peer_conn: str | list[str]
    if links is not None:
        daemon_conn, peer_conn, transport = links.daemon, links.autopilot, "tcp"
    elif transport == "udp":
        port = free_port()
        daemon_conn, peer_conn = f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}"
    else:
        port = free_port(socket.SOCK_STREAM)
        daemon_conn, peer_conn = f"tcp:127.0.0.1:{port}", f"tcpin:127.0.0.1:{port}"
    config = load_config(
        flight.out_dir / "replay.yaml",
        {
            "mavlink.connect": daemon_conn,
            "camera.source": f"file:{flight.video}",
            "gps.latency_s": 0.1 / SPEED,
            "record.dir": str(tmp / "runs"),
            "log.statustext_rate_hz": 20.0,
            **(cfg or {}),
        },
    )
    peer_kw = peer_kw or {}
    # the autopilot and the camera start their timelines together, after the ground side is up
    start_wall = time.time() + (1.0 if ground is None else 6.0)
    peers = [SimAutopilot(flight.tlog, peer_conn, speed=SPEED, start_wall=start_wall, **peer_kw)]
    if transport == "tcp":
        peers[0].start()  # the listener must be up before the daemon connects
        time.sleep(0.3)
    daemon = Daemon(
        config,
        "test",
        camera=PacedFileCamera(flight.video, speed=SPEED, start_wall=start_wall),
        notifier=notifier,
        limits=RunLimits(run_for_s=flight.duration_s / SPEED + 20, camera_done=True),
    )
    stop_garbage = threading.Event()
    if transport == "udp":
        peers[0].start()
    if garbage:
        threading.Thread(target=_spray, args=(port, stop_garbage), daemon=True).start()
    if intruder is not None:  # another sender on the daemon's port: gets the port and a stop event
        threading.Thread(target=intruder, args=(port, stop_garbage), daemon=True).start()
    if restart_at_s is not None:

        def restart() -> None:
            time.sleep(max(0.0, start_wall + restart_at_s / SPEED - time.time()))
            peers[0].stop()
            time.sleep(gap_s)
            peers.append(
                SimAutopilot(
                    flight.tlog, peer_conn, speed=SPEED, start_at_s=restart_at_s + gap_s * SPEED, **peer_kw
                ).start()
            )

        threading.Thread(target=restart, daemon=True).start()
    wall_start = start_wall
    try:
        with ground() if ground is not None else nullcontext():
            stats = asyncio.run(daemon.run())
    finally:
        stop_garbage.set()
        for p in peers:
            p.stop()
    return Run(daemon, stats, peers, wall_start)


def _spray(port: int, stop: threading.Event) -> None:
    """Random bytes at the daemon's UDP port, between the autopilot's packets (a noisy radio)."""
    import os

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        while not stop.wait(0.05):
            s.sendto(os.urandom(40), ("127.0.0.1", port))


def daemon_process(flight: SimulatedFlight, runs: Path, **popen: Any) -> subprocess.Popen:
    """The daemon as systemd runs it, a process of its own: listening on a free loopback port, the
    flight's video as its camera, recording under `runs` (320x240 flights, as `small_flight` makes)."""
    cmd = [sys.executable, "-m", "vospoof_companion", "--connect", f"udpin:127.0.0.1:{free_port()}"]
    for setting in (f"camera.source=file:{flight.video}", "camera.width=320", "camera.height=240"):
        cmd += ["--set", setting]
    return subprocess.Popen([*cmd, "--set", f"record.dir={runs}"], **popen)
