"""`vospoof-companion bench-sitl`: the daemon against a running ArduPilot SITL, attacked, timed.

As a ground station on SITL's first port (`--connect`, SERIAL0) it waits for the autopilot's boot (SITL
boots only once something connects to SERIAL0, and resets the mode at the end of its boot), asks for
the streams it reads (ArduCopter's default rates are 0), switches to GUIDED and sees it in HEARTBEAT, arms,
takes off (each command's COMMAND_ACK checked) and flies north at `--speed` with velocity targets; the
daemon runs in this process on SITL's second port
(`--daemon-connect`, SERIAL1: the companion's own port, whose messages ArduPilot forwards to the ground
station) with the synthetic camera (rendered from SIMSTATE, where the vehicle really is) and a mode
failsafe. After `--clean-s` of flight it drags the GPS east at `--drag-mps` with SIM_GPS1_GLTCH_Y (and
north with `--drag-north`) and prints how long until the ground station saw the daemon's CRITICAL
STATUSTEXT and until the autopilot's HEARTBEAT showed the failsafe mode. The glitch is reset at the end.
The glitch is in degrees (SITL adds it to the GPS's latitude and longitude): the drag east is converted
at the vehicle's latitude, so the bench needs a position before it drags (at an unknown latitude taken as
0, 2 m/s at CMAC's 35.4 deg S came out as 1.63 m/s).
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import vospoof_companion.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)
from vospoof_companion.config.loader import Config
from vospoof_companion.daemon.app import Daemon
from vospoof_companion.mavlink.commands import AckWaiter, CommandResult, command_long
from vospoof_companion.mavlink.messages import MAV_SEVERITY_WARNING, autopilot_heartbeat, message_id
from vospoof_companion.sim.sitl import GLITCH_X, GLITCH_Y

COMPANION = 191
M_PER_DEG = 111_320.0
VELOCITY_ONLY = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
STREAMS_HZ = {"GLOBAL_POSITION_INT": 5.0}  # what the bench reads besides HEARTBEAT (always sent)
CONNECT_S = 30  # attempts, a second apart, to reach SITL's SERIAL0 (started beside the bench, no sleep)
BOOT_S = 60.0  # SITL's boot, from the connection to a HEARTBEAT not in MAV_STATE_BOOT
ARM_S = 90.0  # the EKF has a position and the pre-arm checks pass within this after the boot
MODE_S = 5.0  # a mode ACKed shows in HEARTBEAT within this


class BenchError(RuntimeError):
    """A step of the bench that SITL did not do (no heartbeat, not armed, no take-off)."""


@dataclass(frozen=True)
class BenchOptions:
    connect: str = "tcp:127.0.0.1:5760"  # the ground station's port (SITL SERIAL0)
    daemon_connect: str = "tcp:127.0.0.1:5762"  # the companion's port (SITL SERIAL1)
    altitude_m: float = 40.0
    speed_mps: float = 5.0
    clean_s: float = 60.0  # flown before the glitch: the detector learns its references meanwhile
    drag_mps: float = 2.0  # the glitch ramp, east
    drag_north_mps: float = 0.0
    timeout_s: float = 90.0  # after the glitch starts
    mode: str = "ALT_HOLD"


@dataclass
class BenchResult:
    declared_after_s: float | None = None  # glitch start -> the GCS sees the CRITICAL STATUSTEXT
    mode_after_s: float | None = None  # glitch start -> the autopilot's HEARTBEAT shows the mode
    alert: str = ""
    false_alerts: int = 0  # CRITICAL STATUSTEXTs of the companion before the glitch
    daemon_declared: int = 0  # declarations the daemon made (it may declare without the GCS hearing it)
    warnings: list[str] = field(default_factory=list)  # the daemon's WARNING STATUSTEXTs (camera, VO, GPS)

    def table(self, o: BenchOptions) -> str:
        def s(v: float | None) -> str:
            return "not seen" if v is None else f"{v:.1f} s"

        return "\n".join(
            [
                f"GPS drag {o.drag_mps:g} m/s east, {o.drag_north_mps:g} m/s north, after {o.clean_s:g} s of "
                f"GUIDED flight at {o.speed_mps:g} m/s, {o.altitude_m:g} m",
                f"| declaration seen by the ground station | {s(self.declared_after_s)} |",
                f"| {o.mode} confirmed by the autopilot | {s(self.mode_after_s)} |",
                f"| alerts before the glitch | {self.false_alerts} |",
                f"alert: {self.alert or '-'}",
                *(f"warning: {w}" for w in self.warnings),
                json.dumps(asdict(self)),
            ]
        )


class GroundLink:
    """The bench's ground-station side: what the autopilot says, and commands to it."""

    def __init__(self, connect: str, clock: Callable[[], float]) -> None:
        # TCP: SITL may not listen yet when the bench starts beside it (one attempt a second, CONNECT_S)
        self.conn = mavutil.mavlink_connection(
            connect, source_system=255, source_component=190, dialect="ardupilotmega", retries=CONNECT_S
        )
        self.clock = clock
        self.target = (1, 1)
        self.mav_type = 0
        self.custom_mode: int | None = None
        self.system_status: int | None = None
        self.armed = False
        self.relative_alt_m = 0.0
        self.lat_deg: float | None = None  # none until a GLOBAL_POSITION_INT has come
        self.acks = AckWaiter()
        self.criticals: list[tuple[float, str]] = []  # the companion's CRITICAL STATUSTEXTs, with time

    def pump(self, seconds: float, until: Callable[[], bool] = lambda: False, every: Any = None) -> bool:
        """Read for up to `seconds` (calling `every()` each half second) until `until()`; its last value."""
        end, tick = self.clock() + seconds, 0.0
        while self.clock() < end:
            if until():
                return True
            if every is not None and self.clock() >= tick:
                every()
                tick = self.clock() + 0.5
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is not None:
                self._note(m)
        return until()

    def _note(self, m: Any) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT":
            hb = autopilot_heartbeat(m)
            if hb is not None:
                self.target, self.mav_type = (hb.system_id, hb.component_id), hb.mav_type
                self.custom_mode, self.armed = hb.custom_mode, hb.armed
                self.system_status = int(m.system_status)
        elif kind == "COMMAND_ACK":
            self.acks.feed(m)
        elif kind == "GLOBAL_POSITION_INT" and m.get_srcComponent() != COMPANION:
            self.relative_alt_m, self.lat_deg = m.relative_alt / 1e3, m.lat / 1e7
        elif kind == "STATUSTEXT" and m.get_srcComponent() == COMPANION and m.severity <= 2:
            self.criticals.append((self.clock(), m.text))

    def mode_number(self, name: str) -> int:
        modes = mavutil.mode_mapping_byname(self.mav_type) or {}
        if name not in modes:
            raise BenchError(f"no mode {name} on MAV_TYPE {self.mav_type}")
        return int(modes[name])

    def command(self, command: int, *params: float) -> CommandResult:
        """Send `command` and wait for its COMMAND_ACK (`commands.command_long`, its retries), reading the
        link meanwhile."""

        async def pump() -> None:
            while True:
                m = self.conn.recv_match(blocking=False)
                if m is None:
                    await asyncio.sleep(0.01)
                else:
                    self._note(m)

        async def send() -> CommandResult:
            reader = asyncio.create_task(pump())
            try:
                mav = self.conn.mav
                return await command_long(mav.send, mav, self.acks, *self.target, command, params)
            finally:
                reader.cancel()

        return asyncio.run(send())

    def require(self, what: str, command: int, *params: float) -> None:
        """`command`, which must be ACCEPTED."""
        r = self.command(command, *params)
        if not r.ok:
            raise BenchError(f"{what}: {r.result} after {r.attempts} attempt(s)")

    def velocity(self, north: float, east: float) -> None:
        frame, mask = mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY
        self.conn.mav.set_position_target_local_ned_send(
            0, *self.target, frame, mask, 0, 0, 0, north, east, 0, 0, 0, 0, 0, 0
        )

    def param(self, name: str, value: float) -> None:
        self.conn.mav.param_set_send(*self.target, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)


def run_bench(cfg: Config, o: BenchOptions, clock: Callable[[], float] = time.time) -> BenchResult:
    gcs = GroundLink(o.connect, clock)
    if not gcs.pump(30.0, lambda: gcs.custom_mode is not None):
        raise BenchError(f"no autopilot HEARTBEAT on {o.connect} in 30 s: is SITL running?")
    if not gcs.pump(BOOT_S, lambda: gcs.system_status != mavlink.MAV_STATE_BOOT):
        raise BenchError(f"the autopilot did not finish its boot in {BOOT_S:g} s")
    for name, hz in STREAMS_HZ.items():
        gcs.require(f"stream {name}", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id(name), 1e6 / hz)
    cfg = {**cfg, "mavlink": {**cfg["mavlink"], "connect": o.daemon_connect}}
    cfg["camera"] = {**cfg["camera"], "source": "synthetic"}
    cfg["failsafe"] = {**cfg["failsafe"], "action": "mode", "mode": o.mode}
    daemon = Daemon(cfg, "bench-sitl")
    runner = DaemonThread(daemon)
    result = BenchResult()
    try:
        runner.start()
        _take_off(gcs, o)
        gcs.pump(o.clean_s, every=lambda: gcs.velocity(o.speed_mps, 0.0))
        _attack(gcs, o, result)
    finally:
        for name in (GLITCH_X, GLITCH_Y):
            gcs.param(name, 0.0)
        runner.stop()
        gcs.conn.close()
    result.daemon_declared = daemon.stats.declared
    result.warnings = [s.text for s in daemon.stats.statustexts if s.severity == MAV_SEVERITY_WARNING]
    return result


def _take_off(gcs: GroundLink, o: BenchOptions) -> None:
    """GUIDED (after the boot, confirmed by HEARTBEAT), armed in it, the take-off ACCEPTED, the altitude
    reached. Arming is retried while the pre-arm checks fail (EKF and GPS settling after the boot)."""
    guided = gcs.mode_number("GUIDED")
    end = gcs.clock() + ARM_S
    while True:  # refused (FAILED) until the EKF has a position
        r = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, guided)
        if r.ok:
            break
        if gcs.clock() > end:
            raise BenchError(f"GUIDED refused for {ARM_S:g} s ({r.result}: no position yet?)")
        gcs.pump(2.0)
    if not gcs.pump(MODE_S, lambda: gcs.custom_mode == guided):
        raise BenchError(f"GUIDED was ACCEPTED but HEARTBEAT shows mode {gcs.custom_mode}")
    while not gcs.armed:
        r = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if r.ok:
            gcs.pump(MODE_S, lambda: gcs.armed)
        elif gcs.clock() > end:
            raise BenchError(f"the autopilot did not arm in {ARM_S:g} s ({r.result}: pre-arm checks)")
        else:
            gcs.pump(2.0)
    if gcs.custom_mode != guided:
        raise BenchError(f"armed, but in mode {gcs.custom_mode}, not GUIDED")
    gcs.require("take-off", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, o.altitude_m)
    if not gcs.pump(90.0, lambda: gcs.relative_alt_m >= 0.9 * o.altitude_m):
        seen = "no GLOBAL_POSITION_INT" if gcs.lat_deg is None else f"at {gcs.relative_alt_m:.1f} m"
        raise BenchError(f"no take-off to {o.altitude_m:g} m in 90 s ({seen})")


def _attack(gcs: GroundLink, o: BenchOptions, result: BenchResult) -> None:
    fail_mode = gcs.mode_number(o.mode)
    start = gcs.clock()
    result.false_alerts = len(gcs.criticals)
    gcs.criticals.clear()
    if gcs.lat_deg is None:
        raise BenchError("no GLOBAL_POSITION_INT: the drag east cannot be converted to degrees")
    m_per_deg_lon = M_PER_DEG * max(0.01, math.cos(math.radians(gcs.lat_deg)))

    def step() -> None:
        dt = gcs.clock() - start
        gcs.param(GLITCH_X, o.drag_north_mps * dt / M_PER_DEG)
        gcs.param(GLITCH_Y, o.drag_mps * dt / m_per_deg_lon)
        if result.declared_after_s is None:
            gcs.velocity(o.speed_mps, 0.0)

    def done() -> bool:
        if result.declared_after_s is None and gcs.criticals:
            result.declared_after_s, result.alert = gcs.criticals[0][0] - start, gcs.criticals[0][1]
        if result.declared_after_s is not None and gcs.custom_mode == fail_mode:
            result.mode_after_s = gcs.clock() - start
        return result.mode_after_s is not None

    gcs.pump(o.timeout_s, done, every=step)


class DaemonThread:
    """The daemon on its own asyncio loop in a thread, stopped from here."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self.loop: asyncio.AbstractEventLoop | None = None
        self._thread = threading.Thread(target=self._run, name="daemon", daemon=True)
        self._up = threading.Event()

    def _run(self) -> None:
        async def main() -> None:
            self.loop = asyncio.get_running_loop()
            self._up.set()
            await self.daemon.run()

        asyncio.run(main())

    def start(self) -> None:
        self._thread.start()
        self._up.wait(10.0)

    def stop(self) -> None:
        if self.loop is not None:
            self.loop.call_soon_threadsafe(self.daemon.stop)
        self._thread.join(timeout=15.0)
