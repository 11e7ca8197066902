"""Does the autopilot's EKF follow the camera after the switch to its source set? Pure, given the data.

ArduPilot acknowledges MAV_CMD_SET_EKF_SOURCE_SET and says nothing else; on the switch its EKF resets
its horizontal position onto the ExternalNav one (AP_NavEKF3_PosVelFusion.cpp, `posxy_source_reset`)
and from then on fuses it. What shows that it did: EKF_STATUS_REPORT with a horizontal position (its
flags EKF_POS_HORIZ_ABS or EKF_POS_HORIZ_REL, not EKF_UNINITIALIZED), and its own position
(LOCAL_POSITION_NED, metres from the same EKF origin as the camera's) on the camera's. Only then is a
mode that steers by that position (LOITER, RTL) commanded; the failsafe falls back to the plain mode
otherwise, saying why.

The camera's estimate describes its frame, taken a little before: it is moved on by its velocity to the
time of the autopilot's report before they are compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import all as mav

FOLLOW_S = 5.0  # the EKF must be on the camera within this long of the source set's ACK
FOLLOW_MIN_M = 3.0  # on the camera: within this, or 3 sigma of the camera's position if more
POSITION_FLAGS = mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_HORIZ_REL


@dataclass(frozen=True)
class EkfReport:
    """The autopilot's word on its navigation: EKF_STATUS_REPORT's flags and LOCAL_POSITION_NED's
    north and east, each with the (wall-clock) time it came."""

    flags: int
    flags_s: float
    north_m: float
    east_m: float
    position_s: float


@dataclass(frozen=True)
class CameraFix:
    """The camera's newest estimate sent: position, velocity, its horizontal sigma, its frame's time."""

    north_m: float
    east_m: float
    vn_mps: float
    ve_mps: float
    sigma_m: float
    time_s: float


@dataclass(frozen=True)
class Follow:
    ok: bool
    text: str  # what was seen: for the STATUSTEXT and the log


def judge(ekf: EkfReport | None, camera: CameraFix | None) -> Follow:
    """Whether the EKF is on the camera now (False with what is missing or off)."""
    if ekf is None:
        return Follow(False, "no EKF_STATUS_REPORT and LOCAL_POSITION_NED since the switch")
    if ekf.flags & mav.EKF_UNINITIALIZED or not ekf.flags & POSITION_FLAGS:
        return Follow(False, f"EKF reports no horizontal position (flags {ekf.flags:#x})")
    if camera is None:
        return Follow(False, "no camera position sent")
    dt = ekf.position_s - camera.time_s
    n, e = camera.north_m + camera.vn_mps * dt, camera.east_m + camera.ve_mps * dt
    off = math.hypot(ekf.north_m - n, ekf.east_m - e)
    limit = max(FOLLOW_MIN_M, 3.0 * camera.sigma_m)
    if off > limit:
        return Follow(False, f"EKF {off:.1f} m from the camera's position (over {limit:.1f} m)")
    return Follow(True, f"EKF on the camera's position ({off:.1f} m)")
