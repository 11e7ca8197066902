"""What replay writes: windows.csv (one row per window) and events.jsonl (one event per line)."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import TextIO

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import WindowResult
from vospoof_companion.pipeline.events import Event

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

    def close(self) -> None:
        self._f.close()


class EventsJsonl:
    def __init__(self, path: Path) -> None:
        self._f: TextIO = path.open("w")

    def write(self, events: Iterable[Event]) -> None:
        for e in events:
            self._f.write(json.dumps(e.to_json()) + "\n")

    def close(self) -> None:
        self._f.close()
