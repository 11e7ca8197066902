"""Events the pipeline reports (and replay writes to events.jsonl, the daemon turns into STATUSTEXT)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Event:
    """`type`: spoofing_declared, spoofing_cleared, vo_degraded, vo_recovered, gps_lost, gps_recovered,
    gps_latency_estimated, references_learned, gnss_spoofing_state (a receiver's GNSS_INTEGRITY
    spoofing_state changed: receiver, state, was)."""

    type: str
    time_s: float
    lat_deg: float | None
    lon_deg: float | None
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "type": self.type,
            "time_unix_s": round(self.time_s, 3),
            "lat": self.lat_deg,
            "lon": self.lon_deg,
            **self.details,
        }
