"""`failsafe.action: camera_nav` on the link: the camera's navigation estimate sent, its parameters read.

The estimate is `nav.estimator.CameraNav`'s (pure); this only wires it: the pipeline's outputs and the
autopilot's GPS_GLOBAL_ORIGIN and ATTITUDE in, VISION_POSITION_ESTIMATE and VISION_SPEED_ESTIMATE out at
each frame (`nav/messages.py`), stamped by a monotonic clock. At connection it asks for the EKF origin
(MAV_CMD_REQUEST_MESSAGE, again every `ORIGIN_RETRY_S` until it comes: ArduPilot sends it once, when
the origin is set) and reads the parameters that make the failsafe work (PARAM_REQUEST_READ), which
`nav.autopilot_params` judges and the failsafe says once. A declaration rebases the estimate on the
last trusted fix before the failsafe switches the source set; VO degrading hands the failsafe back to
the plain mode.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import all as mav

from vospoof_companion.config.sections import FailsafeConfig
from vospoof_companion.daemon.failsafe import Vehicle
from vospoof_companion.daemon.failsafe_action import FailsafeAction
from vospoof_companion.detection.types import StateChange
from vospoof_companion.mavlink.commands import AckWaiter, command_long
from vospoof_companion.nav.autopilot_params import nav_param_names, nav_readiness
from vospoof_companion.nav.estimator import CameraNav, Origin
from vospoof_companion.nav.messages import MonotonicStamps, vision_position, vision_speed
from vospoof_companion.pipeline.events import ReferencesLearned, SpoofingCleared, SpoofingDeclared, VoDegraded
from vospoof_companion.pipeline.pipeline import PipelineOutput

log = logging.getLogger(__name__)

PARAM_WAIT_S = 3.0  # each round of PARAM_REQUEST_READ waits this long for its PARAM_VALUEs
PARAM_ROUNDS = 3
ORIGIN_RETRY_S = 5.0
MESSAGES = frozenset({"PARAM_VALUE", "GPS_GLOBAL_ORIGIN", "ATTITUDE"})


class CameraNavLink:
    def __init__(
        self,
        config: FailsafeConfig,
        send: Callable[[Any], None],
        acks: AckWaiter,
        failsafe: FailsafeAction,
        vehicle: Callable[[], Vehicle],
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config, self.send, self.acks, self.failsafe, self.vehicle = config, send, acks, failsafe, vehicle
        self.monotonic = monotonic
        self.nav = CameraNav()
        self.stamps = MonotonicStamps()
        self.mav: Any = None  # set when the link is open
        self.params: dict[str, float] = {}
        self._attitude: tuple[float, float, float] | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    def connected(self) -> None:
        """The autopilot's first HEARTBEAT: ask for the EKF origin and read the parameters."""
        for job in (self._read_params(), self._ask_origin()):
            task = asyncio.get_running_loop().create_task(job)
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    def message(self, msg: Any) -> None:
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
        usec = self.stamps.stamp(self.monotonic())
        self.send(vision_position(self.mav, est, usec, self._attitude))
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
