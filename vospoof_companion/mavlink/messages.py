"""pymavlink messages -> the pipeline's telemetry samples. Pure functions; the time base is given."""

from __future__ import annotations

import math
from typing import Any

from vospoof_companion.mavlink.timebase import UNIX_VALID_US
from vospoof_companion.pipeline.telemetry import AltitudeSample, AttitudeSample, GpsSample, IntegritySample


def boot_time_s(msg: Any) -> float | None:
    """The autopilot's own time stamp of a message, in seconds since boot (None when it has none)."""
    t = getattr(msg, "time_boot_ms", None)
    if t is not None:
        return float(t) / 1e3
    if msg.get_type() == "GPS_RAW_INT" and 0 < msg.time_usec < UNIX_VALID_US:
        return float(msg.time_usec) / 1e6
    return None


def gps_sample(msg: Any, time_s: float) -> GpsSample | None:
    """GPS_RAW_INT (the receiver's own fix, not the EKF's estimate that follows a spoofer)."""
    if msg.lat == 0 and msg.lon == 0:
        return GpsSample(time_s, math.nan, math.nan, math.nan, 0)
    eph = None if msg.eph in (0, 65535) else msg.eph / 100.0
    return GpsSample(time_s, msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3, int(msg.fix_type), eph)


def gps_time_s(msg: Any, boot_to_unix: float) -> float | None:
    """GPS_RAW_INT.time_usec on the Unix base: since boot on ArduPilot, Unix on some others."""
    if msg.time_usec >= UNIX_VALID_US:
        return float(msg.time_usec) / 1e6
    if msg.time_usec > 0:
        return float(msg.time_usec) / 1e6 + boot_to_unix
    return None


def attitude_sample(msg: Any, time_s: float) -> AttitudeSample:
    return AttitudeSample(
        time_s, math.degrees(msg.roll), math.degrees(msg.pitch), math.degrees(msg.yaw) % 360.0
    )


def altitude_sample(msg: Any, time_s: float) -> AltitudeSample:
    """GLOBAL_POSITION_INT.relative_alt: height above home, barometric on ArduPilot by default."""
    return AltitudeSample(time_s, msg.relative_alt / 1e3)


def integrity_sample(msg: Any, time_s: float) -> IntegritySample:
    """GNSS_INTEGRITY (development dialect): the receiver's own spoofing and jamming states."""
    return IntegritySample(time_s, int(msg.id), int(msg.spoofing_state), int(msg.jamming_state))
