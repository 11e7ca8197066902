"""The detection core: keyframes in, window results and spoofing state changes out.

Pure and deterministic: no clock, no I/O, no global state. Time arrives inside each keyframe.
"""

from vospoof_companion.detection.detector import Detector, detect_flight
from vospoof_companion.detection.types import (
    DetectorOutput,
    GpsFix,
    Keyframe,
    StateChange,
    StepQuality,
    VoStep,
    WindowResult,
)

__all__ = [
    "Detector",
    "DetectorOutput",
    "GpsFix",
    "Keyframe",
    "StateChange",
    "StepQuality",
    "VoStep",
    "WindowResult",
    "detect_flight",
]
