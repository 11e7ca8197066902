"""A tlog as time-ordered telemetry for the pipeline, on the autopilot's time base (see `timebase`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vospoof_companion.mavlink.messages import (
    SAMPLERS,
    Heartbeat,
    autopilot_heartbeat,
    boot_time_s,
    system_time_unix_s,
)
from vospoof_companion.mavlink.timebase import LIVE_TIMEBASE_TYPES, LiveTimeBase, TimeBase
from vospoof_companion.mavlink.tlog import TlogStats, read_tlog
from vospoof_companion.pipeline.events import assert_never
from vospoof_companion.pipeline.telemetry import (
    AltitudeSample,
    ArmedSample,
    AttitudeSample,
    GpsSample,
    IntegritySample,
    RangeSample,
    TelemetrySample,
)
from vospoof_companion.sim.motion import TruthSample

WANTED = {
    "GPS_RAW_INT",
    "GLOBAL_POSITION_INT",
    "ATTITUDE",
    "SYSTEM_TIME",
    "SIMSTATE",
    "HEARTBEAT",
    "GNSS_INTEGRITY",
    "DISTANCE_SENSOR",
}


# one of LogData's series: (arrival, sample) in arrival order
Timed = (
    list[tuple[float, GpsSample]]
    | list[tuple[float, AttitudeSample]]
    | list[tuple[float, AltitudeSample]]
    | list[tuple[float, RangeSample]]
    | list[tuple[float, IntegritySample]]
    | list[tuple[float, ArmedSample]]
)


@dataclass
class LogData:
    path: Path
    stats: TlogStats
    timebase: TimeBase
    # (arrival time on the Unix base, sample), each list in arrival order
    gps: list[tuple[float, GpsSample]] = field(default_factory=list)
    attitude: list[tuple[float, AttitudeSample]] = field(default_factory=list)
    altitude: list[tuple[float, AltitudeSample]] = field(default_factory=list)
    rangefinder: list[tuple[float, RangeSample]] = field(default_factory=list)  # downward, in range
    simstate: list[TruthSample] = field(default_factory=list)
    integrity: list[tuple[float, IntegritySample]] = field(default_factory=list)  # GNSS_INTEGRITY
    armed: list[tuple[float, ArmedSample]] = field(default_factory=list)  # the vehicle's HEARTBEATs
    vehicle: Heartbeat | None = None  # the vehicle's last HEARTBEAT

    @property
    def fixes_3d(self) -> list[GpsSample]:
        return [g for _, g in self.gps if g.fix_type >= 3 and math.isfinite(g.lat_deg)]

    def add(self, arrival: float, s: TelemetrySample) -> None:
        """A sample into its series, by its type."""
        match s:
            case GpsSample():
                self.gps.append((arrival, s))
            case AttitudeSample():
                self.attitude.append((arrival, s))
            case RangeSample():  # before AltitudeSample, which it is too
                self.rangefinder.append((arrival, s))
            case AltitudeSample():
                self.altitude.append((arrival, s))
            case IntegritySample():
                self.integrity.append((arrival, s))
            case ArmedSample():
                self.armed.append((arrival, s))
            case _:
                assert_never(s)

    def telemetry(self) -> list[Timed]:
        """Each series, each in arrival order; at equal arrival times the pipeline takes them in this
        order (replay's merge keeps it)."""
        return [self.gps, self.attitude, self.altitude, self.integrity, self.rangefinder, self.armed]


def load_log(path: str | Path, system_id: int | None = None, live_clock: bool = False) -> LogData:
    """Read a whole tlog. Messages from other systems (a GCS, a second vehicle) are left out; without
    `system_id`, the first system that sends an autopilot HEARTBEAT is the vehicle (the daemon's rule:
    `autopilot_heartbeat`).

    `live_clock`: the tlog was recorded by the daemon itself, its reception stamps on the companion's
    clock, and its samples are stamped as the live daemon stamped them (`LiveTimeBase` over the
    messages in the order they arrived), arriving when they arrived: a replay of the recording then
    sees exactly the times the live run saw."""
    stats = TlogStats()
    raw: list[tuple[float, Any]] = []
    vehicle: Heartbeat | None = None
    for rx, msg in read_tlog(path, stats):
        kind = msg.get_type()
        if kind not in WANTED:
            continue
        if kind == "HEARTBEAT":
            hb = autopilot_heartbeat(msg)
            if hb is not None and system_id is None:
                system_id = hb.system_id
            if hb is not None and hb.system_id == system_id:
                vehicle = hb
                raw.append((rx, msg))
            continue
        raw.append((rx, msg))
    if system_id is not None:
        raw = [(rx, m) for rx, m in raw if m.get_srcSystem() == system_id]
    tb = TimeBase.from_log(
        (
            rx,
            boot_time_s(m),
            system_time_unix_s(m) if m.get_type() == "SYSTEM_TIME" else None,
        )
        for rx, m in raw
        if boot_time_s(m) is not None and m.get_type() != "GPS_RAW_INT"
    )
    data = LogData(Path(path), stats, tb, vehicle=vehicle)
    # A message's arrival is taken as its own time stamp where it has one (link delay is not in the data,
    # and reception times in old logs pause, jump and run fast); others are interpolated from reception.
    live = LiveTimeBase() if live_clock else None
    for rx, m in raw:
        kind = m.get_type()
        boot = boot_time_s(m)
        if live is not None:
            if boot is not None and kind in LIVE_TIMEBASE_TYPES:
                live.observe(rx, boot)
            t, arrival = live.to_wall(boot, rx), rx
        else:
            t = tb.to_unix(rx, boot)
            arrival = t
        sampler = SAMPLERS.get(kind)
        if sampler is not None:
            sample = sampler(m, t)
            if sample is not None:
                data.add(arrival, sample)
        elif kind == "SIMSTATE":
            data.simstate.append(
                TruthSample(
                    t,
                    m.lat / 1e7,
                    m.lng / 1e7,
                    math.degrees(m.roll),
                    math.degrees(m.pitch),
                    math.degrees(m.yaw) % 360.0,
                )
            )
    for series in data.telemetry():
        series.sort(key=lambda r: r[0])
    return data
