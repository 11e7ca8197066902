"""What each autopilot calls its flight modes, how it is told to switch, and how its HEARTBEAT shows it.

- ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA): one custom mode number per name, with a table per vehicle
  type (pymavlink's `mode_mapping_byname`: FLOWHOLD is a copter's, QLOITER a plane's). DO_SET_MODE
  param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the number; HEARTBEAT.custom_mode is the number.
- PX4 (MAV_AUTOPILOT_PX4): a main mode and a sub mode (pymavlink's `px4_map`, one table for every
  vehicle type). DO_SET_MODE param1 the base mode flags (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED among them),
  param2 the main mode, param3 the sub mode, as PX4's commander reads them; HEARTBEAT.custom_mode is
  PX4's `px4_custom_mode` union: main mode in bits 16-23, sub mode in bits 24-31, bits 0-15 reserved.

Any other autopilot has no mode vocabulary here: nothing is ever commanded to it.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav

import vospoof_companion.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)
from vospoof_companion.mavlink.messages import enum_name

ARDUPILOT = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
PX4 = mav.MAV_AUTOPILOT_PX4
PX4_MAIN_SHIFT, PX4_SUB_SHIFT = 16, 24
PX4_MODE_BITS = 0xFFFF0000  # main and sub mode; bits 0-15 are reserved
ALL_BITS = 0xFFFFFFFF

ARDUPILOT_MODE_NAMES = frozenset(
    name for t in mavutil.AP_MAV_TYPE_MODE_MAP for name in (mavutil.mode_mapping_byname(t) or {})
)
PX4_MODE_NAMES = frozenset(mavutil.px4_map)


@dataclass(frozen=True)
class ModeCommand:
    """DO_SET_MODE for one named mode of one autopilot, and what its HEARTBEAT shows once there."""

    name: str
    params: tuple[float, ...]  # DO_SET_MODE param1, param2[, param3]
    custom_mode: int  # HEARTBEAT.custom_mode in this mode (the bits in `mask`)
    mask: int = ALL_BITS

    def reached(self, custom_mode: int) -> bool:
        return custom_mode & self.mask == self.custom_mode


def autopilot_name(autopilot: int) -> str:
    if autopilot in (ARDUPILOT, PX4):
        return "ArduPilot" if autopilot == ARDUPILOT else "PX4"
    return f"MAV_AUTOPILOT_{enum_name('MAV_AUTOPILOT', autopilot)}"


def vehicle_name(autopilot: int, mav_type: int) -> str:
    """'PX4 QUADROTOR', 'ArduPilot FIXED_WING': for the log and the ground station."""
    return f"{autopilot_name(autopilot)} {enum_name('MAV_TYPE', mav_type)}"


def mode_names(autopilot: int, mav_type: int) -> frozenset[str]:
    """The mode names this autopilot has on this vehicle type (empty: none known)."""
    if autopilot == PX4:
        return PX4_MODE_NAMES
    if autopilot == ARDUPILOT:
        return frozenset(mavutil.mode_mapping_byname(mav_type) or {})
    return frozenset()


def mode_command(autopilot: int, mav_type: int, name: str) -> ModeCommand | None:
    """The DO_SET_MODE for `name`, or None when this autopilot has no such mode on this vehicle."""
    if autopilot == PX4:
        if name not in mavutil.px4_map:
            return None
        base, main, sub = mavutil.px4_map[name]
        return ModeCommand(
            name,
            (float(base), float(main), float(sub)),
            px4_custom_mode(main, sub),
            PX4_MODE_BITS,
        )
    if autopilot == ARDUPILOT:
        number = (mavutil.mode_mapping_byname(mav_type) or {}).get(name)
        if number is None:
            return None
        return ModeCommand(name, (float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number)), int(number))
    return None


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4 in main mode `main`, sub mode `sub`."""
    return (int(main) << PX4_MAIN_SHIFT) | (int(sub) << PX4_SUB_SHIFT)


def mode_name(autopilot: int, mav_type: int, custom_mode: int) -> str:
    """The name of the mode a HEARTBEAT reports, or 'Mode(n)' when it is not in the tables."""
    if autopilot == PX4:
        name = mavutil.interpret_px4_mode(0, custom_mode)
        return f"Mode({custom_mode})" if name == "UNKNOWN" else str(name)
    if autopilot == ARDUPILOT:
        return str((mavutil.mode_mapping_bynumber(mav_type) or {}).get(custom_mode, f"Mode({custom_mode})"))
    return f"Mode({custom_mode})"
