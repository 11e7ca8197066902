"""What to command when spoofing is declared: pure rules, each tested.

- `none`: nothing is ever sent.
- `mode`: switch to a flight mode by name (ALT_HOLD, GUIDED_NOGPS, FLOWHOLD, ...), resolved to the
  custom mode number of the vehicle type the autopilot's HEARTBEAT reports (pymavlink's ArduPilot mode
  tables). Note: LAND, RTL, BRAKE, LOITER and AUTO still steer by the (spoofed) position estimate.
- `ekf_source_set`: ArduPilot's MAV_CMD_SET_EKF_SOURCE_SET (42007) to a source set without GPS.

At most once per declaration (a new declaration after a clear may act again); only while the vehicle is
armed unless `require_armed` is false; never before the autopilot's HEARTBEAT has been seen.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

import vospoof_companion.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_SET_EKF_SOURCE_SET = 42007
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
POSITION_MODES = {
    "LAND",
    "RTL",
    "SMART_RTL",
    "BRAKE",
    "LOITER",
    "POSHOLD",
    "AUTO",
    "GUIDED",
    "AUTO_RTL",
    "QRTL",
    "QLAND",
    "QLOITER",
    "HOLD",
    "CIRCLE",
}


class FailsafeConfigError(ValueError):
    pass


@dataclass(frozen=True)
class FailsafeConfig:
    action: str = "none"  # none | mode | ekf_source_set
    mode: str = "ALT_HOLD"
    source_set: int = 2
    require_armed: bool = True

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> FailsafeConfig:
        c = cls(str(m["action"]), str(m["mode"]).upper(), int(m["source_set"]), bool(m["require_armed"]))
        if c.action not in ("none", "mode", "ekf_source_set"):
            raise FailsafeConfigError(
                f"failsafe.action: got {c.action!r}, expected none, mode or ekf_source_set"
            )
        if c.action == "ekf_source_set" and not 1 <= c.source_set <= 3:
            raise FailsafeConfigError(f"failsafe.source_set: got {c.source_set!r}, expected 1, 2 or 3")
        if c.action == "mode" and not any(
            c.mode in (mavutil.mode_mapping_byname(t) or {}) for t in (1, 2, 10, 12)
        ):
            raise FailsafeConfigError(f"failsafe.mode: {c.mode!r} is not an ArduPilot mode name")
        return c


@dataclass(frozen=True)
class Vehicle:
    seen: bool = False
    system_id: int = 0
    component_id: int = 1
    mav_type: int = 0
    autopilot: int = 0
    armed: bool = False
    custom_mode: int = 0


@dataclass(frozen=True)
class Command:
    command: int
    params: tuple[float, ...]
    why: str
    expect_custom_mode: int | None = None  # checked in the next HEARTBEAT


@dataclass(frozen=True)
class Decision:
    command: Command | None
    reason: str  # what was decided and why, for the log and the ground station


def mode_number(mav_type: int, name: str) -> int | None:
    table = mavutil.mode_mapping_byname(mav_type) or {}
    value = table.get(name)
    return None if value is None else int(value)


class FailsafePolicy:
    def __init__(self, config: FailsafeConfig) -> None:
        self.config = config
        self._acted = False

    def on_cleared(self) -> None:
        self._acted = False

    def decide(self, vehicle: Vehicle) -> Decision:
        """Called once per spoofing declaration."""
        c = self.config
        if c.action == "none":
            return Decision(None, "failsafe.action is none: nothing sent")
        if self._acted:
            return Decision(None, "already acted on this declaration")
        if not vehicle.seen:
            return Decision(None, "no autopilot heartbeat yet: nothing sent")
        if c.require_armed and not vehicle.armed:
            return Decision(None, "vehicle disarmed: nothing sent (failsafe.require_armed)")
        if c.action == "mode":
            number = mode_number(vehicle.mav_type, c.mode)
            if number is None:
                return Decision(
                    None, f"mode {c.mode} does not exist for MAV_TYPE {vehicle.mav_type}: nothing sent"
                )
            self._acted = True
            note = " (it still steers by the spoofed position)" if c.mode in POSITION_MODES else ""
            return Decision(
                Command(
                    MAV_CMD_DO_SET_MODE,
                    (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number),
                    f"spoofing declared: mode {c.mode}{note}",
                    number,
                ),
                f"commanding mode {c.mode} ({number}){note}",
            )
        self._acted = True
        return Decision(
            Command(
                MAV_CMD_SET_EKF_SOURCE_SET,
                (float(c.source_set),),
                f"spoofing declared: EKF source set {c.source_set}",
            ),
            f"commanding EKF source set {c.source_set}",
        )
