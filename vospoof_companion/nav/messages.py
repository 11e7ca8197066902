"""The camera's navigation estimate as ArduPilot's external-navigation messages.

`VISION_POSITION_ESTIMATE`: x, y, z in metres north, east, down from the EKF origin (MAV_FRAME_LOCAL_NED,
the message's only frame), roll, pitch and yaw in radians with yaw from north (the autopilot's own
ATTITUDE: the camera measures no attitude of its own), and the 6x6 pose covariance's upper triangle,
row-major (21 floats: x at 0, y at 6, z at 11, roll 15, pitch 18, yaw 20), from which ArduPilot takes
its position and angle errors. `VISION_SPEED_ESTIMATE`: north, east, down m/s and a 3x3 row-major
covariance. `ODOMETRY` is not sent: ArduPilot drops it without a word unless its frames are LOCAL_FRD /
BODY_FRD, and then reads its velocity in the body frame (a trial on ArduCopter SITL); these two take
NED directly.

`usec` is any monotonic clock that never jumps: ArduPilot learns its offset (and VISO_DELAY_MS the lag);
`reset_counter` changes where the position was rebased (the declaration's jump onto the camera's
track), so the EKF takes the jump as a reset rather than a glitch.
"""

from __future__ import annotations

from typing import Any

from vospoof_companion.nav.estimator import NavEstimate

ANGLE_VAR_RAD2 = 0.0012  # (2 degrees)^2: the attitude is the autopilot's own, echoed
VERTICAL_VAR_FACTOR = 4.0  # the height comes from the altitude source, not the camera: trusted less


def pose_covariance(e: NavEstimate) -> list[float]:
    """The upper triangle of the 6x6 covariance of (x, y, z, roll, pitch, yaw), row-major."""
    cov = [0.0] * 21
    cov[0] = cov[6] = e.position_var_m2
    cov[11] = e.position_var_m2 * VERTICAL_VAR_FACTOR
    cov[15] = cov[18] = cov[20] = ANGLE_VAR_RAD2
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


class MonotonicStamps:
    """Microsecond stamps that never go backwards, from a monotonic clock (a test passes its own)."""

    def __init__(self) -> None:
        self._last = -1

    def stamp(self, monotonic_s: float) -> int:
        usec = max(int(monotonic_s * 1e6), self._last + 1)
        self._last = usec
        return usec
