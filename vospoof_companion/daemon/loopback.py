"""The daemon live against a simulated autopilot over loopback, with a paced file camera: the one set-up
that the demo, the tests and the benchmarks fly.

The daemon opens its link first on port 0 (a free port the kernel picks, never one guessed and handed
on, which another process could take in between); the simulated autopilot is then pointed at the port the
daemon got (UDP), or listens on port 0 itself and the daemon connects to the port it got (TCP), or the
two are joined in-process (`pair`: no port at all, `mavlink/pair.py`; for the rules above the link). The
autopilot's telemetry and the camera's frames start on one timeline, `lead_s` after the set-up, `speed`
times faster than the flight; `vo.max_fps` is scaled with it (a camera's frames come `speed` times
as often on the wall clock, and VO tracks as many of the flight's as a live run would).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from vospoof_companion.camera.live import PacedFileCamera, ThreadedCamera
from vospoof_companion.config.loader import load_config
from vospoof_companion.daemon.app import Daemon, RunLimits
from vospoof_companion.daemon.sdnotify import SystemdNotifier
from vospoof_companion.mavlink.connection import open_link
from vospoof_companion.mavlink.pair import PairEnd, pair, pair_factory
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.simulate import SimulatedFlight

TRANSPORTS = ("udp", "tcp", "pair")


@dataclass
class Loopback:
    """One flight flown by the daemon over loopback. `overrides` are config keys over the flight's own
    `replay.yaml` (the loopback wiring and the paced camera are set here); `peer_kw` go to the simulated
    autopilot. `channels`, where given, are the autopilot's own connection strings (several channels, as
    an autopilot's serial ports) and `connect` the daemon's: wired as given, nothing on port 0."""

    flight: SimulatedFlight
    speed: float
    overrides: Mapping[str, Any] = field(default_factory=dict)
    transport: str = "udp"
    peer_kw: Mapping[str, Any] = field(default_factory=dict)
    limits: RunLimits | None = None
    notifier: SystemdNotifier | None = None
    source: str = "loopback"
    lead_s: float = 1.0
    channels: Sequence[str] | None = None
    connect: str | None = None
    camera: Callable[[float], ThreadedCamera] | None = None  # given the timeline's start; else paced video
    # False: no simulated autopilot in this process; `fly`'s `on_listening` starts one elsewhere (a
    # process of its own, where the daemon's CPU time is measured without it)
    in_process: bool = True

    def __post_init__(self) -> None:
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport: got {self.transport!r}, expected one of {TRANSPORTS}")
        self.peers: list[SimAutopilot] = []
        self.port: int | None = None  # the daemon's (UDP) or the autopilot's (TCP) bound port
        self.wall_start = 0.0  # when the flight's timeline starts, on the wall clock
        self._pair: tuple[PairEnd, PairEnd] | None = None  # (the daemon's end, the autopilot's), `pair`

    def peer(self, start_at_s: float = 0.0, **kw: Any) -> SimAutopilot:
        """A simulated autopilot on this loopback's wiring (a second one after a restart, say)."""
        if self.channels is not None:
            connect: str | PairEnd | list[str] = list(self.channels)
        elif self.transport == "pair":
            if self._pair is None or self.peers:
                raise ValueError("transport pair: one autopilot per pair (a restart needs udp or tcp)")
            connect = self._pair[1]
        elif self.transport == "udp":
            connect = f"udpout:127.0.0.1:{self.port}"
        else:
            connect = f"tcpin:127.0.0.1:{self.port or 0}"
        options: dict[str, Any] = {**self.peer_kw, **kw}
        if start_at_s == 0.0:  # on the camera's timeline; a later one joins the flight where it then is
            options["start_wall"] = self.wall_start
        else:
            options["start_at_s"] = start_at_s
        return SimAutopilot(self.flight.tlog, connect, speed=self.speed, **options)

    def build(self) -> Daemon:
        """The daemon, its camera paced on the shared timeline; a TCP autopilot is listening already."""
        self.wall_start = time.time() + self.lead_s
        if self.transport == "pair" and self.channels is None:
            self._pair = pair()
        if self.channels is not None or self.transport in ("tcp", "pair"):
            first = self.peer().start()  # the listener must be up before the daemon connects
            self.peers.append(first)
            if self.channels is None and self.transport == "tcp":
                self.port = first.addresses[0][1]
        if self.connect is not None:
            connect = self.connect
        elif self.transport == "udp":
            connect = "udpin:127.0.0.1:0"
        elif self.transport == "pair":
            connect = "pair"  # said in the daemon's log; the link is the pair's end, below
        else:
            connect = f"tcp:127.0.0.1:{self.port}"
        cfg = load_config(
            self.flight.out_dir / "replay.yaml",
            {"mavlink.connect": connect, "camera.source": f"file:{self.flight.video}", **self.overrides},
        )
        cap = cfg["vo"]["max_fps"]
        if cap and self.speed != 1.0:  # frames a second of the flight's time, as a real camera's
            cfg["vo"]["max_fps"] = min(1000.0, cap * self.speed)
        if self.camera is not None:
            camera = self.camera(self.wall_start)
        else:
            camera = PacedFileCamera(self.flight.video, speed=self.speed, start_wall=self.wall_start)
        whole_flight = RunLimits(run_for_s=self.flight.duration_s / self.speed + 20, camera_done=True)
        limits = self.limits or whole_flight
        link = open_link if self._pair is None else pair_factory(self._pair[0])
        return Daemon(cfg, self.source, link, camera=camera, notifier=self.notifier, limits=limits)

    async def fly(self, daemon: Daemon, on_listening: Callable[[Loopback], None] | None = None) -> None:
        """Run `daemon` to its limits; a UDP autopilot starts once the daemon's port is known, then
        `on_listening` (intruders on the port, a restart, a sampler)."""
        task = asyncio.create_task(daemon.run())
        listening = asyncio.create_task(daemon.listening.wait())
        try:
            await asyncio.wait({task, listening}, return_when=asyncio.FIRST_COMPLETED)
            if not listening.done():  # the daemon ended before its link was up: its error is the answer
                listening.cancel()
                await task
                return
            if self.transport == "udp" and self.channels is None:  # the daemon listens: on this port
                assert daemon.address is not None
                self.port = daemon.address[1]
                if self.in_process:
                    self.peers.append(self.peer().start())
            if on_listening is not None:
                on_listening(self)
            await task
        finally:
            self.stop_peers()

    def stop_peers(self) -> None:
        for p in self.peers:
            p.stop()
