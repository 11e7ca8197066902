"""What to command when spoofing is declared: pure rules, each tested.

- `none`: nothing is ever sent.
- `mode`: switch to a flight mode by name, in the vocabulary of the autopilot that connects
  (`mavlink/autopilots.py`): `failsafe.mode` on ArduPilot (ALT_HOLD, GUIDED_NOGPS, FLOWHOLD, ...),
  `failsafe.px4_mode` on PX4 (ALTCTL, STABILIZED, ...). Note: LAND, RTL, BRAKE, LOITER, AUTO (and
  PX4's POSCTL, MISSION, RTL, LAND) still steer by the (spoofed) position estimate.
- `ekf_source_set`: ArduPilot's MAV_CMD_SET_EKF_SOURCE_SET to a source set without GPS; PX4 has no
  source sets, and is refused.
- `camera_nav`: the daemon is the camera navigation source (`daemon/camera_nav.py` sends it): the
  source set that takes ExternalNav, acknowledged, then `failsafe.camera_nav_mode` (LOITER, RTL, ...),
  which then steers by the camera. Refused (`nav_refused`, from the parameters read at connection)
  where the set cannot work, and then, as when VO degrades, the plain `mode` is commanded instead.

A configured name must be some autopilot's mode name (a typo fails at start-up); whether the connected
autopilot has it on this vehicle type is known only from its HEARTBEAT, so `check` says at connection
what would be sent, or that nothing would, long before a declaration.

At most once per declaration (a new declaration after a clear may act again); only while the vehicle is
armed unless `require_armed` is false; never before the autopilot's HEARTBEAT has been seen.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pymavlink.dialects.v20 import all as mav

from vospoof_companion.config.sections import FailsafeConfig
from vospoof_companion.mavlink.autopilots import (
    ARDUPILOT,
    ModeCommand,
    autopilot_name,
    mode_command,
    mode_names,
    vehicle_name,
)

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
    # PX4
    "POSCTL",
    "MISSION",
    "RTGS",
    "FOLLOWME",
    "TAKEOFF",
}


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
    mode: ModeCommand | None = None  # a mode switch, confirmed by the next HEARTBEAT's custom_mode
    then: Command | None = None  # sent once this one is acknowledged (camera_nav: the mode after the set)


@dataclass(frozen=True)
class Decision:
    command: Command | None
    reason: str  # what was decided and why, for the log and the ground station


@dataclass(frozen=True)
class Readiness:
    """What the failsafe would do on this vehicle, said once at connection."""

    ok: bool  # False: the configured action cannot be sent to this autopilot
    text: str


class FailsafePolicy:
    def __init__(self, config: FailsafeConfig) -> None:
        self.config = config
        self._acted = False
        # camera_nav: why it cannot work on this vehicle (its parameters, read at connection); None:
        # not known to be wrong (not read yet, or read and right)
        self.nav_refused: str | None = None

    def on_cleared(self) -> None:
        self._acted = False

    def check(self, vehicle: Vehicle) -> Readiness:
        """At the first HEARTBEAT: can the configured action be sent to this autopilot?"""
        c = self.config
        what = vehicle_name(vehicle.autopilot, vehicle.mav_type)
        if c.action == "none":
            return Readiness(True, f"{what}: failsafe none (report only)")
        command, problem = self._command(vehicle)
        if command is None:
            return Readiness(False, f"{what}: failsafe refused: {problem}")
        return Readiness(True, f"{what}: failsafe {command.why.removeprefix('spoofing declared: ')}")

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
        command, problem = self._command(vehicle)
        if command is None:
            return Decision(None, f"{problem}: nothing sent")
        self._acted = True
        return Decision(command, f"commanding {command.why.removeprefix('spoofing declared: ')}")

    def fallback(self, vehicle: Vehicle, why: str, land: bool = False) -> Command | None:
        """camera_nav cannot (or can no longer) steer: the plain `mode` action instead, saying why; or,
        `land`, LAND (a vehicle landing on the camera that loses it near the ground finishes its
        descent there rather than hovering in `failsafe.mode`)."""
        if land:
            mode = mode_command(vehicle.autopilot, vehicle.mav_type, "LAND")
            if mode is not None:
                return Command(mav.MAV_CMD_DO_SET_MODE, mode.params, f"{why}: mode LAND", mode)
        command, _ = self._mode(vehicle)
        if command is None:
            return None
        return dataclasses.replace(command, why=f"{why}: {command.why.removeprefix('spoofing declared: ')}")

    def _command(self, vehicle: Vehicle) -> tuple[Command | None, str]:
        """The command for this vehicle, or None and why not."""
        c = self.config
        ap = vehicle.autopilot
        if c.action == "camera_nav":
            if ap != ARDUPILOT:
                return self._refused_nav(vehicle, f"camera_nav is ArduPilot's ({autopilot_name(ap)})")
            if self.nav_refused is not None:
                return self._refused_nav(vehicle, f"camera_nav refused ({self.nav_refused})")
            mode = mode_command(ap, vehicle.mav_type, c.camera_nav_mode)
            if mode is None:
                what = vehicle_name(ap, vehicle.mav_type)
                return None, f"{c.camera_nav_mode} is not a mode of {what} (failsafe.camera_nav_mode)"
            then = Command(
                mav.MAV_CMD_DO_SET_MODE, mode.params, f"mode {c.camera_nav_mode} on the camera", mode
            )
            why = f"spoofing declared: EKF source set {c.source_set} (camera), then mode {c.camera_nav_mode}"
            return Command(mav.MAV_CMD_SET_EKF_SOURCE_SET, (float(c.source_set),), why, then=then), ""
        if c.action == "ekf_source_set":
            if ap != ARDUPILOT:
                return None, f"ekf_source_set is ArduPilot's; {autopilot_name(ap)} has no EKF source sets"
            return (
                Command(
                    mav.MAV_CMD_SET_EKF_SOURCE_SET,
                    (float(c.source_set),),
                    f"spoofing declared: EKF source set {c.source_set}",
                ),
                "",
            )
        return self._mode(vehicle)

    def _refused_nav(self, vehicle: Vehicle, why: str) -> tuple[Command | None, str]:
        command, problem = self._mode(vehicle)
        if command is None:
            return None, f"{why}; {problem}"
        what = command.why.removeprefix("spoofing declared: ")
        return dataclasses.replace(command, why=f"spoofing declared: {why}; {what}"), ""

    def _mode(self, vehicle: Vehicle) -> tuple[Command | None, str]:
        """The plain `mode` action's command (failsafe.mode, px4_mode), or None and why not."""
        c = self.config
        ap = vehicle.autopilot
        name, key = c.mode_for(ap)
        if not mode_names(ap, vehicle.mav_type):
            return None, f"no mode table for {vehicle_name(ap, vehicle.mav_type)}"
        mode = mode_command(ap, vehicle.mav_type, name)
        if mode is None:
            return None, f"{name} is not a mode of {vehicle_name(ap, vehicle.mav_type)} ({key})"
        note = " (it still steers by the spoofed position)" if name in POSITION_MODES else ""
        return Command(
            mav.MAV_CMD_DO_SET_MODE, mode.params, f"spoofing declared: mode {name}{note}", mode
        ), ""
