"""The audit's table: one `FlightRow` per flight, its cells as text, audit.csv, and the order of rows.

Cells are formatted here once, with fixed precision, so that audit.csv and audit.html show the same text
and the same fleet gives byte-identical files whatever ran it (one process, a pool, a Dask cluster).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vospoof_companion.detection.params import MEASURES


@dataclass(frozen=True)
class Declaration:
    """Spoofing declared: the paper's time and place of spoofing (the declaring window's centre)."""

    time_unix_s: float
    lat_deg: float | None
    lon_deg: float | None
    measures: tuple[str, ...]


@dataclass(frozen=True)
class MeasurePeak:
    """The largest value a measure took over the judged windows, and the threshold it is judged by."""

    measure: str
    largest: float | None
    threshold: float | None


@dataclass(frozen=True)
class FlightRow:
    flight_id: str
    tlog: str
    error: str = ""  # why the flight could not be judged; "" when it was
    vehicle: str = ""
    start_unix_s: float | None = None
    duration_s: float | None = None
    distance_m: float | None = None  # GPS track length (3D fixes)
    windows: int = 0
    judged_share: float | None = None
    declarations: tuple[Declaration, ...] = ()
    peaks: tuple[MeasurePeak, ...] = ()
    vo_degraded_share: float | None = None  # frames VO could not use / frames
    gps_latency_s: float | None = None
    gps_latency_estimated: bool = False  # False: the configured latency stayed (not observable)
    clock_offset_s: float | None = None  # added to the camera's frame times to put them on the telemetry's
    clock_offset: str = ""  # how it is known: estimated, configured, recorded, or "unknown: why"
    time_base: str = ""  # the autopilot's: from SYSTEM_TIME, or from the tlog's reception times
    report_png: str = ""  # relative to the audit's --out; "" when not drawn
    track_png: str = ""
    input_hash: str = field(default="", compare=False)

    @property
    def declared(self) -> bool:
        return bool(self.declarations)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> FlightRow:
        d = dict(d)
        d["declarations"] = tuple(
            Declaration(x["time_unix_s"], x["lat_deg"], x["lon_deg"], tuple(x["measures"]))
            for x in d["declarations"]
        )
        d["peaks"] = tuple(MeasurePeak(**p) for p in d["peaks"])
        return cls(**d)


COLUMNS = (
    "flight",
    "vehicle",
    "start_utc",
    "duration_s",
    "distance_m",
    "windows",
    "judged_share",
    "declarations",
    "declared_at",
    *(f"{k}_{m}" for m in MEASURES for k in ("max", "threshold")),
    "vo_degraded_share",
    "gps_latency_s",
    "gps_latency",
    "clock_offset_s",
    "clock_offset",
    "time_base",
    "error",
    "tlog",
)


def cells(r: FlightRow) -> dict[str, str]:
    """The row as the text of its cells, keyed by `COLUMNS`."""
    c = {
        "flight": r.flight_id,
        "vehicle": r.vehicle,
        "start_utc": utc(r.start_unix_s),
        "duration_s": _num(r.duration_s, 1),
        "distance_m": _num(r.distance_m, 0),
        "windows": str(r.windows) if not r.error else "",
        "judged_share": _num(r.judged_share, 3),
        "declarations": str(len(r.declarations)) if not r.error else "",
        "declared_at": "; ".join(_declaration(d) for d in r.declarations),
        "vo_degraded_share": _num(r.vo_degraded_share, 3),
        "gps_latency_s": _num(r.gps_latency_s, 3),
        "gps_latency": ("estimated" if r.gps_latency_estimated else "configured") if not r.error else "",
        "clock_offset_s": _num(r.clock_offset_s, 3),
        "clock_offset": r.clock_offset,
        "time_base": r.time_base,
        "error": r.error,
        "tlog": r.tlog,
    }
    peaks = {p.measure: p for p in r.peaks}
    for m in MEASURES:
        p = peaks.get(m)
        c[f"max_{m}"] = _num(p.largest if p else None, 4)
        c[f"threshold_{m}"] = _num(p.threshold if p else None, 4)
    return c


def ordered(rows: list[FlightRow]) -> list[FlightRow]:
    """Flights with declarations first, then those that could not be judged, then the clean; by id."""
    return sorted(rows, key=lambda r: (0 if r.declared else 1 if r.error else 2, r.flight_id))


def write_csv(path: Path, rows: list[FlightRow]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in ordered(rows):
            w.writerow({k: not_a_formula(v) for k, v in cells(r).items()})
    tmp.replace(path)


FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def not_a_formula(cell: str) -> str:
    """A text cell a spreadsheet would run as a formula (a flight folder named `=HYPERLINK(...)`) gets
    a leading `'`; numbers, negative ones too, stay numbers."""
    if not cell.startswith(FORMULA_STARTS):
        return cell
    try:
        float(cell)
        return cell
    except ValueError:
        return "'" + cell


def utc(t: float | None) -> str:
    """ISO 8601 in UTC to a tenth of a second."""
    if t is None:
        return ""
    try:
        tenths = round(t * 10)
        stamp = datetime.datetime.fromtimestamp(tenths // 10, datetime.timezone.utc)
    except (OverflowError, ValueError, OSError):  # a crafted time: said, never the table's end
        return f"invalid time {t!r}"
    return f"{stamp:%Y-%m-%dT%H:%M:%S}.{tenths % 10}Z"


def _declaration(d: Declaration) -> str:
    place = "?" if d.lat_deg is None or d.lon_deg is None else f"{d.lat_deg:.6f} {d.lon_deg:.6f}"
    return f"{utc(d.time_unix_s)} at {place} ({'+'.join(d.measures)})"


def _num(v: float | None, digits: int) -> str:
    return "" if v is None else f"{v:.{digits}f}"
