"""`failsafe.action: camera_nav` on the link: the camera's navigation estimate sent, its parameters read.

The estimate is `nav.estimator.CameraNav`'s (pure); this only wires it: the pipeline's outputs and the
autopilot's GPS_GLOBAL_ORIGIN and ATTITUDE in, VISION_POSITION_ESTIMATE and VISION_SPEED_ESTIMATE out at
each frame VO placed (`nav/messages.py`; what the camera does not know is not sent: ArduPilot reads
VISION_SPEED_ESTIMATE's covariance not at all), stamped by a monotonic clock at the frame's capture.
At connection it asks for the EKF origin (MAV_CMD_REQUEST_MESSAGE, again every `ORIGIN_RETRY_S` until
it comes: ArduPilot sends it once, when the origin is set) and reads the parameters that make the
failsafe work (PARAM_REQUEST_READ), which `nav.autopilot_params` judges and the failsafe says once. A
declaration rebases the estimate on the last trusted fix before the failsafe switches the source set;
after the switch, `ekf_follows` watches EKF_STATUS_REPORT and LOCAL_POSITION_NED (`nav/follow.py`)
before the failsafe commands the mode; VO degrading, or the position lost, hands the failsafe back to
the plain mode.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Awaitable, Callable
from typing import Any

from pymavlink.dialects.v20 import all as mav

from vospoof_companion.config.sections import FailsafeConfig
from vospoof_companion.daemon.failsafe import Vehicle
from vospoof_companion.daemon.failsafe_action import FailsafeAction
from vospoof_companion.detection.types import StateChange
from vospoof_companion.mavlink.autopilots import PX4
from vospoof_companion.mavlink.commands import AckWaiter, command_long
from vospoof_companion.nav.autopilot_params import nav_param_names, nav_readiness
from vospoof_companion.nav.estimator import DEGRADED_VAR, CameraNav, Origin
from vospoof_companion.nav.follow import FOLLOW_S, CameraFix, EkfReport, Follow, judge
from vospoof_companion.nav.messages import MonotonicStamps, odometry, vision_position, vision_speed
from vospoof_companion.pipeline.events import ReferencesLearned, SpoofingCleared, SpoofingDeclared, VoDegraded
from vospoof_companion.pipeline.pipeline import PipelineOutput

log = logging.getLogger(__name__)

PARAM_WAIT_S = 3.0  # each round of PARAM_REQUEST_READ waits this long for its PARAM_VALUEs
PARAM_ROUNDS = 3
ORIGIN_RETRY_S = 5.0
LOW_AGL_M = 5.0  # below this a landing that loses the camera lands where it is (LAND)
LANDING_MODES = frozenset({"RTL", "SMART_RTL", "LAND"})
MAX_AGE_S = 5.0  # a frame's age (wall clock less its time) beyond this is a clock that jumped, not a lag
MESSAGES = frozenset(
    {"PARAM_VALUE", "GPS_GLOBAL_ORIGIN", "ATTITUDE", "EKF_STATUS_REPORT", "LOCAL_POSITION_NED"}
)
# asked for while camera_nav is configured: what shows the EKF took the camera's position (nav/follow.py)
STREAMS_HZ = {"EKF_STATUS_REPORT": 2.0, "LOCAL_POSITION_NED": 5.0}


class CameraNavLink:
    def __init__(
        self,
        config: FailsafeConfig,
        send: Callable[[Any], None],
        acks: AckWaiter,
        failsafe: FailsafeAction,
        vehicle: Callable[[], Vehicle],
        monotonic: Callable[[], float] = time.monotonic,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.config, self.send, self.acks, self.failsafe, self.vehicle = config, send, acks, failsafe, vehicle
        self.monotonic, self.clock = monotonic, clock
        self.nav = CameraNav()
        self.stamps = MonotonicStamps()
        self.mav: Any = None  # set when the link is open
        self.params: dict[str, float] = {}
        self._attitude: tuple[float, float, float] | None = None
        # EKF_STATUS_REPORT's flags and LOCAL_POSITION_NED's north and east, when they came, and how
        # many of each have come (a check takes only those after its start)
        self._flags: tuple[int, float, int] | None = None
        self._local: tuple[float, float, float, int] | None = None
        self._sent: CameraFix | None = None  # the newest camera position sent
        self._ekf_on_camera = False  # the EKF was seen to follow the camera (this declaration)
        self._tasks: set[asyncio.Task[None]] = set()

    def connected(self) -> None:
        """The autopilot's first HEARTBEAT: ask for the EKF origin and read the parameters."""
        for job in (self._read_params(), self._ask_origin()):
            task = asyncio.get_running_loop().create_task(job)
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    def message(self, msg: Any, rx_s: float | None = None) -> None:
        """One of `MESSAGES`, received at `rx_s` (the wall clock; now if not given)."""
        rx = self.clock() if rx_s is None else rx_s
        kind = msg.get_type()
        if kind == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "replace")
            self.params[name.rstrip("\0")] = float(msg.param_value)
        elif kind == "GPS_GLOBAL_ORIGIN":
            o = Origin(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3)
            if math.isfinite(o.lat_deg + o.lon_deg) and (o.lat_deg, o.lon_deg) != (0.0, 0.0):
                if not self.nav.has_origin:
                    log.info("EKF origin %.7f, %.7f, %.1f m", o.lat_deg, o.lon_deg, o.alt_m)
                self.nav.origin(o)
        elif kind == "ATTITUDE":
            self._attitude = (float(msg.roll), float(msg.pitch), float(msg.yaw))
        elif kind == "EKF_STATUS_REPORT":
            self._flags = (int(msg.flags), rx, 1 + (self._flags[2] if self._flags else 0))
        elif kind == "LOCAL_POSITION_NED":
            count = 1 + (self._local[3] if self._local else 0)
            self._local = (float(msg.x), float(msg.y), rx, count)
            if self._ekf_on_camera:
                self.nav.inertial(rx, float(msg.x), float(msg.y))

    async def ekf_follows(self, sleep: Callable[[float], Awaitable[None]]) -> Follow:
        """After the switch to the camera's source set: polled (every 0.1 s of `sleep`, for up to
        `FOLLOW_S`) until the EKF's reports that came since say it is on the camera's position."""
        flags0, local0 = (self._flags or (0, 0.0, 0))[2], (self._local or (0.0, 0.0, 0.0, 0))[3]
        follow = judge(None, None)
        for _ in range(int(FOLLOW_S / 0.1)):
            await sleep(0.1)
            flags, local = self._flags, self._local
            if flags is None or local is None or flags[2] == flags0 or local[3] == local0:
                continue  # nothing new from the EKF since the switch
            follow = judge(EkfReport(flags[0], flags[1], local[0], local[1], local[2]), self._sent)
            if follow.ok:
                self._ekf_on_camera = True  # its position from now on bridges the camera's gaps
                return follow
        return follow

    def outputs(self, out: PipelineOutput) -> None:
        """The pipeline's outputs, before the daemon acts on them: a declaration is rebased here first,
        so the source set switches onto the camera's position, not the spoofed one."""
        for kf in out.keyframes:
            self.nav.keyframe(kf)
        for e in out.events:
            p = e.payload
            if isinstance(p, ReferencesLearned):
                self.nav.references(p.references)
            elif isinstance(p, SpoofingDeclared):
                if not self.nav.declared(trusted_until(p.change)):
                    log.error("camera_nav: no trusted fix before the onset to carry forward")
            elif isinstance(p, SpoofingCleared):
                self.nav.cleared()
                self._ekf_on_camera = False
            elif isinstance(p, VoDegraded):
                self.failsafe.vo_degraded(p.reason)
        for r in out.tracks:
            self.nav.track(r)
            self._send_estimate(r.time_s)

    def _send_estimate(self, t: float) -> None:
        if self.mav is None or not self.vehicle().seen or self._attitude is None or not self.nav.has_origin:
            return
        est = self.nav.at(t)
        if est is None:
            return
        if est.carried and est.position_var_m2 >= DEGRADED_VAR:
            # lost for longer than a gap can be bridged: nothing true to send, the plain mode instead;
            # landing on the camera and near the ground (where a camera loses it), LAND
            agl = self.nav.agl_m
            low = agl is not None and agl < LOW_AGL_M and self.config.camera_nav_mode in LANDING_MODES
            where = f" {agl:.0f} m up" if low and agl is not None else ""
            self.failsafe.vo_degraded(f"lost the ground{where}, longer than a bridge: no position", low)
            return
        # stamped when the frame was taken, not when it is sent: a pipeline that fell behind (a busy
        # CPU) sends late frames, which the EKF must place in its past (ArduPilot's jitter correction
        # learns the shortest lag; VISO_DELAY_MS is only the camera's own), not take as its state now
        age = min(max(self.clock() - t, 0.0), MAX_AGE_S)
        usec = self.stamps.stamp(self.monotonic() - age)
        position, velocity = est.position_var_m2 < DEGRADED_VAR, est.velocity_var < DEGRADED_VAR
        if position:
            sigma, wall = math.sqrt(est.position_var_m2), self.clock() - age
            self._sent = CameraFix(est.north_m, est.east_m, est.vn_mps, est.ve_mps, sigma, wall)
        if self.vehicle().autopilot == PX4:  # EKF2 reads ODOMETRY, an unknown part as NaN
            if position or velocity:
                self.send(odometry(self.mav, est, usec, self._attitude, position, velocity))
            return
        if position:
            self.send(vision_position(self.mav, est, usec, self._attitude))
        if velocity:  # ArduPilot reads no covariance here: an unknown is not sent
            self.send(vision_speed(self.mav, est, usec))

    async def _read_params(self) -> None:
        v = self.vehicle()
        names = nav_param_names(v.autopilot, self.config.source_set)
        for _ in range(PARAM_ROUNDS if names else 0):
            for name in names:
                if name not in self.params:
                    ask = self.mav.param_request_read_encode(v.system_id, v.component_id, name.encode(), -1)
                    self.send(ask)
            for _ in range(int(PARAM_WAIT_S / 0.1)):
                if all(n in self.params for n in names):
                    break
                await asyncio.sleep(0.1)
            if all(n in self.params for n in names):
                break
        ready = nav_readiness(v.autopilot, self.config.source_set, self.params)
        self.failsafe.nav_params(ready.ok, ready.text)

    async def _ask_origin(self) -> None:
        while not self.nav.has_origin:
            v = self.vehicle()
            await command_long(
                self.send,
                self.mav,
                self.acks,
                v.system_id,
                v.component_id,
                mav.MAV_CMD_REQUEST_MESSAGE,
                (float(mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN),),
                ack_timeout_s=1.0,
                retries=0,
            )
            for _ in range(int(ORIGIN_RETRY_S / 0.1)):
                if self.nav.has_origin:
                    return
                await asyncio.sleep(0.1)


def trusted_until(c: StateChange) -> float:
    """Until when GPS is trusted at a declaration: the earliest its onset can be (the change point's
    lower bound: a fix after the true onset, even a second after a jump, would carry the jump), else the
    onset, else the declaration's own time."""
    for t in (c.onset_earliest_s, c.onset_time_s):
        if t is not None:
            return t
    return c.time_s
