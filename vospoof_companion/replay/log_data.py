"""A tlog as time-ordered telemetry for the pipeline, on the autopilot's time base (see `timebase`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vospoof_companion.mavlink.messages import (
    altitude_sample,
    attitude_sample,
    boot_time_s,
    gps_sample,
    gps_time_s,
    integrity_sample,
)
from vospoof_companion.mavlink.timebase import TimeBase
from vospoof_companion.mavlink.tlog import TlogStats, read_tlog
from vospoof_companion.pipeline.telemetry import AltitudeSample, AttitudeSample, GpsSample, IntegritySample

WANTED = {
    "GPS_RAW_INT",
    "GLOBAL_POSITION_INT",
    "ATTITUDE",
    "SYSTEM_TIME",
    "SIMSTATE",
    "HEARTBEAT",
    "GNSS_INTEGRITY",
}


@dataclass(frozen=True)
class TruthSample:
    """Where the vehicle really was (SIMSTATE, truth.csv) or, failing those, what its GPS said."""

    time_s: float
    lat_deg: float
    lon_deg: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float


@dataclass
class LogData:
    path: Path
    stats: TlogStats
    timebase: TimeBase
    # (arrival time on the Unix base, sample), each list in arrival order
    gps: list[tuple[float, GpsSample]] = field(default_factory=list)
    attitude: list[tuple[float, AttitudeSample]] = field(default_factory=list)
    altitude: list[tuple[float, AltitudeSample]] = field(default_factory=list)
    simstate: list[TruthSample] = field(default_factory=list)
    integrity: list[tuple[float, IntegritySample]] = field(default_factory=list)  # GNSS_INTEGRITY
    vehicle: dict[str, Any] = field(default_factory=dict)

    @property
    def fixes_3d(self) -> list[GpsSample]:
        return [g for _, g in self.gps if g.fix_type >= 3 and math.isfinite(g.lat_deg)]


def load_log(path: str | Path, system_id: int | None = None) -> LogData:
    """Read a whole tlog. Messages from other systems (a GCS, a second vehicle) are left out; without
    `system_id`, the first system that sends an autopilot HEARTBEAT is the vehicle."""
    stats = TlogStats()
    raw: list[tuple[float, Any]] = []
    vehicle: dict[str, Any] = {}
    for rx, msg in read_tlog(path, stats):
        kind = msg.get_type()
        if kind not in WANTED:
            continue
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            if (
                system_id is None and msg.autopilot != 8 and msg.type not in (6, 18, 26, 27)
            ):  # not GCS/onboard
                system_id = src
            if src == system_id:
                vehicle = {
                    "system_id": src,
                    "type": int(msg.type),
                    "autopilot": int(msg.autopilot),
                    "custom_mode": int(msg.custom_mode),
                    "armed": bool(msg.base_mode & 128),
                }
            continue
        raw.append((rx, msg))
    if system_id is not None:
        raw = [(rx, m) for rx, m in raw if m.get_srcSystem() == system_id]
    tb = TimeBase.from_log(
        (
            rx,
            boot_time_s(m),
            m.time_unix_usec / 1e6 if m.get_type() == "SYSTEM_TIME" and m.time_unix_usec > 0 else None,
        )
        for rx, m in raw
        if boot_time_s(m) is not None and m.get_type() != "GPS_RAW_INT"
    )
    data = LogData(Path(path), stats, tb, vehicle=vehicle)
    # A message's arrival is taken as its own time stamp where it has one (link delay is not in the data,
    # and reception times in old logs pause, jump and run fast); others are interpolated from reception.
    for rx, m in raw:
        kind = m.get_type()
        if kind == "GPS_RAW_INT":
            t = gps_time_s(m, tb.offset_s)
            s = gps_sample(m, tb.to_unix(rx) if t is None else t)
            if s is not None:
                data.gps.append((s.time_s, s))
        elif kind == "ATTITUDE":
            a = attitude_sample(m, tb.to_unix(rx, boot_time_s(m)))
            data.attitude.append((a.time_s, a))
        elif kind == "GLOBAL_POSITION_INT":
            h = altitude_sample(m, tb.to_unix(rx, boot_time_s(m)))
            data.altitude.append((h.time_s, h))
        elif kind == "GNSS_INTEGRITY":  # no time of its own: stamped at reception, on the boot base
            g = integrity_sample(m, tb.to_unix(rx))
            data.integrity.append((g.time_s, g))
        elif kind == "SIMSTATE":
            data.simstate.append(
                TruthSample(
                    tb.to_unix(rx),
                    m.lat / 1e7,
                    m.lng / 1e7,
                    math.degrees(m.roll),
                    math.degrees(m.pitch),
                    math.degrees(m.yaw) % 360.0,
                )
            )
    for series in (data.gps, data.attitude, data.altitude, data.integrity):
        series.sort(key=lambda r: r[0])
    return data
