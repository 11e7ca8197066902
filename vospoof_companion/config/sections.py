"""The typed settings of the daemon's own sections (failsafe, record), beside the other sections'
(`build.py`): the config layer defines what the daemon is given, so the daemon depends on the config
and never the reverse (tests/test_imports.py)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vospoof_companion.camera.mjpeg_avi import MAX_FILE_BYTES
from vospoof_companion.mavlink.autopilots import ARDUPILOT_MODE_NAMES, PX4, PX4_MODE_NAMES

ACTIONS = ("none", "mode", "ekf_source_set", "camera_nav")


class FailsafeConfigError(ValueError):
    pass


@dataclass(frozen=True)
class FailsafeConfig:
    """The `failsafe` section (its defaults and their reasons: config/default.yaml)."""

    action: str  # none | mode | ekf_source_set | camera_nav
    mode: str  # on ArduPilot
    source_set: int
    require_armed: bool
    px4_mode: str  # on PX4
    camera_nav_mode: str  # camera_nav, after the source set: ArduPilot's mode steering by the camera

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> FailsafeConfig:
        c = cls(
            str(m["action"]),
            str(m["mode"]).upper(),
            int(m["source_set"]),
            bool(m["require_armed"]),
            str(m["px4_mode"]).upper(),
            str(m["camera_nav_mode"]).upper(),
        )
        if c.action not in ACTIONS:
            raise FailsafeConfigError(f"failsafe.action: got {c.action!r}, expected {', '.join(ACTIONS)}")
        if c.action in ("ekf_source_set", "camera_nav") and not 1 <= c.source_set <= 3:
            raise FailsafeConfigError(f"failsafe.source_set: got {c.source_set!r}, expected 1, 2 or 3")
        if c.action == "camera_nav" and c.camera_nav_mode not in ARDUPILOT_MODE_NAMES:
            raise FailsafeConfigError(
                f"failsafe.camera_nav_mode: {c.camera_nav_mode!r} is not an ArduPilot mode name"
            )
        if c.action in ("mode", "camera_nav"):  # camera_nav falls back to the plain mode
            for key, name in (("failsafe.mode", c.mode), ("failsafe.px4_mode", c.px4_mode)):
                if name not in ARDUPILOT_MODE_NAMES | PX4_MODE_NAMES:
                    raise FailsafeConfigError(
                        f"{key}: {name!r} is not an ArduPilot mode name, nor a PX4 one "
                        f"(PX4: {', '.join(sorted(PX4_MODE_NAMES))})"
                    )
        return c

    def mode_for(self, autopilot: int) -> tuple[str, str]:
        """The mode name used on this autopilot, and the key it comes from."""
        return (self.px4_mode, "failsafe.px4_mode") if autopilot == PX4 else (self.mode, "failsafe.mode")


@dataclass(frozen=True)
class RecordSettings:
    """The `record` section (`daemon/recording.py` writes what it says)."""

    enabled: bool
    dir: str
    video: bool
    every_n: int
    segment_s: float
    max_mb: float | None  # 0: no quota; None: half the card's size (daemon/recording.py CARD_SHARE)
    min_free_mb: float  # kept free on the card while recording
    max_segment_bytes: int = MAX_FILE_BYTES
