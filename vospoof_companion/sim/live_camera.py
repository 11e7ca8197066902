"""The synthetic camera as a live source: frames rendered along SIMSTATE, for benches against a SITL
whose GPS is glitched while its "camera" sees where the vehicle really is."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from vospoof_companion.camera.live import ThreadedCamera
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.ground import make_ground
from vospoof_companion.sim.render import CameraPose, SyntheticCamera


class SyntheticLiveCamera(ThreadedCamera):
    """Renders the synthetic camera at `fps` along a truth feed set by `update_truth(...)` (SIMSTATE from
    a SITL), so the daemon can be benched against a SITL whose GPS is glitched while its "camera" sees
    where the vehicle really is."""

    name = "synthetic"
    wanted_messages: Mapping[str, float] = {"SIMSTATE": 10.0, "GLOBAL_POSITION_INT": 10.0}

    def __init__(self, intrinsics: Any, fps: float, stabilized: bool, **kw: Any) -> None:
        super().__init__(**kw)
        self.intrinsics, self.fps, self.stabilized = intrinsics, fps, stabilized
        self._truth: tuple[float, float, float, float, float, float] | None = None
        self._camera: Any = None
        self._plane: Any = None
        self._next = 0.0
        self._agl = 0.0

    def update_truth(self, lat: float, lon: float, agl: float, yaw: float, roll: float, pitch: float) -> None:
        self._truth = (lat, lon, agl, yaw, roll, pitch)

    def on_message(self, msg: Any) -> None:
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
            )

    def open(self) -> None:
        self._next = self.clock()

    def grab(self) -> Any:
        self._next += 1.0 / self.fps
        self._stop.wait(max(0.0, self._next - self.clock()))
        truth = self._truth
        if truth is None:
            return np.zeros((self.intrinsics.height, self.intrinsics.width, 3), np.uint8)  # VO: "dark"
        lat, lon, agl, yaw, roll, pitch = truth
        if self._plane is None:
            self._plane = LocalTangentPlane(lat, lon)
            self._camera = SyntheticCamera(
                make_ground((-600, 600), (-600, 600), seed=1),
                self.intrinsics,
                stabilized=self.stabilized,
                noise_sigma=2.0,
            )
        e, n = self._plane.to_en(lat, lon)
        return self._camera.render(
            CameraPose(float(e), float(n), max(agl, 2.0), yaw, roll, pitch), self.clock(), self.frames
        )
