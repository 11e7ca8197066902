"""The one MAVLink vocabulary: what a message means, for the live daemon and for replay alike.

Both drivers ask these functions, so a HEARTBEAT is "our autopilot" by the same rule live and in a tlog,
GPS_RAW_INT's `time_usec` is read one way, and every MAVLink number is a pymavlink `MAV_*` name here
(the rest of the package imports the names from this module, or uses pymavlink's own).
Pure functions of the message; the time base is given.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import all as mavlink  # DIALECT: ardupilotmega and development

from vospoof_companion.pipeline.telemetry import (
    AltitudeSample,
    ArmedSample,
    AttitudeSample,
    GpsSample,
    IntegritySample,
    RangeSample,
    TelemetrySample,
)

# MAVLink names the rest of the package uses (pymavlink's constants, re-exported under their own names)
MAV_TYPE_ONBOARD_CONTROLLER = mavlink.MAV_TYPE_ONBOARD_CONTROLLER
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
MAV_STATE_STANDBY = mavlink.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = mavlink.MAV_STATE_ACTIVE
MAV_STATE_CRITICAL = mavlink.MAV_STATE_CRITICAL
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_SEVERITY_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
MAV_SEVERITY_ERROR = mavlink.MAV_SEVERITY_ERROR
MAV_SEVERITY_WARNING = mavlink.MAV_SEVERITY_WARNING
MAV_SEVERITY_INFO = mavlink.MAV_SEVERITY_INFO
MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS
GPS_SPOOFING_STATE_MITIGATED = mavlink.GPS_SPOOFING_STATE_MITIGATED
GPS_SPOOFING_STATE_DETECTED = mavlink.GPS_SPOOFING_STATE_DETECTED

# MAV_TYPEs that are never the vehicle's autopilot, even when they send a HEARTBEAT with an autopilot
# field: ground stations, companions, gimbals, cameras, ADS-B receivers, antenna trackers, servos.
NOT_AUTOPILOT_TYPES = frozenset(
    {
        mavlink.MAV_TYPE_GCS,
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_TYPE_GIMBAL,
        mavlink.MAV_TYPE_ADSB,
        mavlink.MAV_TYPE_CAMERA,
        mavlink.MAV_TYPE_ANTENNA_TRACKER,
        mavlink.MAV_TYPE_SERVO,
        mavlink.MAV_TYPE_ODID,
        mavlink.MAV_TYPE_BATTERY,
    }
)

# boot-relative GPS_RAW_INT.time_usec values are below this; above it is a Unix time (2001-09-09 on)
UNIX_VALID_US = 1_000_000_000 * 1_000_000


def enum_name(enum: str, value: int) -> str:
    """A MAVLink enum value's name without its prefix (`enum_name("GPS_SPOOFING_STATE", 3)` is
    "DETECTED"), from pymavlink's tables; `ENUM_value` when the dialect does not know it."""
    entry = mavlink.enums[enum].get(value)
    return entry.name.removeprefix(f"{enum}_") if entry is not None else f"{enum}_{value}"


def spoofing_state_name(state: int) -> str:
    """GPS_SPOOFING_STATE (GNSS_INTEGRITY.spoofing_state) by name: UNKNOWN, NOT_SPOOFED, MITIGATED, ..."""
    return enum_name("GPS_SPOOFING_STATE", state)


def message_id(name: str) -> int:
    """The message id of a message type by name (e.g. "GPS_RAW_INT" -> 24), for SET_MESSAGE_INTERVAL."""
    value = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
    if not isinstance(value, int):
        raise KeyError(f"{name}: not a MAVLink message of pymavlink's all dialect")
    return value


@dataclass(frozen=True)
class Heartbeat:
    """What an autopilot HEARTBEAT says of its vehicle."""

    system_id: int
    component_id: int
    mav_type: int
    autopilot: int
    armed: bool
    custom_mode: int


MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1


def autopilot_heartbeat(msg: Any) -> Heartbeat | None:
    """The HEARTBEAT of a vehicle's autopilot: component 1 (MAV_COMP_ID_AUTOPILOT1), an autopilot type.
    None for a ground station, a companion, a gimbal, and another component of the vehicle claiming to
    be its autopilot. Live and replay take the vehicle by this one rule."""
    if msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type in NOT_AUTOPILOT_TYPES:
        return None
    if msg.get_srcComponent() != MAV_COMP_ID_AUTOPILOT1:
        return None
    return Heartbeat(
        msg.get_srcSystem(),
        msg.get_srcComponent(),
        int(msg.type),
        int(msg.autopilot),
        bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
        int(msg.custom_mode),
    )


def boot_time_s(msg: Any) -> float | None:
    """The autopilot's own time stamp of a message, in seconds since boot (None when it has none).

    GPS_RAW_INT's `time_usec` counts since boot on ArduPilot and PX4; a Unix value (some receivers'
    firmware) is the receiver's clock, which a spoofer sets, so it is not a time stamp we use: such fixes
    are stamped by their arrival instead."""
    t = getattr(msg, "time_boot_ms", None)
    if t is not None:
        return float(t) / 1e3
    if msg.get_type() == "GPS_RAW_INT" and 0 < msg.time_usec < UNIX_VALID_US:
        return float(msg.time_usec) / 1e6
    return None


def stream_stamp_s(msg: Any) -> float | None:
    """A message's own time stamp in seconds on whatever clock it runs: the autopilot's boot time, or a
    receiver's Unix time in GPS_RAW_INT.time_usec (None: no stamp). Not a time base (`boot_time_s` is):
    what the stream guard holds to moving forward within its stream, so that an old fix sent again is
    refused whichever clock stamped it."""
    t = getattr(msg, "time_boot_ms", None)
    if t is not None:
        return float(t) / 1e3
    if msg.get_type() == "GPS_RAW_INT" and msg.time_usec > 0:
        return float(msg.time_usec) / 1e6
    return None


def system_time_unix_s(msg: Any) -> float | None:
    """SYSTEM_TIME's Unix time, when the autopilot has one."""
    return msg.time_unix_usec / 1e6 if msg.time_unix_usec > 0 else None


def gps_sample(msg: Any, time_s: float) -> GpsSample:
    """GPS_RAW_INT (the receiver's own fix, not the EKF's estimate that follows a spoofer). A position
    off the globe (0/0, or beyond +-90/+-180 degrees, as INT32_MAX) is no fix, not a jump."""
    lat, lon = msg.lat / 1e7, msg.lon / 1e7
    if (msg.lat == 0 and msg.lon == 0) or not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        return GpsSample(time_s, math.nan, math.nan, math.nan, 0)
    eph = None if msg.eph in (0, 65535) else msg.eph / 100.0
    return GpsSample(time_s, lat, lon, msg.alt / 1e3, int(msg.fix_type), eph)


def attitude_sample(msg: Any, time_s: float) -> AttitudeSample | None:
    """ATTITUDE, or None when it is not an attitude (not finite, |roll| or |yaw| beyond pi, |pitch|
    beyond pi/2): refused, never interpolated into a keyframe."""
    roll, pitch, yaw = float(msg.roll), float(msg.pitch), float(msg.yaw)
    if not all(math.isfinite(v) for v in (roll, pitch, yaw)):
        return None
    if abs(roll) > math.pi + 1e-6 or abs(pitch) > math.pi / 2 + 1e-6 or abs(yaw) > math.pi + 1e-6:
        return None
    return AttitudeSample(time_s, math.degrees(roll), math.degrees(pitch), math.degrees(yaw) % 360.0)


def rangefinder_sample(msg: Any, time_s: float) -> RangeSample | None:
    """DISTANCE_SENSOR of a downward rangefinder (orientation PITCH_270) in range: the slant range along
    the airframe's down axis (the pipeline levels it with the attitude). None otherwise."""
    if msg.orientation != mavlink.MAV_SENSOR_ROTATION_PITCH_270:
        return None
    if not msg.min_distance <= msg.current_distance <= msg.max_distance or msg.max_distance <= 0:
        return None  # out of range: ArduPilot reports max + 1
    return RangeSample(time_s, msg.current_distance / 100.0)


def altitude_sample(msg: Any, time_s: float) -> AltitudeSample:
    """GLOBAL_POSITION_INT.relative_alt: height above home, barometric on ArduPilot by default."""
    return AltitudeSample(time_s, msg.relative_alt / 1e3)


def armed_sample(msg: Any, time_s: float) -> ArmedSample | None:
    """An autopilot HEARTBEAT's armed flag (no time of its own), stamped at `time_s` (its arrival); None
    for a HEARTBEAT that is not an autopilot's."""
    hb = autopilot_heartbeat(msg)
    return None if hb is None else ArmedSample(time_s, hb.armed)


def integrity_sample(msg: Any, time_s: float) -> IntegritySample:
    """GNSS_INTEGRITY (development dialect; no time of its own): the receiver's own spoofing and jamming
    states, stamped at `time_s` (its arrival)."""
    return IntegritySample(time_s, int(msg.id), int(msg.spoofing_state), int(msg.jamming_state))


# the messages the pipeline reads, each with what makes its sample (None: not one, e.g. out of range);
# the daemon and replay both read telemetry through this one table
SAMPLERS: dict[str, Callable[[Any, float], TelemetrySample | None]] = {
    "GPS_RAW_INT": gps_sample,
    "ATTITUDE": attitude_sample,
    "GLOBAL_POSITION_INT": altitude_sample,
    "GNSS_INTEGRITY": integrity_sample,  # no time of its own: stamped at arrival
    "DISTANCE_SENSOR": rangefinder_sample,
    "HEARTBEAT": armed_sample,  # no time of its own: stamped at arrival
}
