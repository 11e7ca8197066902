"""The sense of the camera's rotation against the compass: a mirrored image (a flip setting, a mirror in
the optical path) turns the wrong way, and a camera whose gimbal holds the heading does not turn at all.

One judgement for `check` (a turn by hand before take-off) and the pipeline (replay and live, over the
flight's turns), so both say the same: the image's rotation (counter-clockwise positive, as VO gives
it) over the compass's yaw change (clockwise positive) once the compass has turned `MIN_TURN_DEG`.
Pure: sums in, a verdict out.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

MIN_TURN_DEG = 20.0  # the compass turned at least this much: less, and the sense is not judged
MIRRORED_REASON = "camera_mirrored"  # a step the pipeline did not judge because the image is mirrored


class Sense(Enum):
    FOLLOWS = "follows"  # the image turns against the nose, as a camera fixed to the airframe's yaw does
    MIRRORED = "mirrored"  # the image turns with the nose: it is mirrored
    HELD = "held"  # the image hardly turns: it does not look straight down, or a gimbal holds the heading


def rotation_sense(image_deg: float, compass_deg: float) -> Sense | None:
    """The verdict for an image that rotated `image_deg` (CCW) while the compass turned `compass_deg`
    (CW); None while the compass has turned less than MIN_TURN_DEG."""
    if abs(compass_deg) < MIN_TURN_DEG:
        return None
    ratio = image_deg / -compass_deg  # the image turns against the nose
    if ratio < -0.5:
        return Sense.MIRRORED
    if abs(ratio) < 0.5:
        return Sense.HELD
    return Sense.FOLLOWS


@dataclass
class RotationSum:
    """The image's and the compass's rotation summed over keyframe steps, until the sense is known."""

    image_deg: float = 0.0
    compass_deg: float = 0.0
    sense: Sense | None = None

    def add(self, image_deg: float, compass_deg: float) -> Sense | None:
        """One step; returns the sense when it first becomes known (None before, and after)."""
        if self.sense is not None:
            return None
        self.image_deg += image_deg
        self.compass_deg += compass_deg
        self.sense = rotation_sense(self.image_deg, self.compass_deg)
        return self.sense
