"""The daemon: one asyncio loop drives the pipeline from a live MAVLink link and a live camera.

Threads: the MAVLink reader and the camera grabber hand their data to the loop; everything else (the
pipeline, commands, heartbeats, STATUSTEXT) runs on the loop, so the pipeline stays single-threaded and
exactly the code replay runs. This module wires the concerns together and routes messages; each
concern is a small class of its own:

- `vehicle.VehicleTracker`: which system is our vehicle, link loss (no HEARTBEAT for
  `mavlink.link_timeout_s`) and recovery;
- `streams.StreamRequests`: MAV_CMD_SET_MESSAGE_INTERVAL for the configured streams and those the camera
  needs, re-asserted every 10 s, measured rates logged, refusals reported once and asked again only after
  a reconnection or a reboot; another client lowering them is reported once and not fought over;
- `ground_station`: the wording of every STATUSTEXT, its chunking and rate, NAMED_VALUE_FLOAT per
  window;
- `supervision`: when the camera, the receiver's flag and the link are said, and when systemd is told
  READY and fed its WATCHDOG (not while the autopilot has been silent for `mavlink.watchdog_silent_s`);
- `failsafe.FailsafePolicy` (what to command, in the connected autopilot's vocabulary) and
  `failsafe_action.FailsafeAction` (saying so at connection, and commanding it);
- `camera_nav.CameraNavLink` (`failsafe.action: camera_nav`): the camera's navigation estimate sent at
  each frame, the EKF origin asked for and the parameters read at connection.

The receiver's own spoofing flag (GNSS_INTEGRITY) goes to the pipeline like any telemetry; its first
message says it is there, and its absence `supervision.RECEIVER_WAIT_S` after the first HEARTBEAT is
said once.

HEARTBEAT at 1 Hz, from a thread of its own (a busy loop does not hold it back), as
MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID with the vehicle's system id and component 191
(system_status STANDBY before the first fix and frame, ACTIVE while judging, CRITICAL after a
declaration). The loop's own tasks: the stream requests; supervision every 0.5 s (link, camera stall,
frames dropped, systemd READY / WATCHDOG / STATUS).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from vospoof_companion.camera.frames import Frame, FrameRateCap
from vospoof_companion.camera.live import ThreadedCamera
from vospoof_companion.config.build import Settings, settings
from vospoof_companion.config.loader import Config
from vospoof_companion.cvcompat import cv2
from vospoof_companion.daemon import ground_station as say
from vospoof_companion.daemon.camera_nav import MESSAGES as NAV_MESSAGES
from vospoof_companion.daemon.camera_nav import STREAMS_HZ as NAV_STREAMS_HZ
from vospoof_companion.daemon.camera_nav import CameraNavLink
from vospoof_companion.daemon.cameras import open_camera
from vospoof_companion.daemon.failsafe import FailsafePolicy
from vospoof_companion.daemon.failsafe_action import FailsafeAction
from vospoof_companion.daemon.ground_station import GroundStation, SigningRejects, StatusLine
from vospoof_companion.daemon.recording import Recorder
from vospoof_companion.daemon.sdnotify import SystemdNotifier
from vospoof_companion.daemon.streams import OPTIONAL, StreamRequests
from vospoof_companion.daemon.supervision import (
    CameraView,
    CameraWatch,
    ClockWatch,
    DropWatch,
    ReceiverWatch,
    Watchdog,
    link_line,
)
from vospoof_companion.daemon.telemetry_guard import StreamGuard
from vospoof_companion.daemon.vehicle import LinkChange, VehicleTracker
from vospoof_companion.mavlink.autopilots import autopilot_name
from vospoof_companion.mavlink.commands import AckWaiter, CommandResult, command_long
from vospoof_companion.mavlink.connection import Link, Reader, local_address, open_link
from vospoof_companion.mavlink.messages import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MAV_TYPE_ONBOARD_CONTROLLER,
    SAMPLERS,
    armed_sample,
    boot_time_s,
    message_id,
    stream_stamp_s,
)
from vospoof_companion.mavlink.signing import signature_check
from vospoof_companion.mavlink.timebase import LIVE_TIMEBASE_TYPES, LiveTimeBase
from vospoof_companion.pipeline.events import Event, SpoofingCleared, SpoofingDeclared
from vospoof_companion.pipeline.pipeline import Pipeline, PipelineOutput
from vospoof_companion.pipeline.telemetry import AttitudeSample
from vospoof_companion.pipeline.timing import live_clock_known

log = logging.getLogger("vospoof_companion.daemon")

HEARTBEAT_S = 1.0
# OpenCV's worker threads while the daemon runs: one, its own. Its pool splits each 320x240 frame's LK and
# resize across the cores and spins waiting for work: 13.5 % of a core against 9.5 % with one thread at
# 640x480 and 30 fps (`benchmarks/daemon.py` compares the two; `opencv_threads_default_` figures), and
# the other cores are the video link's and mavlink-router's. None: OpenCV's default (all cores).
OPENCV_THREADS: int | None = 1
GIL_SWITCH_S = 0.001  # the HEARTBEAT's thread waits at most this long of another thread's CPU for the GIL
STREAM_ACK_S = 0.5  # a stream request's COMMAND_ACK is waited for this long (once; it is re-asserted)
GUARDED = frozenset({"GPS_RAW_INT", "ATTITUDE", "GLOBAL_POSITION_INT", "DISTANCE_SENSOR", "SYSTEM_TIME"})


@dataclass(frozen=True)
class RunLimits:
    """When a bounded run (a test, the demo, a benchmark) ends; the service's run ends only when stopped.

    A test ends at its outcome (`until`: declared, mode confirmed, N windows judged) instead of flying
    the whole flight; a file camera's run ends `drain_s` after its last frame, so that the telemetry
    still in flight gets in."""

    run_for_s: float | None = None  # wall seconds at the most
    camera_done: bool = False  # end once the camera has played out (a file), `drain_s` later
    drain_s: float = 3.0
    until: Callable[[DaemonStats], bool] | None = None  # end as soon as this holds (checked every 50 ms)


UNTIL_POLL_S = 0.05


@dataclass
class DaemonStats:
    received: Counter[str] = field(default_factory=Counter)
    sent: Counter[str] = field(default_factory=Counter)
    statustexts: list[StatusLine] = field(default_factory=list)  # those sent (the rate limit let out)
    commands: list[CommandResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    windows: int = 0
    declared: int = 0
    frames: int = 0
    verdict_latency_s: list[float] = field(default_factory=list)  # window's last keyframe capture -> verdict
    refused: Counter[str] = field(default_factory=Counter)  # telemetry refused, by why


class Daemon:
    def __init__(
        self,
        cfg: Config,
        source: str = "config",
        link_factory: Callable[..., Link] = open_link,
        camera: ThreadedCamera | None = None,
        clock: Callable[[], float] = time.time,
        notifier: SystemdNotifier | None = None,
        limits: RunLimits = RunLimits(),
    ) -> None:
        s: Settings = settings(cfg, source)
        self.settings = s
        self.cfg = cfg
        self.clock = clock
        self.pipeline = Pipeline(s.intrinsics, s.detector, s.vo, s.pipeline)
        # the live camera's capture delay against the telemetry is known only where it is configured
        # (the estimate below is reported, not applied), and so the turn check runs only then
        self.pipeline.camera_clock(live_clock_known(s.camera.clock_offset_s))
        self.camera = camera or open_camera(s.camera, s.intrinsics, clock=clock, work_width=s.vo.work_width)
        # VO tracks at most `vo.max_fps`, chosen on the camera's thread before the decode; the frames
        # passed over still reach the recording, undecoded
        self.camera.cap = FrameRateCap(s.vo.max_fps)
        self.camera.record_untracked = s.record.enabled and s.record.video
        self.link_factory = link_factory
        self.notifier = notifier or SystemdNotifier()
        self.limits = limits
        self.tracker = VehicleTracker(s.mavlink.system_id, s.mavlink.link_timeout_s)
        self.streams = StreamRequests(s.mavlink.stream_rates_hz)
        self.streams.add(self.camera.wanted_messages)
        self.gcs = GroundStation(self.send, s.mavlink.statustext_rate_hz, clock)
        self.signing_rejects = SigningRejects()
        self.acks = AckWaiter()
        self.failsafe = FailsafeAction(
            FailsafePolicy(s.failsafe),
            self.gcs,
            self.acks,
            self.send,
            lambda: self.tracker.vehicle,
            lambda: self._declared,
        )
        self.camera_nav = (
            CameraNavLink(
                s.failsafe, self.send, self.acks, self.failsafe, lambda: self.tracker.vehicle, clock=clock
            )
            if s.failsafe.action == "camera_nav"
            else None
        )
        if self.camera_nav is not None:
            self.streams.add(NAV_STREAMS_HZ)
            self.failsafe.ekf_follows = self.camera_nav.ekf_follows
        self.stats = DaemonStats(statustexts=self.gcs.sent, commands=self.failsafe.results)
        self.timebase = LiveTimeBase()
        self.guard = StreamGuard()
        self.clock_watch = ClockWatch(s.camera.clock_offset_s)
        self._first_frame = False
        self._declared = False
        self._link_changes = 0  # found, lost, recovered: a stream measurement across one is not judged
        self.camera_watch = CameraWatch()
        self.drop_watch = DropWatch()
        self.receiver_watch = ReceiverWatch()
        self.watchdog = Watchdog(s.mavlink.watchdog_silent_s)
        self._unheard: list[StatusLine] = []  # what could not be said yet: no autopilot heard
        self._link: Link | None = None
        self._reader: Reader | None = None
        self.recorder = Recorder(
            s.record,
            cfg,
            (s.mavlink.system_id or 1, s.mavlink.component_id),
            (self.camera.name, s.intrinsics.width, s.intrinsics.height, s.camera.fps),
            self._recording_failed,
            clock,
        )
        self._loop: asyncio.AbstractEventLoop | None = None
        self._send_lock = threading.Lock()
        self._heartbeat_stop = threading.Event()
        self._stop = asyncio.Event()
        self.listening = asyncio.Event()  # set once the link is open: `address` is then known
        self.address: tuple[str, int] | None = None  # the socket's own address (port 0 binds a free one)

    # -- life cycle ---------------------------------------------------------------------------------

    async def run(self) -> DaemonStats:
        cv, threads, switch = cv2(), cv2().getNumThreads(), sys.getswitchinterval()
        if OPENCV_THREADS is not None:
            cv.setNumThreads(OPENCV_THREADS)
        # at 5 % of a core, the default 5 ms of another thread's CPU before the GIL changes hands is 100 ms
        sys.setswitchinterval(GIL_SWITCH_S)
        try:
            return await self._run()
        finally:
            cv.setNumThreads(threads)
            sys.setswitchinterval(switch)

    async def _run(self) -> DaemonStats:
        loop = asyncio.get_running_loop()
        m = self.settings.mavlink
        self._link = self.link_factory(m.connect, m.baud, m.system_id or 1, m.component_id, signing=m.signing)
        self.gcs.mav = self.failsafe.mav = self._link.mav
        if self.camera_nav is not None:
            self.camera_nav.mav = self._link.mav
        self._loop = loop
        self.address = local_address(self._link)
        self.listening.set()
        self.recorder.start()
        self._reader = Reader(self._link, loop, self._on_message, clock=self.clock, keep=self._read_ids())
        self._reader.start()
        self.camera.start(loop, self._on_frame)
        log.info(
            "vospoof-companion running: MAVLink %s%s as component %d, camera %s, failsafe %s",
            m.connect,
            "" if self.address is None else f" (bound to {self.address[0]}:{self.address[1]})",
            m.component_id,
            self.camera.name,
            self.settings.failsafe.action,
        )
        heartbeat = threading.Thread(target=self._heartbeat_thread, name="heartbeat", daemon=True)
        heartbeat.start()
        loops = [self._stream_loop(), self._supervise()]
        if self.limits.until is not None:
            loops.append(self._watch_until(self.limits.until))
        tasks = [asyncio.create_task(t) for t in loops]
        try:
            if self.limits.run_for_s is not None:
                await asyncio.wait_for(self._stop.wait(), self.limits.run_for_s)
            else:
                await self._stop.wait()
        except asyncio.TimeoutError:
            pass
        finally:
            self.notifier.stopping()
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self._heartbeat_stop.set()
            heartbeat.join(timeout=2.0)
            self.camera.stop()
            self._reader.stop()
            self._handle(self.pipeline.finish())
            try:
                self._link.close()
            except (OSError, AttributeError):  # pymavlink's TCP close after a failed reconnect
                pass
            self.recorder.close()
        return self.stats

    def stop(self) -> None:
        self._stop.set()

    async def _watch_until(self, until: Callable[[DaemonStats], bool]) -> None:
        while not until(self.stats):
            await asyncio.sleep(UNTIL_POLL_S)
        self.stop()

    def _recording_failed(self, why: str) -> None:
        """From the recorder, on any thread: said once to the ground station; detection goes on."""
        line = say.recording_stopped(why)
        if self._loop is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._say_once_heard, line)
        else:
            self._say_once_heard(line)

    def _say_once_heard(self, line: StatusLine) -> None:
        """Said now when the vehicle is heard, else when it first is (a card full at start-up fails
        before any peer is known, and on udpin pymavlink drops what is sent to nobody)."""
        if self.tracker.vehicle.seen:
            self.gcs.send_line(line)
        else:
            log.warning("%s (said once the autopilot is heard)", line.text)
            self._unheard.append(line)

    # -- sending ------------------------------------------------------------------------------------

    def send(self, msg: Any) -> None:
        """From the loop and the HEARTBEAT's thread: one at a time (pymavlink's sequence number)."""
        assert self._link is not None
        mav = self._link.mav
        v = self.tracker.vehicle
        with self._send_lock:
            if v.seen and mav.srcSystem != v.system_id and not self.settings.mavlink.system_id:
                mav.srcSystem = v.system_id  # a companion shares its vehicle's system id
            try:
                mav.send(msg)
            except OSError as e:  # nobody to send to yet (udpin before the first packet), or a dead link
                log.debug("send %s failed: %s", msg.get_type(), e)
                return
            self.stats.sent[msg.get_type()] += 1
            if self.recorder.active:
                self.recorder.message(self.clock(), bytes(msg.get_msgbuf()))

    def _status(self) -> int:
        if self._declared:
            return MAV_STATE_CRITICAL
        if self._first_frame and self.pipeline.gps_ok:
            return MAV_STATE_ACTIVE
        return MAV_STATE_STANDBY

    def _heartbeat_thread(self) -> None:
        """HEARTBEAT at 1 Hz from a thread of its own, on a fixed grid of the monotonic clock: a loop
        busy with a frame or a window, for long on a CPU short of time (at 5 % of a core, 15 ms of work
        take 300 ms), does not hold it back, and a late send stretches one gap, not every one after it."""
        assert self._link is not None
        due = time.monotonic()
        while not self._heartbeat_stop.is_set():
            self.send(
                self._link.mav.heartbeat_encode(
                    MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, self._status()
                )
            )
            due = max(due + HEARTBEAT_S, time.monotonic() - HEARTBEAT_S / 2)  # a long stall: not a burst
            self._heartbeat_stop.wait(max(0.0, due - time.monotonic()))

    async def _stream_loop(self) -> None:
        assert self._link is not None
        changes_then = self._link_changes
        while True:
            v = self.tracker.vehicle
            if v.seen:
                rates = self.streams.measure(self.clock(), self.stats.received)
                steady = changes_then == self._link_changes and not self.tracker.lost
                changes_then = self._link_changes
                if rates is not None:
                    log.info("measured rates: %s", ", ".join(f"{n} {r:.1f} Hz" for n, r in rates.items()))
                # a period with a link loss in it is slow for that reason, not another client's
                slow = self.streams.review(rates) if rates is not None and steady else None
                if slow is not None:
                    log.warning(
                        "%s: another client on this channel sets the rates; asking again only for "
                        "streams below 30 %% of their rate",
                        slow.text(),
                    )
                    self.gcs.send_line(say.streams_slow(slow.text()))
                await self._request_streams()
            await asyncio.sleep(self.streams.reassert_s if v.seen else 0.5)

    async def _request_streams(self) -> None:
        """One request per stream, each waiting for its ACK, so that a refusal names its stream."""
        assert self._link is not None
        for r in self.streams.due():
            v = self.tracker.vehicle
            result = await command_long(
                self.send,
                self._link.mav,
                self.acks,
                v.system_id,
                v.component_id,
                MAV_CMD_SET_MESSAGE_INTERVAL,
                (r.message_id, r.interval_us),
                ack_timeout_s=STREAM_ACK_S,
                retries=0,
            )
            if self.streams.answered(r.name, result):
                line = say.stream_refused(autopilot_name(v.autopilot), r.name, result.result)
                if r.name in OPTIONAL:
                    log.info("%s: doing without", line.text)
                else:
                    self.gcs.send_line(line)

    async def _supervise(self) -> None:
        while True:
            now = self.clock()
            change = self.tracker.check(now)
            if change is not None:
                self._link_change(change)
            cam = self.camera
            offered = cam.frames - cam.capped  # dropped out of those to track, not of those passed over
            view = CameraView(
                cam.last_frame_wall, cam.failures, cam.finished, cam.error, offered, cam.dropped
            )
            self.gcs.send_line(self.camera_watch.check(now, view))
            self.gcs.send_line(self.drop_watch.check(view))
            found = self.tracker.found_at
            self.gcs.send_line(self.receiver_watch.check(now, found, self.pipeline.receiver.seen))
            clock = self.clock_watch.check(now)
            if clock is not None:
                self._handle(PipelineOutput(events=[clock]))
            self._check_signing(now)
            self._notify(now)
            if self.limits.camera_done and self.camera.finished:
                await asyncio.sleep(self.limits.drain_s)  # let the last telemetry in
                self.stop()
                return
            await asyncio.sleep(0.5)

    def _notify(self, now: float) -> None:
        """systemd: READY once up, then WATCHDOG only while this loop, the camera's thread and the
        link's reader all run and the autopilot is not long silent (`supervision.Watchdog`)."""
        up = self.tracker.vehicle.seen and self._first_frame
        state = f"{self.stats.frames} frames, {self.stats.windows} windows, "
        state += "SPOOFING" if self._declared else "no spoofing"
        n = self.watchdog.tick(now, up, self._threads_alive(), self.tracker.last_heartbeat, state)
        if n.ready:
            self.notifier.ready("autopilot and camera up")
        if n.watchdog:
            self.notifier.watchdog()
        if n.status:
            self.notifier.status(n.status)

    def _threads_alive(self) -> bool:
        camera_ok = self.camera.alive or self.camera.finished
        return camera_ok and self._reader is not None and self._reader.alive

    def _check_signing(self, now: float) -> None:
        """Signed packets refused (someone on the link without the key): said with their count."""
        check = signature_check(self._link)
        if not self.tracker.vehicle.seen:
            return  # said once there is a ground side to hear it (udpin has nobody to send to before)
        line = None if check is None else self.signing_rejects.line(now, check.rejected)
        if line is not None:
            self.gcs.say(line.severity, line.text)

    def _link_change(self, c: LinkChange) -> None:
        self._link_changes += 1
        v = self.tracker.vehicle
        if c.kind == "found":
            log.info(
                "autopilot: system %d component %d, MAV_TYPE %d, autopilot %d",
                v.system_id,
                v.component_id,
                v.mav_type,
                v.autopilot,
            )
            self.failsafe.connected()
            for line in self._unheard:
                self.gcs.send_line(line)
            self._unheard.clear()
            if self.camera_nav is not None:
                self.camera_nav.connected()
        elif c.kind == "lost":
            self.notifier.status("autopilot link lost")
        elif c.kind == "recovered":
            self.streams.reset()  # a refused stream may be there now
        ours = v.system_id if v.seen else self.settings.mavlink.system_id
        self.gcs.send_line(link_line(c, ours))

    # -- receiving ----------------------------------------------------------------------------------

    def _read_ids(self) -> frozenset[int] | None:
        """The ids of the messages `_on_message` reads, so that the reader lets the others go undecoded
        (`Reader.keep`); None, every message, while recording: the tlog keeps all the link brings."""
        if self.settings.record.enabled:
            return None
        kinds = {"HEARTBEAT", "COMMAND_ACK", *GUARDED, *SAMPLERS, *LIVE_TIMEBASE_TYPES}
        kinds |= {*self.streams.rates_hz, *self.camera.wanted_messages}  # the streams asked for: measured
        if self.camera_nav is not None:
            kinds |= NAV_MESSAGES
        return frozenset(message_id(k) for k in kinds)

    def _on_message(self, rx: float, msg: Any) -> None:
        kind = msg.get_type()
        self.stats.received[kind] += 1
        if self.recorder.active:
            self.recorder.message(rx, bytes(msg.get_msgbuf()))
        if kind == "HEARTBEAT":
            change = self.tracker.heartbeat(rx, msg)
            if change is not None:
                self._link_change(change)
            armed = armed_sample(msg, self.timebase.to_wall(None, rx))
            if armed is not None and self.tracker.is_ours(msg):
                self._handle(self.pipeline.armed(armed, rx))
            return
        if not self.tracker.is_ours(msg):
            return  # telemetry of another system, or before we know which vehicle is ours
        if kind == "COMMAND_ACK":
            self.acks.feed(msg)
            return
        if kind in self.camera.wanted_messages:
            self.camera.on_message(msg, rx)
        if self.camera_nav is not None and kind in NAV_MESSAGES:
            self.camera_nav.message(msg, rx)
        if kind in GUARDED and not self.guard.accept(kind, stream_stamp_s(msg), rx):
            return  # a stale or replayed copy, or a stamp that jumps ahead of the stream: counted
        boot = boot_time_s(msg)
        if boot is not None and self.streams.autopilot_clock(boot):
            log.info("autopilot rebooted: its streams are asked for again")
        if boot is not None and kind in LIVE_TIMEBASE_TYPES:
            self.timebase.observe(rx, boot)
        sampler = SAMPLERS.get(kind)
        if sampler is None:
            return
        sample = sampler(msg, self.timebase.to_wall(boot, rx))
        if sample is None:
            if kind == "ATTITUDE":  # not an attitude (a sideways rangefinder is simply not ours)
                self.stats.refused["ATTITUDE out of range"] += 1
            return
        if isinstance(sample, AttitudeSample):
            self.clock_watch.attitude(sample.time_s, sample.yaw_deg)
        self._handle(self.pipeline.add(sample, rx))

    def _on_frame(self, frame: Frame) -> None:
        if frame.tracked:
            self.stats.frames += 1
            self._first_frame = True
            frame = self.recorder.as_recorded(frame)  # what the pipeline judges is what replay will
        offset = self.timebase.offset_s  # the autopilot's boot time this capture maps to, for replay
        self.recorder.frame(frame, None if offset is None else frame.time_s - offset)
        if not frame.tracked:
            return  # passed over by `vo.max_fps`: recorded (marked so: replay passes over it too), not judged
        configured = self.settings.camera.clock_offset_s
        if configured:
            frame = dataclasses.replace(frame, time_s=frame.time_s + configured)
        self._handle(self.pipeline.frame(frame, self.clock()))

    # -- acting on what the pipeline found ------------------------------------------------------------

    def _handle(self, out: PipelineOutput) -> None:
        if self.camera_nav is not None:
            self.camera_nav.outputs(out)  # first: a declaration's rebase before its failsafe
        self.clock_watch.tracks(out.tracks)
        self.recorder.outputs(out.windows, out.events)
        now = self.clock()
        for w in out.windows:
            self.stats.windows += 1
            self.stats.verdict_latency_s.append(now - w.end_time_s)
            if w.judged and self.tracker.vehicle.seen:
                self.gcs.window(w)
        for e in out.events:
            self.stats.events.append(e)
            self.gcs.event(e)
            if isinstance(e.payload, SpoofingDeclared):
                self._declared = True
                self.stats.declared += 1
                self.failsafe.declared()
            elif isinstance(e.payload, SpoofingCleared):
                self._declared = False
                self.failsafe.cleared()
