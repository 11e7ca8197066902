"""The daemon: one asyncio loop drives the pipeline from a live MAVLink link and a live camera.

Threads: the MAVLink reader and the camera grabber hand their data to the loop; everything else (the
pipeline, commands, heartbeats, STATUSTEXT) runs on the loop, so the pipeline stays single-threaded and
exactly the code replay runs. The loop's tasks:

- HEARTBEAT at 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID with the vehicle's system id
  and component 191; system_status STANDBY before the first fix and frame, ACTIVE while judging,
  CRITICAL after a declaration;
- stream requests (MAV_CMD_SET_MESSAGE_INTERVAL), re-asserted every 10 s; measured rates logged;
- supervision every 0.5 s: autopilot link loss (no HEARTBEAT for 3 s) and recovery, camera stall,
  systemd READY / WATCHDOG / STATUS.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.live import SyntheticLiveCamera, ThreadedCamera, open_camera
from vospoof_companion.config.build import detector_params, intrinsics, pipeline_params, vo_params
from vospoof_companion.config.loader import Config
from vospoof_companion.daemon.failsafe import FailsafeConfig, FailsafePolicy, Vehicle
from vospoof_companion.daemon.sdnotify import SystemdNotifier
from vospoof_companion.daemon.timebase import LiveTimeBase
from vospoof_companion.mavlink.commands import AckWaiter, CommandResult, command_long
from vospoof_companion.mavlink.connection import Link, Reader, open_link
from vospoof_companion.mavlink.messages import (
    altitude_sample,
    attitude_sample,
    boot_time_s,
    gps_sample,
    integrity_sample,
)
from vospoof_companion.mavlink.statustext import RateLimiter, statustext_fields
from vospoof_companion.mavlink.tlog import TlogWriter
from vospoof_companion.pipeline.events import Event
from vospoof_companion.pipeline.pipeline import Pipeline, PipelineOutput

log = logging.getLogger("vospoof_companion.daemon")

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 3, 4, 5
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MESSAGE_IDS = {
    "GPS_RAW_INT": 24,
    "GLOBAL_POSITION_INT": 33,
    "ATTITUDE": 30,
    "SYSTEM_TIME": 2,
    "SIMSTATE": 164,
    "GNSS_INTEGRITY": 441,
}
SEVERITY = {
    "spoofing_declared": 2,
    "spoofing_cleared": 6,
    "vo_degraded": 4,
    "vo_recovered": 6,
    "gps_lost": 4,
    "gps_recovered": 6,
    "link": 4,
    "failsafe": 2,
    "camera": 4,
}
GCS_TYPES = {6}  # MAV_TYPE_GCS
INTEGRITY_WAIT_S = 5.0  # GNSS_INTEGRITY (1 Hz where sent) not seen this long after the first HEARTBEAT


# NAMED_VALUE_FLOAT names (10 characters at most) of the window measures sent after each judged window
NAMED_VALUES = (
    ("SEDCP", "sedcp"),
    ("HOD_AD", "hod_ad"),
    ("HOD_TD", "hod_td"),
    ("COURSE", "course"),
    ("CRS_CUSUM", "course_cusum"),
    ("SPEED", "speed"),
    ("SPD_CUSUM", "speed_cusum"),
)


@dataclass
class DaemonStats:
    received: Counter[str] = field(default_factory=Counter)
    sent: Counter[str] = field(default_factory=Counter)
    statustexts: list[tuple[int, str]] = field(default_factory=list)
    commands: list[CommandResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    windows: int = 0
    declared: int = 0
    verdict_latency_s: list[float] = field(default_factory=list)  # window's last keyframe capture -> verdict


class Daemon:
    def __init__(
        self,
        cfg: Config,
        source: str = "config",
        link_factory: Callable[..., Link] = open_link,
        camera: ThreadedCamera | None = None,
        clock: Callable[[], float] = time.time,
        notifier: SystemdNotifier | None = None,
        run_for_s: float | None = None,
        stop_when_camera_done: bool = False,
    ) -> None:
        self.cfg = cfg
        m = cfg["mavlink"]
        self.clock = clock
        self.intr = intrinsics(cfg, source)
        self.pipeline = Pipeline(
            self.intr, detector_params(cfg, source), vo_params(cfg, source), pipeline_params(cfg, source)
        )
        self.failsafe = FailsafePolicy(FailsafeConfig.from_mapping(cfg["failsafe"]))
        self.camera = camera or open_camera(cfg, self.intr, clock=clock)
        self.link_factory = link_factory
        self.notifier = notifier or SystemdNotifier()
        self.run_for_s = run_for_s
        self.stop_when_camera_done = stop_when_camera_done
        self.component_id = int(m["component_id"])
        if self.component_id in (0, 255) or not 1 <= self.component_id <= 254:
            raise ValueError(
                f"mavlink.component_id: got {self.component_id}, expected 1..254 (never 255, a GCS)"
            )
        self.system_id = int(m["system_id"])
        self.vehicle = Vehicle()
        self.timebase = LiveTimeBase()
        self.acks = AckWaiter()
        self.stats = DaemonStats()
        self.limiter = RateLimiter(float(cfg["log"]["statustext_rate_hz"]), 5)
        self._text_id = 0
        self._last_autopilot_hb: float | None = None
        self._first_autopilot_hb: float | None = None
        self._integrity_said = False
        self._link_lost = False
        self._first_frame = False
        self._ready = False
        self._declared = False
        self._frame_count = 0
        self._camera_stalled = False
        self._link: Link | None = None
        self._reader: Reader | None = None
        self._tlog: TlogWriter | None = None
        self._stop = asyncio.Event()
        self._last_alt_agl: float | None = None

    # -- life cycle ---------------------------------------------------------------------------------

    async def run(self) -> DaemonStats:
        loop = asyncio.get_running_loop()
        self._link = self.link_factory(
            self.cfg["mavlink"]["connect"],
            int(self.cfg["mavlink"]["baud"]),
            self.system_id or 1,
            self.component_id,
        )
        self._open_tlog()
        self._reader = Reader(self._link, loop, self._on_message, clock=self.clock)
        self._reader.start()
        self.camera.start(loop, self._on_frame)
        log.info(
            "vospoof-companion running: MAVLink %s as component %d, camera %s, failsafe %s",
            self.cfg["mavlink"]["connect"],
            self.component_id,
            self.camera.name,
            self.failsafe.config.action,
        )
        tasks = [
            asyncio.create_task(t) for t in (self._heartbeat_loop(), self._stream_loop(), self._supervise())
        ]
        try:
            if self.run_for_s is not None:
                await asyncio.wait_for(self._stop.wait(), self.run_for_s)
            else:
                await self._stop.wait()
        except asyncio.TimeoutError:
            pass
        finally:
            self.notifier.stopping()
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self.camera.stop()
            self._reader.stop()
            self._flush(self.pipeline.finish())
            try:
                self._link.close()
            except (OSError, AttributeError):  # pymavlink's TCP close after a failed reconnect
                pass
            if self._tlog:
                self._tlog.close()
        return self.stats

    def stop(self) -> None:
        self._stop.set()

    def _open_tlog(self) -> None:
        d = str(self.cfg["log"]["tlog_dir"])
        if not d:
            return
        try:
            path = Path(d)
            path.mkdir(parents=True, exist_ok=True)
            name = time.strftime("vospoof-%Y%m%d-%H%M%S.tlog", time.gmtime(self.clock()))
            self._tlog = TlogWriter(path / name, self.system_id or 1, self.component_id)
            log.info("recording the link to %s", path / name)
        except OSError as e:
            log.warning("cannot record a tlog in %s: %s (continuing without)", d, e)

    # -- sending ------------------------------------------------------------------------------------

    def send(self, msg: Any) -> None:
        assert self._link is not None
        mav = self._link.mav
        if self.vehicle.seen and mav.srcSystem != self.vehicle.system_id and not self.system_id:
            mav.srcSystem = self.vehicle.system_id
        try:
            mav.send(msg)
        except OSError as e:  # nobody to send to yet (udpin before the first packet), or a dead link
            log.debug("send %s failed: %s", msg.get_type(), e)
            return
        self.stats.sent[msg.get_type()] += 1
        if self._tlog is not None:
            self._tlog.write_raw(self.clock(), bytes(msg.get_msgbuf()))

    def statustext(self, severity: int, text: str) -> None:
        """Send `text` (chunked as ArduPilot does), rate limited; it is always logged."""
        log.log(logging.WARNING if severity <= 4 else logging.INFO, "STATUSTEXT %d: %s", severity, text)
        if not self.limiter.allow(self.clock()):
            return
        self._text_id = self._text_id % 255 + 1
        assert self._link is not None
        for part, text_id, seq in statustext_fields(text, self._text_id):
            self.send(self._link.mav.statustext_encode(severity, part, text_id, seq))
        self.stats.statustexts.append((severity, text))

    def _status(self) -> int:
        if self._declared:
            return MAV_STATE_CRITICAL
        if self._first_frame and self.pipeline.gps_ok:
            return MAV_STATE_ACTIVE
        return MAV_STATE_STANDBY

    async def _heartbeat_loop(self) -> None:
        while True:
            assert self._link is not None
            self.send(
                self._link.mav.heartbeat_encode(
                    MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, self._status()
                )
            )
            await asyncio.sleep(1.0)

    async def _stream_loop(self) -> None:
        rates = dict(self.cfg["mavlink"]["stream_rates_hz"])
        if isinstance(self.camera, SyntheticLiveCamera):
            rates["SIMSTATE"] = 10.0
        last_counts: Counter[str] = Counter()
        last_t = self.clock()
        while True:
            if self.vehicle.seen:
                for name, hz in rates.items():
                    if hz and name in MESSAGE_IDS:
                        assert self._link is not None
                        self.send(
                            self._link.mav.command_long_encode(
                                self.vehicle.system_id,
                                self.vehicle.component_id,
                                MAV_CMD_SET_MESSAGE_INTERVAL,
                                0,
                                MESSAGE_IDS[name],
                                1e6 / hz,
                                0,
                                0,
                                0,
                                0,
                                0,
                            )
                        )
                now = self.clock()
                measured = {
                    n: (self.stats.received[n] - last_counts[n]) / max(1e-6, now - last_t) for n in rates
                }
                if any(last_counts.values()):
                    log.info("measured rates: %s", ", ".join(f"{n} {r:.1f} Hz" for n, r in measured.items()))
                last_counts = Counter({n: self.stats.received[n] for n in rates})
                last_t = now
            await asyncio.sleep(10.0 if self.vehicle.seen else 0.5)

    async def _supervise(self) -> None:
        timeout = float(self.cfg["mavlink"]["link_timeout_s"])
        while True:
            now = self.clock()
            hb = self._last_autopilot_hb
            if hb is not None and not self._link_lost and now - hb > timeout:
                self._link_lost = True
                self.notifier.status("autopilot link lost")
                log.warning("autopilot link lost: no HEARTBEAT for %.1f s", now - hb)
            last = self.camera.last_frame_wall
            stalled = (last is not None and now - last > 2.0) or (last is None and self.camera.failures > 0)
            if stalled and not self._camera_stalled and not self.camera.finished:
                self._camera_stalled = True
                self.statustext(
                    SEVERITY["camera"], f"VOSPOOF camera stalled: {self.camera.error or 'no frames'}"
                )
            elif not stalled and self._camera_stalled:
                self._camera_stalled = False
                self.statustext(6, "VOSPOOF camera back")
            self._say_integrity(now)
            if not self._ready and self.vehicle.seen and self._first_frame:
                self._ready = True
                self.notifier.ready("autopilot and camera up")
            if self._ready:
                self.notifier.watchdog()  # only while this loop runs: a hung loop gets restarted
                self.notifier.status(
                    f"{self._frame_count} frames, {self.stats.windows} windows, "
                    f"{'SPOOFING' if self._declared else 'no spoofing'}"
                )
            if self.stop_when_camera_done and self.camera.finished:
                await asyncio.sleep(3.0)  # let the last telemetry in
                self.stop()
                return
            await asyncio.sleep(0.5)

    def _say_integrity(self, now: float) -> None:
        """Once, at connection: whether the receiver's own spoofing flag (GNSS_INTEGRITY) comes at all.
        Its first message says so itself (a gnss_spoofing_state event); its absence is said here."""
        first = self._first_autopilot_hb
        if self._integrity_said or first is None:
            return
        if self.pipeline.receiver.seen:
            self._integrity_said = True
        elif now - first > INTEGRITY_WAIT_S:
            self._integrity_said = True
            self.statustext(6, "VOSPOOF no GNSS_INTEGRITY: no receiver spoofing flag")

    # -- receiving ----------------------------------------------------------------------------------

    def _on_message(self, rx: float, msg: Any) -> None:
        kind = msg.get_type()
        self.stats.received[kind] += 1
        if self._tlog is not None:
            self._tlog.write_raw(rx, bytes(msg.get_msgbuf()))
        if kind == "HEARTBEAT":
            self._on_heartbeat(rx, msg)
            return
        if not self.vehicle.seen or msg.get_srcSystem() != self.vehicle.system_id:
            return  # telemetry of another system, or before we know which vehicle is ours
        boot = boot_time_s(msg)
        if boot is not None and kind in ("ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME"):
            self.timebase.observe(rx, boot)
        if kind == "GPS_RAW_INT":
            t = self.timebase.to_wall(msg.time_usec / 1e6, rx) if 0 < msg.time_usec < 1e15 else rx
            s = gps_sample(msg, t)
            if s is not None:
                self._flush(self.pipeline.gps(s, rx))
        elif kind == "ATTITUDE":
            self._flush(
                self.pipeline.attitude(attitude_sample(msg, self.timebase.to_wall(boot or 0.0, rx)), rx)
            )
        elif kind == "GLOBAL_POSITION_INT":
            a = altitude_sample(msg, self.timebase.to_wall(boot or 0.0, rx))
            self._last_alt_agl = a.agl_m
            self._flush(self.pipeline.altitude(a, rx))
        elif kind == "GNSS_INTEGRITY":
            self._flush(self.pipeline.integrity(integrity_sample(msg, rx), rx))
        elif kind == "COMMAND_ACK":
            self.acks.feed(msg)
        elif kind == "SIMSTATE" and isinstance(self.camera, SyntheticLiveCamera):
            self.camera.update_truth(
                msg.lat / 1e7,
                msg.lng / 1e7,
                self._last_alt_agl or 0.0,
                math.degrees(msg.yaw),
                math.degrees(msg.roll),
                math.degrees(msg.pitch),
            )

    def _on_heartbeat(self, rx: float, msg: Any) -> None:
        if (
            msg.autopilot == MAV_AUTOPILOT_INVALID
            or msg.type in GCS_TYPES
            or msg.type == MAV_TYPE_ONBOARD_CONTROLLER
        ):
            return  # a GCS, a companion, a gimbal: not our autopilot
        src = msg.get_srcSystem()
        if self.vehicle.seen and src != self.vehicle.system_id:
            return
        if self.system_id and src != self.system_id:
            return
        first = not self.vehicle.seen
        self.vehicle = Vehicle(
            True,
            src,
            msg.get_srcComponent(),
            int(msg.type),
            int(msg.autopilot),
            bool(msg.base_mode & 128),
            int(msg.custom_mode),
        )
        self._last_autopilot_hb = rx
        if first:
            log.info(
                "autopilot: system %d component %d, MAV_TYPE %d, autopilot %d",
                src,
                msg.get_srcComponent(),
                msg.type,
                msg.autopilot,
            )
            self._first_autopilot_hb = rx
            ready = self.failsafe.check(self.vehicle)
            self.statustext(6 if ready.ok else 3, f"VOSPOOF {ready.text}")
        if self._link_lost:
            self._link_lost = False
            log.info("autopilot link recovered")
            self.statustext(6, "VOSPOOF link to autopilot recovered")

    def _on_frame(self, frame: Frame) -> None:
        self._frame_count += 1
        self._first_frame = True
        self._flush(self.pipeline.frame(frame, self.clock()))

    # -- acting on what the pipeline found ------------------------------------------------------------

    def _flush(self, out: PipelineOutput) -> None:
        now = self.clock()
        for w in out.windows:
            self.stats.windows += 1
            self.stats.verdict_latency_s.append(now - w.end_time_s)
            if w.judged and self._link is not None and self.vehicle.seen:
                boot_ms = int(self.clock() * 1000) & 0xFFFFFFFF
                for name, key in NAMED_VALUES:
                    if key in w.measures:
                        self.send(
                            self._link.mav.named_value_float_encode(boot_ms, name.encode(), w.measures[key])
                        )
                if w.course_offset_deg is not None:
                    offset = w.course_offset_deg
                    self.send(self._link.mav.named_value_float_encode(boot_ms, b"CRS_OFS", offset))
        for e in out.events:
            self.stats.events.append(e)
            self._on_event(e)

    def _on_event(self, e: Event) -> None:
        where = "" if e.lat_deg is None else f" at {e.lat_deg:.5f},{e.lon_deg:.5f}"
        hhmmss = time.strftime("%H:%M:%S", time.gmtime(e.details.get("onset_time_unix_s") or e.time_s))
        if e.type == "spoofing_declared":
            self._declared = True
            self.stats.declared += 1
            onset = e.details.get("onset_lat")
            began = "" if onset is None else f" from {onset:.5f},{e.details.get('onset_lon'):.5f}"
            fired = ", ".join(
                f"{m} {f['value']:.3g}>{f['threshold']:g}" for m, f in e.details.get("fired", {}).items()
            )
            self.statustext(
                SEVERITY[e.type],
                f"VOSPOOF GPS SPOOFING declared{where} since {hhmmss}Z{began} ({fired})",
            )
            decision = self.failsafe.decide(self.vehicle)
            log.warning("failsafe: %s", decision.reason)
            if decision.command is not None:
                asyncio.get_running_loop().create_task(self._command(decision.command))
            elif self.failsafe.config.action != "none":
                self.statustext(SEVERITY["failsafe"], f"VOSPOOF failsafe not sent: {decision.reason}")
        elif e.type == "spoofing_cleared":
            self._declared = False
            self.failsafe.on_cleared()
            self.statustext(SEVERITY[e.type], f"VOSPOOF spoofing cleared{where}")
        elif e.type in ("vo_degraded", "gps_lost"):
            self.statustext(
                SEVERITY[e.type], f"VOSPOOF {e.type.replace('_', ' ')}: {e.details.get('reason', '')}"
            )
        elif e.type == "gps_latency_estimated":
            d = e.details
            self.statustext(
                6,
                f"VOSPOOF GPS latency {d['latency_s']:.2f} s"
                + ("" if d["observable"] else " (configured; not observable yet)"),
            )
        elif e.type == "references_learned":
            self.statustext(6, "VOSPOOF learned " + ", ".join(f"{k} {v:.3g}" for k, v in e.details.items()))
        elif e.type == "gnss_spoofing_state":
            d = e.details
            severity = {"DETECTED": 2, "MITIGATED": 4}.get(d["state"], 6)
            was = "" if d["was"] is None else f" (was {d['was']})"
            self.statustext(severity, f"VOSPOOF GNSS receiver {d['receiver']}: spoofing {d['state']}{was}")
        elif e.type in ("vo_recovered", "gps_recovered"):
            self.statustext(SEVERITY[e.type], f"VOSPOOF {e.type.replace('_', ' ')}")

    async def _command(self, cmd: Any) -> None:
        assert self._link is not None
        self.statustext(2, f"VOSPOOF failsafe: {cmd.why}")
        result = await command_long(
            self.send,
            self._link.mav,
            self.acks,
            self.vehicle.system_id,
            self.vehicle.component_id,
            cmd.command,
            cmd.params,
        )
        self.stats.commands.append(result)
        log.warning("command %d: %s after %d attempt(s)", cmd.command, result.result, result.attempts)
        if not result.ok:
            self.statustext(2, f"VOSPOOF failsafe command {result.result}")
            return
        if cmd.mode is not None:
            for _ in range(30):
                await asyncio.sleep(0.1)
                if cmd.mode.reached(self.vehicle.custom_mode):
                    self.statustext(2, "VOSPOOF failsafe mode confirmed by heartbeat")
                    return
            self.statustext(2, "VOSPOOF failsafe mode NOT confirmed by heartbeat")
