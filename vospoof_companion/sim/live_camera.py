"""The synthetic camera as a live source: frames rendered along SIMSTATE, for benches against a SITL
whose GPS is glitched while its "camera" sees where the vehicle really is."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vospoof_companion.camera.live import Grab, ThreadedCamera
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.ground import make_ground
from vospoof_companion.sim.render import CameraPose, SyntheticCamera

log = logging.getLogger(__name__)

NO_TRUTH_WARN_S = 10.0  # no SIMSTATE for this long after the camera opened: said once
EXTRAPOLATE_S = 1.0  # the truth is moved on by its velocity to the frame's time, at most this far


@dataclass(frozen=True)
class Truth:
    """Where the vehicle was (SIMSTATE) when it was received (the link's wall clock)."""

    rx_s: float
    lat: float
    lon: float
    agl: float
    yaw: float
    roll: float
    pitch: float


def truth_at(last: Truth, before: Truth | None, t: float) -> tuple[float, float]:
    """The latitude and longitude at time `t`: the newest truth moved on by the velocity between the
    last two (up to `EXTRAPOLATE_S`). A frame is the world at its exposure; a busy companion's loop
    hands SIMSTATE to the camera late, and a frame of where the vehicle was half a second ago, stamped
    now, would be a camera lagging the truth (the navigation estimate with it)."""
    if before is None or not last.rx_s > before.rx_s:
        return last.lat, last.lon
    ahead = min(max(t - last.rx_s, 0.0), EXTRAPOLATE_S) / (last.rx_s - before.rx_s)
    return last.lat + (last.lat - before.lat) * ahead, last.lon + (last.lon - before.lon) * ahead


class SyntheticLiveCamera(ThreadedCamera):
    """Renders the synthetic camera at `fps` along a truth feed set by `update_truth(...)` (SIMSTATE from
    a SITL), so the daemon can be benched against a SITL whose GPS is glitched while its "camera" sees
    where the vehicle really is."""

    name = "synthetic"
    wanted_messages: Mapping[str, float] = {"SIMSTATE": 10.0, "GLOBAL_POSITION_INT": 10.0}

    def __init__(self, intrinsics: Any, fps: float, stabilized: bool, **kw: Any) -> None:
        super().__init__(**kw)
        self.intrinsics, self.fps, self.stabilized = intrinsics, fps, stabilized
        self._truth: Truth | None = None
        self._before: Truth | None = None
        self._camera: Any = None
        self._plane: Any = None
        self._next = 0.0
        self._agl = 0.0

    def update_truth(
        self,
        lat: float,
        lon: float,
        agl: float,
        yaw: float,
        roll: float,
        pitch: float,
        rx_s: float | None = None,
    ) -> None:
        """Where the vehicle is, received at `rx_s` (the wall clock; now if not given)."""
        rx = self.clock() if rx_s is None else rx_s
        self._before, self._truth = self._truth, Truth(rx, lat, lon, agl, yaw, roll, pitch)

    def on_message(self, msg: Any, rx_s: float | None = None) -> None:
        """SIMSTATE is where the vehicle really is; its height above home comes from the autopilot's
        GLOBAL_POSITION_INT (barometric, not spoofed)."""
        if msg.get_type() == "GLOBAL_POSITION_INT":
            self._agl = msg.relative_alt / 1e3
        elif msg.get_type() == "SIMSTATE":
            self.update_truth(
                msg.lat / 1e7,
                msg.lng / 1e7,
                self._agl,
                math.degrees(msg.yaw),
                math.degrees(msg.roll),
                math.degrees(msg.pitch),
                rx_s,
            )

    def open(self) -> None:
        """Build the ground (seconds of work) before the first frame: a gap after a frame would be a stall."""
        if self._camera is None:
            self._camera = SyntheticCamera(
                make_ground((-600, 600), (-600, 600), seed=1),
                self.intrinsics,
                stabilized=self.stabilized,
                noise_sigma=2.0,
            )
        self._next = self.clock()

    @property
    def finished(self) -> bool:
        return self._stop.is_set()  # stopped while waiting for the first true position

    def grab(self) -> Any:
        """The next frame at `fps`; none at all until the first true position (no black frames, which VO
        would call dark, and no stall: a camera that has not started has not stalled)."""
        ticks = 0
        while self._truth is None:
            if self._stop.wait(0.1):
                return None
            ticks += 1
            if ticks == round(NO_TRUTH_WARN_S / 0.1):
                log.warning(
                    "synthetic camera: no SIMSTATE after %.0f s (it renders where a SITL's vehicle really "
                    "is: is this a SITL?)",
                    NO_TRUTH_WARN_S,
                )
            self._next = self.clock()
        self._next += 1.0 / self.fps
        self._stop.wait(max(0.0, self._next - self.clock()))
        truth, now = self._truth, self.clock()  # rendered where the vehicle is now, however late the tick
        lat, lon = truth_at(truth, self._before, now)
        if self._plane is None:
            self._plane = LocalTangentPlane(lat, lon)
        e, n = self._plane.to_en(lat, lon)
        pose = CameraPose(float(e), float(n), max(truth.agl, 2.0), truth.yaw, truth.roll, truth.pitch)
        image = self._camera.render(pose, now, self.frames)
        return Grab(image, None, now)
