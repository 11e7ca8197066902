"""ArduPilot's EKF3 as a companion sees it, for the simulated autopilot: EKF_STATUS_REPORT and
LOCAL_POSITION_NED beside each GLOBAL_POSITION_INT replayed.

It fuses nothing, but it moves where ArduPilot's does: on the GPS (the replayed fix, in metres from the
EKF origin) until MAV_CMD_SET_EKF_SOURCE_SET selects a set whose EK3_SRCn_POSXY is ExternalNav (6); then
onto the newest VISION_POSITION_ESTIMATE after the switch (ArduPilot resets its position onto the
external one at the switch, `posxy_source_reset`, and fuses it from then on). With `follows` False it
never does (an EKF that rejects the camera), so a test can see the companion notice. The flags are the
ones SITL reports in flight with a position (831: attitude, velocities, horizontal position relative and
absolute, vertical position, and their predictions).
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import all as mav

from vospoof_companion.geometry.geodesy import LocalTangentPlane

EXTERNAL_NAV = 6  # EK3_SRCn_POSXY
FLYING_FLAGS = (
    mav.EKF_ATTITUDE
    | mav.EKF_VELOCITY_HORIZ
    | mav.EKF_VELOCITY_VERT
    | mav.EKF_POS_HORIZ_REL
    | mav.EKF_POS_HORIZ_ABS
    | mav.EKF_POS_VERT_ABS
    | mav.EKF_PRED_POS_HORIZ_REL
    | mav.EKF_PRED_POS_HORIZ_ABS
)


class SimEkf:
    def __init__(self, origin: tuple[int, int, int] | None, params: dict[str, float], follows: bool = True):
        lat, lon, alt = origin or (0, 0, 0)
        self.plane = None if origin is None else LocalTangentPlane(lat / 1e7, lon / 1e7, alt / 1e3)
        self.params, self.follows = params, follows
        self.source_set = 1
        self._vision: tuple[float, float] | None = None  # the newest camera position since the switch

    def switched(self, source_set: int) -> None:
        self.source_set, self._vision = source_set, None

    def vision(self, m: Any) -> None:
        if m.get_type() == "VISION_POSITION_ESTIMATE":
            self._vision = (float(m.x), float(m.y))

    def reports(self, gpi: Any) -> list[Any]:
        """EKF_STATUS_REPORT and LOCAL_POSITION_NED at a GLOBAL_POSITION_INT's time (none without an
        origin)."""
        if self.plane is None:
            return []
        e, n, _ = (float(x) for x in self.plane.to_enu(gpi.lat / 1e7, gpi.lon / 1e7, self.plane.alt0_m))
        on_camera = self.params.get(f"EK3_SRC{self.source_set}_POSXY") == EXTERNAL_NAV
        if self.follows and on_camera and self._vision is not None:
            n, e = self._vision
        down, vn, ve, vd = -gpi.relative_alt / 1e3, gpi.vx / 100, gpi.vy / 100, gpi.vz / 100
        local = mav.MAVLink_local_position_ned_message(gpi.time_boot_ms, n, e, down, vn, ve, vd)
        status = mav.MAVLink_ekf_status_report_message(FLYING_FLAGS, 0.05, 0.05, 0.05, 0.05, 0.0, 0.0)
        return [local, status]
