"""The camera's navigation estimate as ArduPilot's external-navigation messages.

`VISION_POSITION_ESTIMATE`: x, y, z in metres north, east, down from the EKF origin (MAV_FRAME_LOCAL_NED,
the message's only frame), roll, pitch and yaw in radians with yaw from north (the autopilot's own
ATTITUDE: the camera measures no attitude of its own), and the 6x6 pose covariance's upper triangle,
row-major (21 floats: x at 0, y at 6, z at 11, roll 15, pitch 18, yaw 20). ArduPilot does not read it
as variances: it takes one position error, cbrt(c0^2 + c6^2 + c11^2) metres, as the standard deviation
of x, y and z alike (GCS_Common.cpp, handle_common_vision_position_estimate_data; likewise the angles),
so true variances (2.25 m^2 for 1.5 m) would reach its EKF as an error several times too large (4.5 m),
and the EKF would follow the camera's position loosely. The diagonal is sent as what makes that
formula give the estimate's horizontal standard deviation. `VISION_SPEED_ESTIMATE`: north, east, down
m/s and a 3x3 row-major covariance (ArduPilot ignores it and uses VISO_VEL_M_NSE: a velocity the
camera does not have is not sent at all, `daemon/camera_nav.py`). `ODOMETRY` is not sent to ArduPilot:
it drops it without a word unless its frames are LOCAL_FRD / BODY_FRD, and then reads its velocity in the
body frame (a trial on ArduCopter SITL); these two take NED directly.

PX4 (EKF2's external vision, `EKF2_EV_CTRL`) reads `ODOMETRY`: pose and velocity in one message, here both
in MAV_FRAME_LOCAL_NED (`frame_id` for the pose, `child_frame_id` for the velocity, as its
mavlink_receiver reads them), the attitude as the quaternion body -> NED of the autopilot's own ATTITUDE,
and the covariances' diagonals as true variances (x, y, z at 0, 6, 11; roll, pitch, yaw at 15, 18, 20),
which is how EKF2 takes them; what the camera does not know is NaN (the angular rates; a position or a
velocity that is not known now), which PX4 skips. Not run against PX4 SITL.

`usec` is any monotonic clock that never jumps: ArduPilot learns its offset (and VISO_DELAY_MS the lag);
`reset_counter` changes where the position was rebased (the declaration's jump onto the camera's
track), so the EKF takes the jump as a reset rather than a glitch.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20.all import MAV_ESTIMATOR_TYPE_VIO, MAV_FRAME_LOCAL_NED

from vospoof_companion.nav.estimator import NavEstimate

ANGLE_SIGMA_RAD = 0.035  # 2 degrees: the attitude is the autopilot's own, echoed
VERTICAL_VAR_FACTOR = 4.0  # the height comes from the altitude source, not the camera: trusted less


def ardupilot_diagonal(sigma: float) -> float:
    """The value of c0, c6 and c11 (or c15, c18, c20) for which ArduPilot's cbrt(c0^2 + c6^2 + c11^2)
    is `sigma`."""
    return math.sqrt(sigma**3 / 3.0)


def pose_covariance(e: NavEstimate) -> list[float]:
    """The upper triangle of the 6x6 covariance of (x, y, z, roll, pitch, yaw), row-major, as ArduPilot
    reads it: its one position error the estimate's horizontal standard deviation."""
    cov = [0.0] * 21
    cov[0] = cov[6] = cov[11] = ardupilot_diagonal(math.sqrt(e.position_var_m2))
    cov[15] = cov[18] = cov[20] = ardupilot_diagonal(ANGLE_SIGMA_RAD)
    return cov


def velocity_covariance(e: NavEstimate) -> list[float]:
    cov = [0.0] * 9
    cov[0] = cov[4] = e.velocity_var
    cov[8] = e.velocity_var * VERTICAL_VAR_FACTOR
    return cov


def vision_position(mav: Any, e: NavEstimate, usec: int, attitude_rad: tuple[float, float, float]) -> Any:
    roll, pitch, yaw = attitude_rad
    return mav.vision_position_estimate_encode(
        usec, e.north_m, e.east_m, e.down_m, roll, pitch, yaw, pose_covariance(e), e.resets % 256
    )


def vision_speed(mav: Any, e: NavEstimate, usec: int) -> Any:
    return mav.vision_speed_estimate_encode(
        usec, e.vn_mps, e.ve_mps, e.vd_mps, velocity_covariance(e), e.resets % 256
    )


def quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    """w, x, y, z of the aerospace ZYX rotation body -> NED (ATTITUDE's angles, radians)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def odometry(
    mav: Any,
    e: NavEstimate,
    usec: int,
    attitude_rad: tuple[float, float, float],
    position: bool = True,
    velocity: bool = True,
) -> Any:
    """PX4's one message: `position` / `velocity` False send that part as NaN (not known now)."""
    nan = math.nan
    pose = [0.0] * 21
    pose[0] = pose[6] = e.position_var_m2
    pose[11] = e.position_var_m2 * VERTICAL_VAR_FACTOR
    pose[15] = pose[18] = pose[20] = ANGLE_SIGMA_RAD**2
    twist = [0.0] * 21
    twist[0] = twist[6] = e.velocity_var
    twist[11] = e.velocity_var * VERTICAL_VAR_FACTOR
    twist[15] = twist[18] = twist[20] = nan  # no angular rates
    x, y, z = (e.north_m, e.east_m, e.down_m) if position else (nan, nan, nan)
    vx, vy, vz = (e.vn_mps, e.ve_mps, e.vd_mps) if velocity else (nan, nan, nan)
    return mav.odometry_encode(
        usec,
        MAV_FRAME_LOCAL_NED,
        MAV_FRAME_LOCAL_NED,
        x,
        y,
        z,
        quaternion(*attitude_rad),
        vx,
        vy,
        vz,
        nan,
        nan,
        nan,
        pose if position else [nan, *pose[1:]],
        twist if velocity else [nan, *twist[1:]],
        e.resets % 256,
        MAV_ESTIMATOR_TYPE_VIO,
    )


class MonotonicStamps:
    """Microsecond stamps that never go backwards, from a monotonic clock (a test passes its own)."""

    def __init__(self) -> None:
        self._last = -1

    def stamp(self, monotonic_s: float) -> int:
        usec = max(int(monotonic_s * 1e6), self._last + 1)
        self._last = usec
        return usec
