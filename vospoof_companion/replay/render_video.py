"""A camera video for a recorded tlog: the synthetic camera rendered along the log's true track
(SIMSTATE in ArduPilot SITL logs), written as a video file with its frame times.

Frames can be stamped on the telemetry's time base (what `replay --synthetic-camera` feeds the pipeline
directly) or on the tlog's own record clock, the clock of the machine that recorded it: that is what a
companion on that flight would have recorded, its frames on its own clock, seconds off the autopilot's
SYSTEM_TIME. Replay must then align them (`replay/clock_align.py`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vospoof_companion.camera.files import VideoWriter
from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.config.build import CameraSettings, settings
from vospoof_companion.config.loader import Config
from vospoof_companion.replay.log_data import load_log
from vospoof_companion.replay.truth import truth_motion
from vospoof_companion.sim.motion import Motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.simulate import ground_for_motion
from vospoof_companion.sim.synthetic_source import SyntheticSource

MIN_AGL_M = 5.0  # the synthetic camera renders only while the vehicle is this high: below, it is landed
CLOCKS = ("record", "telemetry")


@dataclass(frozen=True)
class RenderedVideo:
    video: Path
    config: Path  # replay.yaml: the camera's intrinsics, for `replay --config`
    frames: int
    clock: str
    truth: str  # what the camera followed: simstate, truth.csv or gps


def render_camera(
    tlog: str | Path,
    cfg: Config,
    out_dir: str | Path,
    clock: str = "record",
    truth_csv: str | Path | None = None,
) -> RenderedVideo:
    if clock not in CLOCKS:
        raise ValueError(f"clock: got {clock!r}, expected one of {', '.join(CLOCKS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = settings(cfg, link=False)
    data = load_log(tlog)
    motion, truth = truth_motion(data, truth_csv)
    src = synthetic_camera_source(motion, s.camera, s.intrinsics)
    writer = VideoWriter(out / "camera.avi", s.intrinsics.width, s.intrinsics.height, s.camera.fps)
    # a companion's clock runs smoothly at a fixed offset from the autopilot's, not in the bursts of
    # the tlog's reception stamps
    offset = 0.0 if clock == "telemetry" else data.timebase.record_offset_s()
    for f in src.frames():
        writer.write(f.image, f.time_s + offset)
    writer.close()
    config = out / "replay.yaml"
    config.write_text(
        f"# The camera rendered along {truth} of {Path(tlog).name}, frames on the {clock} clock\n"
        + yaml.safe_dump({"camera": _camera_section(s.intrinsics, s.camera)}, sort_keys=False)
    )
    return RenderedVideo(out / "camera.avi", config, len(writer.times), clock, truth)


def _camera_section(intr: Intrinsics, camera: CameraSettings) -> dict[str, Any]:
    return {
        "width": intr.width,
        "height": intr.height,
        "fps": camera.fps,
        "fx": round(intr.fx, 4),
        "fy": round(intr.fy, 4),
        "cx": intr.cx,
        "cy": intr.cy,
        "stabilized": camera.stabilized,
    }


def synthetic_camera_source(motion: Motion, camera: CameraSettings, intr: Intrinsics) -> SyntheticSource:
    """The synthetic camera along `motion` (the true track), at the configured rate, while airborne."""
    airborne = motion.agl >= MIN_AGL_M
    cam = SyntheticCamera(
        ground_for_motion(motion, seed=1),
        intr,
        stabilized=camera.stabilized,
        noise_sigma=2.0,
        seed=1,
    )
    return AirborneSource(cam, motion, fps=camera.fps, airborne=airborne)


class AirborneSource(SyntheticSource):
    """The synthetic camera only while airborne (a camera on the ground sees nothing worth tracking)."""

    def __init__(self, camera: SyntheticCamera, motion: Motion, fps: float, airborne: Any) -> None:
        super().__init__(camera, motion, fps)
        self._airborne_t = motion.time_s[airborne]

    def frames(self) -> Iterator[Frame]:
        t = self._airborne_t
        if len(t) == 0:
            return
        gaps = np.diff(self.motion.time_s).max() if len(self.motion.time_s) > 1 else 0.0
        i = 0
        for time_s in self.times():
            j = np.searchsorted(t, time_s)
            near = min(abs(t[min(j, len(t) - 1)] - time_s), abs(t[max(j - 1, 0)] - time_s))
            if near <= max(0.5, 2 * gaps):
                yield Frame(i, float(time_s), self.camera.render(self.pose(float(time_s)), float(time_s), i))
                i += 1
