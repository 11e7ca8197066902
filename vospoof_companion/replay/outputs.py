"""What replay writes: windows.csv (one row per window) and events.jsonl (one event per line)."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TextIO

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import StateChange, WindowResult
from vospoof_companion.pipeline.events import (
    ClockAligned,
    Event,
    GpsLost,
    GpsRecovered,
    LatencyEstimated,
    Payload,
    ReferencesLearned,
    SpoofingCleared,
    SpoofingDeclared,
    VoDegraded,
    VoRecovered,
)

WINDOW_COLUMNS = [
    "keyframe",
    "center_time_unix_s",
    "start_time_unix_s",
    "end_time_unix_s",
    "lat",
    "lon",
    *MEASURES,
    *(f"flag_{m}" for m in MEASURES),
    "vo_ok",
    "judged",
    "reason",
    "sedcp_m",
    "unit_m",
    "unit_source",
    "fit_scale",
    "fit_rotation_deg",
    "course_offset_deg",
    "gps_span_m",
    "log_scale",
    "level_mismatch",
]


def _num(v: float | None, digits: int = 6) -> str:
    return "" if v is None else f"{v:.{digits}g}"


def window_row(w: WindowResult) -> list[str]:
    vo_ok = "0" if w.reason in ("no_vo", "vo_degraded") else "1"
    return [
        str(w.center_index),
        f"{w.center_time_s:.3f}",
        f"{w.start_time_s:.3f}",
        f"{w.end_time_s:.3f}",
        _num(w.lat_deg, 10),
        _num(w.lon_deg, 10),
        *(_num(w.measures.get(m)) for m in MEASURES),
        *(str(int(w.flags.get(m, False))) for m in MEASURES),
        vo_ok,
        str(int(w.judged)),
        w.reason,
        _num(w.sedcp_m),
        _num(w.unit_m),
        w.unit_source,
        _num(w.fit_scale),
        _num(w.fit_rotation_deg),
        _num(w.course_offset_deg),
        _num(w.gps_span_m),
        _num(w.log_scale),
        _num(w.level_mismatch),
    ]


class WindowsCsv:
    def __init__(self, path: Path) -> None:
        self._f: TextIO = path.open("w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(WINDOW_COLUMNS)

    def write(self, windows: Iterable[WindowResult]) -> None:
        for w in windows:
            self._w.writerow(window_row(w))

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class EventsJsonl:
    def __init__(self, path: Path) -> None:
        self._f: TextIO = path.open("w")

    def write(self, events: Iterable[Event]) -> None:
        for e in events:
            self._f.write(json.dumps(event_json(e)) + "\n")

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def event_json(e: Event) -> dict[str, Any]:
    """One line of events.jsonl: the event's type, time and place, then its payload's fields."""
    return {
        "type": e.type,
        "time_unix_s": round(e.time_s, 3),
        "lat": e.lat_deg,
        "lon": e.lon_deg,
        **_payload_json(e.payload),
    }


def _payload_json(p: Payload) -> dict[str, Any]:
    if isinstance(p, SpoofingDeclared):
        c = p.change
        return {
            **_change_json(c),
            "onset_time_unix_s": c.onset_time_s,
            "onset_lat": c.onset_lat_deg,
            "onset_lon": c.onset_lon_deg,
            "onset_index": c.onset_index,
            "immediate": c.immediate,
            "values": {m: round(v, 6) for m, v in p.values.items()},
        }
    if isinstance(p, SpoofingCleared):
        return _change_json(p.change)
    if isinstance(p, (VoDegraded, GpsLost)):
        return {"reason": p.reason}
    if isinstance(p, VoRecovered):
        return {"after": p.after}
    if isinstance(p, GpsRecovered):
        return {"fix_type": p.fix_type}
    if isinstance(p, LatencyEstimated):
        return {
            "latency_s": round(p.latency_s, 3),
            "configured_s": p.configured_s,
            "observable": p.observable,
            "sedcp_per_point_m": round(p.sedcp_per_point_m, 3),
            "at_configured_m": round(p.at_configured_m, 3),
            "windows": p.windows,
        }
    if isinstance(p, ClockAligned):
        return {
            "offset_s": round(p.offset_s, 4),
            "source": p.source,
            "observable": p.observable,
            "turn_deg": round(p.turn_deg, 1),
            "residual_deg": round(p.residual_deg, 3),
            "why": p.why,
        }
    assert isinstance(p, ReferencesLearned)
    return {k: round(v, 6) for k, v in p.references.items()}


def _change_json(c: StateChange) -> dict[str, Any]:
    return {
        "center_index": c.center_index,
        "center_time_unix_s": round(c.time_s, 3),
        "votes": c.votes,
        "of": c.of,
        "measures": list(c.measures),
        # which measure fired and by how much: value, threshold, and their ratio
        "fired": {
            m: {"value": round(v, 6), "threshold": thr, "ratio": round(v / thr, 3) if thr else None}
            for m, (v, thr) in c.fired.items()
        },
    }
