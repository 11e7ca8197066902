"""The synthetic camera as a `FrameSource`: frames along a true motion at a frame rate, with the
true attitude at each frame (what ATTITUDE would report) and the true camera displacement between any
two frames (what a perfect VO would measure)."""

from __future__ import annotations

import cmath
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from vospoof_companion.camera.frames import Frame
from vospoof_companion.sim.motion import Motion
from vospoof_companion.sim.render import CameraPose, SyntheticCamera


@dataclass
class SyntheticSource:
    camera: SyntheticCamera
    motion: Motion
    fps: float = 10.0
    t0_s: float | None = None  # Unix time of the first frame (default: the motion's start)
    duration_s: float | None = None

    def times(self) -> np.ndarray:
        start = self.motion.time_s[0] if self.t0_s is None else self.t0_s
        end = self.motion.time_s[-1] if self.duration_s is None else start + self.duration_s
        n = int(math.floor((end - start) * self.fps + 1e-9)) + 1
        return start + np.arange(n) / self.fps

    def pose(self, t: float) -> CameraPose:
        s = self.motion.at(t)
        return CameraPose(
            float(s["east"]),
            float(s["north"]),
            float(s["agl"]),
            float(s["yaw_deg"]),
            float(s["roll_deg"]),
            float(s["pitch_deg"]),
        )

    def attitude(self, t: float) -> tuple[float, float]:
        p = self.pose(t)
        return p.roll_deg, p.pitch_deg

    def frames(self) -> Iterator[Frame]:
        for i, t in enumerate(self.times()):
            yield Frame(i, float(t), self.camera.render(self.pose(float(t)), float(t), i))

    def close(self) -> None:
        pass


def true_step(motion: Motion, t_a: float, t_b: float) -> complex:
    """The camera's displacement from t_a to t_b in the nadir camera frame at t_a (x right, y nose),
    in units of the height at t_a: exactly what `VoStep.translation` should be."""
    a, b = motion.at(t_a), motion.at(t_b)
    d = complex(float(b["east"] - a["east"]), float(b["north"] - a["north"]))
    return d * cmath.exp(1j * math.radians(float(a["yaw_deg"]))) / float(a["agl"])
