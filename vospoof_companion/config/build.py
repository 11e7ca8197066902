"""Typed parameters for each part, built from a loaded config; errors name the source and the key."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.config.loader import Config, ConfigError, defaults
from vospoof_companion.config.secrets import check_secret_file
from vospoof_companion.config.sections import FailsafeConfig, FailsafeConfigError, RecordSettings
from vospoof_companion.detection.params import DetectorParams, ParamError
from vospoof_companion.mavlink.signing import Signing, key_from_passphrase
from vospoof_companion.pipeline.lag import LagParams
from vospoof_companion.pipeline.pipeline import PipelineParams
from vospoof_companion.vo.odometry import VoParams

T = TypeVar("T")


def _build(source: str, section: str, fn: Callable[[], T]) -> T:
    try:
        return fn()
    except (ParamError, FailsafeConfigError) as e:
        raise ConfigError(f"{source}: {e}") from e
    except (TypeError, ValueError, KeyError) as e:
        raise ConfigError(f"{source}: section '{section}': {e}") from e


def detector_params(cfg: Config, source: str = "config") -> DetectorParams:
    return _build(source, "detector", lambda: DetectorParams.from_mapping(cfg["detector"]))


def intrinsics(cfg: Config, source: str = "config") -> Intrinsics:
    c = cfg["camera"]

    def make() -> Intrinsics:
        for key in ("width", "height"):
            if c[key] <= 0:
                raise ConfigError(f"{source}: 'camera.{key}' must be > 0, got {c[key]!r}")
        if len(c["distortion"]) not in (0, 4, 5, 8):
            raise ConfigError(
                f"{source}: 'camera.distortion' must have 0, 4, 5 or 8 numbers, got {c['distortion']!r}"
            )
        return Intrinsics.from_mapping(c)

    return _build(source, "camera", make)


def vo_params(cfg: Config, source: str = "config") -> VoParams:
    v: dict[str, Any] = cfg["vo"]

    def make() -> VoParams:
        if not 0.3 <= v["keyframe_overlap"] < 1.0:
            raise ConfigError(
                f"{source}: 'vo.keyframe_overlap' must be in [0.3, 1), got {v['keyframe_overlap']!r}"
            )
        if v["work_width"] < 80:
            raise ConfigError(f"{source}: 'vo.work_width' must be >= 80, got {v['work_width']!r}")
        if not (v["max_fps"] == 0 or 1.0 <= v["max_fps"] <= 1000.0):  # NaN fails both
            raise ConfigError(
                f"{source}: 'vo.max_fps' must be 0 (every frame) or in [1, 1000], got {v['max_fps']!r}"
            )
        return VoParams(
            work_width=int(v["work_width"]),
            max_corners=int(v["max_corners"]),
            min_corners=int(v["min_corners"]),
            keyframe_overlap=float(v["keyframe_overlap"]),
            max_fps=float(v["max_fps"]),
        )

    return _build(source, "vo", make)


def pipeline_params(cfg: Config, source: str = "config") -> PipelineParams:
    g, p = cfg["gps"], cfg["pipeline"]

    def make() -> PipelineParams:
        e = g["estimate_latency"]
        if not 0 < e["trusted_s"] <= 600:
            raise ConfigError(
                f"{source}: 'gps.estimate_latency.trusted_s' must be in (0, 600] seconds, "
                f"got {e['trusted_s']!r}"
            )
        if not (e["min_s"] < e["max_s"] and 0 < e["step_s"] <= e["max_s"] - e["min_s"]):
            raise ConfigError(
                f"{source}: 'gps.estimate_latency' needs min_s < max_s and 0 < step_s <= max_s - min_s, "
                f"got min_s={e['min_s']!r}, max_s={e['max_s']!r}, step_s={e['step_s']!r}"
            )
        for key, value in (
            ("gps.latency_s", g["latency_s"]),
            ("gps.max_gap_s", g["max_gap_s"]),
            ("gps.lost_after_s", g["lost_after_s"]),
            ("pipeline.attitude_wait_s", p["attitude_wait_s"]),
            ("pipeline.gps_wait_s", p["gps_wait_s"]),
            ("pipeline.gps_extrapolate_s", p["gps_extrapolate_s"]),
            ("gps.estimate_latency.min_s", e["min_s"]),
            ("gps.estimate_latency.max_s", e["max_s"]),
        ):
            if not 0 <= value < 60:
                raise ConfigError(f"{source}: '{key}' must be in [0, 60) seconds, got {value!r}")
        return PipelineParams(
            stabilized=bool(cfg["camera"]["stabilized"]),
            gps_latency_s=float(g["latency_s"]),
            gps_max_gap_s=float(g["max_gap_s"]),
            gps_lost_after_s=float(g["lost_after_s"]),
            attitude_wait_s=float(p["attitude_wait_s"]),
            gps_wait_s=float(p["gps_wait_s"]),
            gps_extrapolate_s=float(p["gps_extrapolate_s"]),
            heading_step_deg=float(p["heading_step_deg"]),
            lag=LagParams(
                enabled=bool(e["enabled"]),
                min_s=float(e["min_s"]),
                max_s=float(e["max_s"]),
                step_s=float(e["step_s"]),
                trusted_s=float(e["trusted_s"]),
            ),
        )

    return _build(source, "pipeline", make)


@dataclass(frozen=True)
class CameraSettings:
    source: str  # v4l2:DEVICE | gst:PIPELINE | picamera2 | file:PATH | synthetic
    fps: float
    stabilized: bool
    clock_offset_s: float | None  # None: estimated (replay)


@dataclass(frozen=True)
class MavlinkSettings:
    connect: str
    baud: int
    system_id: int  # 0: the vehicle's, from its first autopilot HEARTBEAT
    component_id: int
    stream_rates_hz: dict[str, float]
    link_timeout_s: float
    watchdog_silent_s: float  # 0: the watchdog is not starved by a silent autopilot
    statustext_rate_hz: float
    signing: Signing | None = None


@dataclass(frozen=True)
class Settings:
    """Every part's parameters, built and checked once from a loaded config."""

    detector: DetectorParams
    intrinsics: Intrinsics
    vo: VoParams
    pipeline: PipelineParams
    camera: CameraSettings
    mavlink: MavlinkSettings
    failsafe: FailsafeConfig
    record: RecordSettings


def camera_settings(cfg: Config, source: str = "config") -> CameraSettings:
    c = cfg["camera"]
    offset = c["clock_offset_s"]
    fps = float(c["fps"])
    if not 0.1 <= fps <= 1000.0:  # 0 divides by zero in the recorder, NaN compares false everywhere
        raise ConfigError(f"{source}: 'camera.fps' must be in [0.1, 1000] frames a second, got {c['fps']!r}")
    if offset is not None and (isinstance(offset, bool) or not isinstance(offset, (int, float))):
        raise ConfigError(
            f"{source}: 'camera.clock_offset_s' must be a number of seconds or null, got {offset!r}"
        )
    return _build(
        source,
        "camera",
        lambda: CameraSettings(
            str(c["source"]),
            fps,
            bool(c["stabilized"]),
            None if offset is None else float(offset),
        ),
    )


def mavlink_settings(cfg: Config, source: str = "config", link: bool = True) -> MavlinkSettings:
    """The link's settings; without `link` (replay, calibrate, audit: offline, no link to sign) the
    signing key is neither read nor required, so a signed run replays off the drone, without its key."""
    m = cfg["mavlink"]

    def make() -> MavlinkSettings:
        from vospoof_companion.mavlink.messages import message_id

        component = int(m["component_id"])
        if not 1 <= component <= 254:
            raise ConfigError(
                f"{source}: 'mavlink.component_id': got {component}, expected 1..254 (never 255, a GCS)"
            )
        system = int(m["system_id"])
        if not 0 <= system <= 255:
            raise ConfigError(
                f"{source}: 'mavlink.system_id': got {system}, expected 0 (the vehicle's) .. 255"
            )
        for name in m["stream_rates_hz"]:
            try:
                message_id(name)
            except KeyError as e:
                raise ConfigError(f"{source}: 'mavlink.stream_rates_hz.{name}': {e.args[0]}") from e
        timeout, silent = float(m["link_timeout_s"]), float(m["watchdog_silent_s"])
        if not (silent == 0 or silent > timeout > 0):
            raise ConfigError(
                f"{source}: 'mavlink.watchdog_silent_s' must be 0 (never) or more than "
                f"'mavlink.link_timeout_s' ({timeout:g} s, which must be > 0), got {silent:g}"
            )
        signing = signing_settings(m, source) if link else None
        return MavlinkSettings(
            str(m["connect"]),
            int(m["baud"]),
            system,
            component,
            {str(n): float(hz) for n, hz in m["stream_rates_hz"].items()},
            timeout,
            silent,
            float(cfg["log"]["statustext_rate_hz"]),
            signing,
        )

    return _build(source, "mavlink", make)


def signing_settings(m: dict[str, Any], source: str) -> Signing | None:
    path, phrase, required = (
        str(m["signing_key_file"]),
        str(m["signing_passphrase"]),
        bool(m["require_signed"]),
    )
    if path and phrase:
        raise ConfigError(
            f"{source}: give 'mavlink.signing_key_file' or 'mavlink.signing_passphrase', not both"
        )
    if not path and not phrase:
        if required:
            raise ConfigError(
                f"{source}: 'mavlink.require_signed' needs a signing key (signing_key_file or _passphrase)"
            )
        return None
    if phrase:
        return Signing(key_from_passphrase(phrase), required)
    check_secret_file(Path(path), "'mavlink.signing_key_file'", source)
    try:
        raw = Path(path).read_bytes()
    except OSError as e:
        raise ConfigError(f"{source}: 'mavlink.signing_key_file' {path}: {e.strerror or e}") from e
    text = raw.strip()
    if len(raw) == 32:
        return Signing(raw, required)
    if len(text) == 64 and all(c in b"0123456789abcdefABCDEF" for c in text):
        return Signing(bytes.fromhex(text.decode()), required)
    raise ConfigError(
        f"{source}: 'mavlink.signing_key_file' {path}: expected 32 bytes or 64 hex digits, "
        f"got {len(raw)} bytes"
    )


def record_settings(cfg: Config, source: str = "config") -> RecordSettings:
    r = cfg["record"]

    def make() -> RecordSettings:
        if r["every_n"] < 1:
            raise ConfigError(f"{source}: 'record.every_n' must be >= 1, got {r['every_n']!r}")
        if not 1.0 <= r["segment_s"] <= 3600.0:
            raise ConfigError(
                f"{source}: 'record.segment_s' must be in [1, 3600] seconds, got {r['segment_s']!r}"
            )
        quota = r["max_mb"]
        if quota is not None and (
            isinstance(quota, bool) or not isinstance(quota, (int, float)) or not quota >= 0
        ):
            raise ConfigError(
                f"{source}: 'record.max_mb' must be >= 0 MB (0: no quota) or null (half the card), "
                f"got {quota!r}"
            )
        if not r["min_free_mb"] >= 0:
            raise ConfigError(f"{source}: 'record.min_free_mb' must be >= 0, got {r['min_free_mb']!r}")
        return RecordSettings(
            bool(r["enabled"]),
            str(r["dir"]),
            bool(r["video"]),
            int(r["every_n"]),
            float(r["segment_s"]),
            None if quota is None else float(quota),
            float(r["min_free_mb"]),
        )

    return _build(source, "record", make)


def failsafe_config(cfg: Config, source: str = "config") -> FailsafeConfig:
    return _build(source, "failsafe", lambda: FailsafeConfig.from_mapping(cfg["failsafe"]))


@functools.cache
def shipped_settings() -> Settings:
    """The shipped defaults (config/default.yaml), built once: for a test or a tool that runs a part
    as shipped. Every default is in the YAML, none in the parameter classes."""
    return settings(defaults(), "default.yaml")


def settings(cfg: Config, source: str = "config", link: bool = True) -> Settings:
    """Build every part once, so that a bad value fails at start-up, not half-way through a flight.
    `link=False` for the offline tools: the link's signing is not theirs (`mavlink_settings`)."""
    return Settings(
        detector_params(cfg, source),
        intrinsics(cfg, source),
        vo_params(cfg, source),
        pipeline_params(cfg, source),
        camera_settings(cfg, source),
        mavlink_settings(cfg, source, link),
        failsafe_config(cfg, source),
        record_settings(cfg, source),
    )
