"""The daemon's supervision rules: when to tell the ground station about its camera, its receiver and
its autopilot link, and when systemd is told it is ready and alive.

Pure: each rule is fed what the daemon observed and the time, and returns what to say (a
`ground_station.StatusLine`, whose wording lives there) or what to tell systemd; `app.Daemon` only
carries it out, every 0.5 s. So each rule is tested on its own, in milliseconds (tests/test_supervision.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

from vospoof_companion.daemon import ground_station as say
from vospoof_companion.daemon.ground_station import StatusLine
from vospoof_companion.daemon.vehicle import LinkChange
from vospoof_companion.pipeline.clock import ClockOffsetEstimator, ClockParams
from vospoof_companion.pipeline.events import ClockAligned, Event
from vospoof_companion.vo.odometry import TrackResult

STALL_S = 2.0  # no frame for this long: the camera has stalled
RECEIVER_WAIT_S = 5.0  # no GNSS_INTEGRITY (1 Hz where sent) this long after the first HEARTBEAT: none
CLOCK_TURN_DEG = 240.0  # the camera turned this much: estimate its clock offset (ClockOffsetEstimator)


@dataclass(frozen=True)
class CameraView:
    """What the camera's thread last showed the loop."""

    last_frame_wall: float | None  # the daemon's clock at its last frame; None: no frame yet
    failures: int  # opens or reads that failed
    finished: bool  # a file that has played out (not a stall)
    error: str  # its last failure, "" once it reads again
    grabbed: int = 0  # frames the camera delivered to its slot
    dropped: int = 0  # of those, replaced by a newer one before the loop took them


class CameraWatch:
    """`camera stalled` once when no frame has come for `stall_s` (or none ever, after a failure), and
    `camera back` once when frames come again; a file camera that has played out has not stalled."""

    def __init__(self, stall_s: float = STALL_S) -> None:
        self.stall_s = stall_s
        self.stalled = False

    def check(self, now: float, cam: CameraView) -> StatusLine | None:
        last = cam.last_frame_wall
        stalled = (last is not None and now - last > self.stall_s) or (last is None and cam.failures > 0)
        if stalled and not self.stalled and not cam.finished:
            self.stalled = True
            return say.camera_stalled(cam.error)
        if not stalled and self.stalled:
            self.stalled = False
            return say.camera_back()
        return None


class DropWatch:
    """Once: the loop has been too slow for the camera (a CPU short of time, throttled or shared),
    more than `min_share` of its frames and more than `min_frames` of them dropped at the source. VO
    works on the frames it gets (keyframes go by overlap, not by frame count), so this is said, not
    acted on."""

    def __init__(self, min_frames: int = 30, min_share: float = 0.1) -> None:
        self.min_frames, self.min_share = min_frames, min_share
        self.said = False

    def check(self, cam: CameraView) -> StatusLine | None:
        if self.said or cam.dropped <= self.min_frames or cam.dropped <= self.min_share * cam.grabbed:
            return None
        self.said = True
        return say.frames_dropped(cam.dropped, cam.grabbed)


class ReceiverWatch:
    """Once: no GNSS_INTEGRITY `wait_s` after the autopilot's first HEARTBEAT, so the receiver's own
    spoofing flag is not available. Its first message instead is said as an event of the pipeline."""

    def __init__(self, wait_s: float | None = None) -> None:
        self.wait_s = RECEIVER_WAIT_S if wait_s is None else wait_s  # read here: a test shortens it
        self.done = False

    def check(self, now: float, found_at: float | None, seen: bool) -> StatusLine | None:
        if self.done or found_at is None:
            return None
        if seen:
            self.done = True
        elif now - found_at > self.wait_s:
            self.done = True
            return say.no_receiver_flag()
        return None


def link_line(change: LinkChange, ours: int) -> StatusLine | None:
    """What the ground station hears of a change of the autopilot link (`VehicleTracker` reports each
    loss and each recovery once); `ours` is our vehicle's system id. Its arrival is said by the failsafe
    (what a declaration would command on it)."""
    if change.kind == "other_vehicle":
        return say.other_autopilot(change.system_id, ours)
    if change.kind == "lost":
        return say.link_lost(change.silent_s)
    if change.kind == "recovered":
        return say.link_recovered()
    return None


@dataclass(frozen=True)
class Notify:
    """What systemd is told this tick."""

    ready: bool = False  # READY=1, once
    watchdog: bool = False  # WATCHDOG=1 (with the status)
    status: str = ""  # STATUS=, when not empty


class Watchdog:
    """READY once the autopilot and the camera are both up. Then WATCHDOG each tick only while the
    daemon can do its job: its threads (the camera's, the link's reader) run, and the autopilot has
    not been silent for more than `silent_s` (0: never starved for silence). Starved, systemd restarts
    the service (WatchdogSec) instead of it running blind: a dead thread, or a link that a restart
    (a new socket, a reopened serial port) may bring back."""

    def __init__(self, silent_s: float) -> None:
        self.silent_s = silent_s
        self.ready = False

    def tick(
        self,
        now: float,
        up: bool,
        threads_alive: bool,
        last_heartbeat: float | None,
        status: str,
    ) -> Notify:
        """`up`: the autopilot has been seen and a frame has come; `last_heartbeat`: its reception time."""
        became_ready = not self.ready and up
        self.ready = self.ready or up
        if not self.ready:
            return Notify()
        silent = 0.0 if last_heartbeat is None else now - last_heartbeat
        if self.silent_s > 0 and silent > self.silent_s:
            return Notify(became_ready, False, f"autopilot silent for {silent:.0f} s: watchdog not fed")
        if not threads_alive:
            return Notify(became_ready)
        return Notify(became_ready, True, status)


class ClockWatch:
    """The camera's latency against the telemetry, from its rotation against ATTITUDE yaw: estimated
    once the camera has turned `turn_deg`, and reported once (an event). It is applied only when
    configured (`camera.clock_offset_s`, `configured_s`), so that a recording replays exactly."""

    def __init__(self, configured_s: float | None, turn_deg: float = CLOCK_TURN_DEG) -> None:
        self.configured_s = configured_s
        self.turn_deg = turn_deg
        self.estimator: ClockOffsetEstimator | None = ClockOffsetEstimator(ClockParams(max_offset_s=2.0))

    def attitude(self, time_s: float, yaw_deg: float) -> None:
        if self.estimator is not None:
            self.estimator.add_attitude(time_s, yaw_deg)

    def tracks(self, tracks: Iterable[TrackResult]) -> None:
        if self.estimator is not None:
            for r in tracks:
                self.estimator.add_frame(r.time_s, r.heading_rad, r.chain)

    def check(self, now: float) -> Event[ClockAligned] | None:
        est = self.estimator
        if est is None or est.turn_deg < self.turn_deg:
            return None
        self.estimator = None
        c = est.estimate()
        if self.configured_s is not None:
            c = dataclasses.replace(c, why=f"configured {self.configured_s:+.3f} s is in use")
        payload = ClockAligned(
            c.offset_s, "estimated", c.observable, c.turn_deg, c.residual_deg, c.why, c.uncertainty_s
        )
        return Event(now, None, None, payload)
