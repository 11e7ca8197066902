"""Which autopilot parameters make `failsafe.action: camera_nav` work, and whether the read values do.

Read at connection with PARAM_REQUEST_READ (`daemon/camera_nav.py`), judged here (pure), said once: a
failsafe that cannot work must be known before take-off.

ArduPilot (EKF3): the configured source set n must take its horizontal position and velocity from
ExternalNav (`EK3_SRCn_POSXY` and `EK3_SRCn_VELXY` 6; 3 is GPS: the spoofed position again; 0 is none:
velocity alone, and the EKF failsafe lands the vehicle wherever it has drifted), its yaw not from GPS
(`EK3_SRCn_YAW` 2 GPS, 3 GPS with compass fallback, 8 GSF, which fuses GPS velocity), and
`VISO_TYPE` must be set (1 MAVLink; 0 is none: the messages are ignored).
PX4 (EKF2): `EKF2_EV_CTRL` must fuse external vision's horizontal position (bit 0) and velocity (bit 2).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from vospoof_companion.mavlink.autopilots import ARDUPILOT, PX4, autopilot_name

EXTERNAL_NAV = 6  # EK3_SRCn_POSXY / VELXY / YAW: ExternalNav
GPS = 3  # EK3_SRCn_POSXY / VELXY: GPS
YAW_FROM_GPS = {2: "GPS", 3: "GPS with compass fallback", 8: "GSF (GPS velocity)"}
EV_CTRL_HPOS, EV_CTRL_VEL = 1, 4  # EKF2_EV_CTRL bits


@dataclass(frozen=True)
class NavReadiness:
    ok: bool
    text: str  # what is wrong (ok False), or what was read (ok True)


def nav_param_names(autopilot: int, source_set: int) -> tuple[str, ...]:
    """The parameters to read on this autopilot; empty where camera_nav has no rule for it."""
    if autopilot == ARDUPILOT:
        return (*(f"EK3_SRC{source_set}_{k}" for k in ("POSXY", "VELXY", "YAW")), "VISO_TYPE")
    if autopilot == PX4:
        return ("EKF2_EV_CTRL",)
    return ()


def nav_readiness(autopilot: int, source_set: int, values: Mapping[str, float]) -> NavReadiness:
    """Judge the read `values` (a name missing: never answered)."""
    names = nav_param_names(autopilot, source_set)
    if not names:
        return NavReadiness(False, f"camera_nav has no parameter rules for {autopilot_name(autopilot)}")
    missing = [n for n in names if n not in values]
    if missing:
        return NavReadiness(False, f"{', '.join(missing)} not answered (PARAM_REQUEST_READ)")
    v = {n: int(round(values[n])) for n in names}
    if autopilot == PX4:
        ctrl = v["EKF2_EV_CTRL"]
        if ctrl & (EV_CTRL_HPOS | EV_CTRL_VEL) != EV_CTRL_HPOS | EV_CTRL_VEL:
            return NavReadiness(
                False, f"EKF2_EV_CTRL {ctrl}: external vision position (1) and velocity (4) not both fused"
            )
        return NavReadiness(True, f"EKF2_EV_CTRL {ctrl}")
    pos, vel, yaw = (f"EK3_SRC{source_set}_{k}" for k in ("POSXY", "VELXY", "YAW"))
    problems = []
    for name in (pos, vel):
        if v[name] == GPS:
            problems.append(f"{name} {v[name]} is GPS")
        elif v[name] != EXTERNAL_NAV:
            problems.append(f"{name} {v[name]} is not ExternalNav (6)")
    if v[yaw] in YAW_FROM_GPS:
        problems.append(f"{yaw} {v[yaw]} is {YAW_FROM_GPS[v[yaw]]}")
    if v["VISO_TYPE"] == 0:
        problems.append("VISO_TYPE 0 ignores external navigation (set 1 and reboot)")
    if problems:
        return NavReadiness(False, "; ".join(problems))
    return NavReadiness(True, ", ".join(f"{n} {v[n]}" for n in names))
