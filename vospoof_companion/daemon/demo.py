"""`vospoof-companion demo`: the daemon, live, against a built-in simulated autopilot on loopback.

A redirection attack is simulated (tlog + camera video), a `SimAutopilot` replays it over UDP on
127.0.0.1 at twice real time, the daemon reads the video as a live camera at the same pace, and every
line the simulated autopilot's ground station would see from the companion is printed. With
`autopilot="px4"` the flight is a PX4 multicopter's whose receiver also reports the spoofing itself
(GNSS_INTEGRITY DETECTED 3 s after the onset), and the failsafe is PX4's ALTCTL.
"""

from __future__ import annotations

import asyncio
import tempfile
from pathlib import Path

from vospoof_companion.daemon.app import DaemonStats, RunLimits
from vospoof_companion.daemon.loopback import Loopback
from vospoof_companion.mavlink.autopilots import mode_name
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

SPEED = 2.0


def run_demo(workdir: str | None = None, say=print, autopilot: str = "ardupilot") -> DaemonStats:  # type: ignore[no-untyped-def]
    tmp = tempfile.TemporaryDirectory() if workdir is None else None
    root = Path(workdir or tmp.name)  # type: ignore[union-attr]
    say("1/3 simulating a flight with a GPS spoofing attack (a 20 deg redirection after 35 s) ...")
    scenario = {"flight.legs": [[0.0, 700.0]], "spoof.onset_s": 35.0, "autopilot": autopilot}
    if autopilot == "px4":
        scenario["gps.integrity"] = [[0.0, "NOT_SPOOFED"], [38.0, "DETECTED"]]
    flight = simulate(load_scenario("redirection", scenario), root / "flight")
    mode = "ALTCTL" if autopilot == "px4" else "ALT_HOLD"
    loop = Loopback(
        flight,
        SPEED,
        {
            "gps.latency_s": 0.1 / SPEED,
            "failsafe.action": "mode",
            "failsafe.mode": "ALT_HOLD",
            "failsafe.px4_mode": "ALTCTL",
            "record.dir": str(root / "runs"),
        },
        peer_kw={"say": say},
        limits=RunLimits(run_for_s=flight.duration_s / SPEED + 30, camera_done=True),
        source="demo",
    )

    def listening(lb: Loopback) -> None:
        say(
            f"2/3 the daemon listens on udp 127.0.0.1:{lb.port} with failsafe 'mode {mode}'; "
            f"the simulated autopilot replays the flight to it at {SPEED:g}x"
        )

    daemon = loop.build()
    asyncio.run(loop.fly(daemon, listening))
    stats, ap = daemon.stats, loop.peers[0]
    say("3/3 summary")
    say("  the attack began 35 s into the flight")
    say(
        f"  frames {stats.frames}, keyframes {daemon.pipeline.counts.keyframes}, windows "
        f"{stats.windows} ({daemon.pipeline.counts.judged} judged)"
    )
    say(
        f"  declarations {stats.declared}; STATUSTEXT sent {len(stats.statustexts)}; "
        f"NAMED_VALUE_FLOAT sent {stats.sent['NAMED_VALUE_FLOAT']}"
    )
    for c in stats.commands:
        say(f"  command {c.command}: {c.result} after {c.attempts} attempt(s)")
    now = "unchanged" if ap.custom_mode is None else mode_name(ap.autopilot, ap.mav_type, ap.custom_mode)
    say(
        f"  the autopilot saw {len(ap.seen.heartbeats)} companion heartbeats, "
        f"{len(ap.seen.message_intervals)} SET_MESSAGE_INTERVAL requests, "
        f"mode now {now}"
    )
    if tmp is not None:
        tmp.cleanup()
    return stats
