"""What replay writes: windows.csv (one row per window) and events.jsonl (one event per line).

Each column and each event key is described here, beside the code that writes it, and docs/replay.md's
tables are generated from these descriptions, so the docs cannot drift from the files:
`python -m vospoof_companion.outputs.files --doc docs/replay.md` rewrites them (tests/test_docs.py
fails when they differ).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import StateChange, WindowResult
from vospoof_companion.mavlink.messages import spoofing_state_name
from vospoof_companion.pipeline.events import (
    CameraMirrored,
    ClockAligned,
    Event,
    GpsLost,
    GpsRecovered,
    HeadingFault,
    InputSkipped,
    LatencyEstimated,
    Payload,
    ReceiverSpoofing,
    ReferencesLearned,
    ReferencesNotLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
    VoRecovered,
    assert_never,
)

# What each measure's column holds (docs/replay.md's tables are generated from these descriptions)
MEASURE_TEXT = {
    "sedcp": "SEDCP (Eq. 7): the summed distance between the fitted GPS and the camera trajectories, in "
    "units of the first VO step (`detector.units`); empty when not judged",
    "hod_ad": "HOD_AD (Eq. 13): the angle between the GPS and camera HODs over pi, in [0, 0.5]; empty when "
    "not judged",
    "hod_td": "HOD_TD (Eq. 14): the taxicab distance between the GPS and camera HODs; empty when not judged",
    "course": "|course_offset_deg - its reference| x the span weight, degrees; empty where course is not "
    "judged (a turn, a short span, no compass yaw, too few windows yet)",
    "course_cusum": "the CUSUM of how far the GPS track departs across the camera's, metres; empty where "
    "course is not judged",
    "speed": "|log_scale - its reference| x the span weight; empty where speed is not judged (no height, "
    "ground not level, a short span, too few windows yet)",
    "speed_cusum": "the CUSUM of how much longer the GPS track is than the camera's, metres; empty where "
    "speed is not judged",
    "turn": "|turn_excess_deg| x the span weight, degrees; empty where turn is not judged (no turning "
    "pair, or the camera-to-GPS time offset not known to within `detector.turn.max_timing_s`)",
    "turn_cusum": "the CUSUM of how far the GPS track's turns depart sideways from the camera's, metres, "
    "each pair of steps once; empty where turn is not judged",
}
METRIC_FLOOR = ("sedcp", "hod_td")  # these flag only above detector.distance_floor_m per point too


def _flag_text(m: str) -> str:
    floor = (
        " and the mean deviation per point exceeded `detector.distance_floor_m` (times the fit's lever: The"
        " metric floor)"
        if m in METRIC_FLOOR
        else ""
    )
    return f"1 when {m} exceeded its threshold{floor}, else 0"


def _num(v: float | None, digits: int = 6) -> str:
    return "" if v is None else f"{v:.{digits}g}"


@dataclass(frozen=True)
class WindowColumn:
    """One column of windows.csv: its name, what it holds (docs/replay.md), and how it is written."""

    name: str
    text: str
    get: Callable[[WindowResult], str]


def _measure(m: str) -> WindowColumn:
    return WindowColumn(m, MEASURE_TEXT[m], lambda w: _num(w.measures.get(m)))


def _flag(m: str) -> WindowColumn:
    return WindowColumn(f"flag_{m}", _flag_text(m), lambda w: str(int(w.flags.get(m, False))))


# windows.csv, one row per window, in the order written: each column is one row of this table
WINDOW_TABLE: tuple[WindowColumn, ...] = (
    WindowColumn("keyframe", "the index of the window's centre keyframe", lambda w: str(w.center_index)),
    WindowColumn(
        "center_time_unix_s", "the centre keyframe's time, Unix seconds", lambda w: f"{w.center_time_s:.3f}"
    ),
    WindowColumn(
        "start_time_unix_s", "the window's first keyframe's time", lambda w: f"{w.start_time_s:.3f}"
    ),
    WindowColumn(
        "end_time_unix_s",
        "the window's last keyframe's time: when the window could be judged",
        lambda w: f"{w.end_time_s:.3f}",
    ),
    WindowColumn(
        "lat",
        "the centre keyframe's GPS latitude, degrees (the position flagged as fake)",
        lambda w: _num(w.lat_deg, 10),
    ),
    WindowColumn("lon", "the centre keyframe's GPS longitude, degrees", lambda w: _num(w.lon_deg, 10)),
    *(_measure(m) for m in MEASURES),
    *(_flag(m) for m in MEASURES),
    WindowColumn(
        "vo_ok",
        "0 when a VO step in the window is missing or degraded, else 1",
        lambda w: "0" if w.reason in ("no_vo", "vo_degraded") else "1",
    ),
    WindowColumn(
        "judged",
        "1 when the window was judged, 0 when not (no measures, never flagged)",
        lambda w: str(int(w.judged)),
    ),
    WindowColumn(
        "reason", "why the window was not judged (`docs/method.md`), empty when judged", lambda w: w.reason
    ),
    WindowColumn("sedcp_m", "SEDCP in metres: sedcp x unit_m", lambda w: _num(w.sedcp_m)),
    WindowColumn(
        "unit_m",
        "metres per distance unit (the window's first VO step, or its mean step: `detector.units`)",
        lambda w: _num(w.unit_m),
    ),
    WindowColumn(
        "unit_source",
        "where unit_m comes from: altitude (the height above ground) or gps (the fit's scale)",
        lambda w: w.unit_source,
    ),
    WindowColumn(
        "fit_scale",
        "the scale of the conformal fit of the GPS trajectory onto the camera's (units per metre)",
        lambda w: _num(w.fit_scale),
    ),
    WindowColumn(
        "fit_rotation_deg",
        "the rotation of that fit, degrees counter-clockwise",
        lambda w: _num(w.fit_rotation_deg),
    ),
    WindowColumn(
        "course_offset_deg",
        "the angle from the GPS course to the camera's, north-referenced by the compass yaw (ATTITUDE), "
        "degrees clockwise: about constant while GPS is genuine, turned by a redirection while it lasts",
        lambda w: _num(w.course_offset_deg),
    ),
    WindowColumn(
        "gps_span_m",
        "the GPS distance between the window's first and last fixes, metres",
        lambda w: _num(w.gps_span_m),
    ),
    WindowColumn(
        "turn_excess_deg",
        "how much more the GPS track turned than the camera's per step, in each turn's direction, "
        "degrees (length-weighted over the window's turning pairs): about 0 while GPS is genuine",
        lambda w: _num(w.turn_excess_deg),
    ),
    WindowColumn(
        "turn_span_m",
        "the GPS length of the window's pairs judged for turn, metres",
        lambda w: _num(w.turn_span_m),
    ),
    WindowColumn(
        "log_scale",
        "log(GPS distance / VO distance in metres): about 0 while GPS is genuine",
        lambda w: _num(w.log_scale),
    ),
    WindowColumn(
        "level_mismatch",
        "VO's log height ratio across the window less the altitude's: 0 over level ground",
        lambda w: _num(w.level_mismatch),
    ),
)
WINDOW_COLUMNS = [c.name for c in WINDOW_TABLE]

# events.jsonl, one event per line: the keys every event has, then each type's own (event_json writes
# exactly these; a test holds them together)
EVENT_COMMON_FIELDS: tuple[tuple[str, str], ...] = (
    ("type", "the event type, one of those below"),
    ("time_unix_s", "when it became known, Unix seconds (data time, on the time base above)"),
    ("lat", "the GPS latitude then, degrees (null without a fix)"),
    ("lon", "the GPS longitude then, degrees"),
)
_CHANGE_FIELDS: tuple[tuple[str, str], ...] = (
    ("center_index", "the centre keyframe of the window that declared or cleared"),
    ("center_time_unix_s", "that window's centre time"),
    ("votes", "voting windows among the last ones judged (0 on a clear)"),
    ("of", "how many judged windows were counted"),
    ("measures", "the declaring measures that flagged that window"),
    ("fired", "for each of them: value, threshold and their ratio"),
)
# type -> (when, its own keys)
EVENT_FIELDS: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    SpoofingDeclared.kind: (
        "ceil(k/2) of the last k judged windows voted, or a sequential test (CUSUM) fired",
        (
            *_CHANGE_FIELDS,
            (
                "onset_time_unix_s",
                "when spoofing began: the declaring CUSUM's change point (declared by votes: that of the "
                "CUSUM beside the voting measures), else the first voting window's",
            ),
            ("onset_lat", "the GPS latitude of the last fix before it: where spoofing began"),
            ("onset_lon", "its GPS longitude"),
            ("onset_index", "its keyframe"),
            (
                "onset_source",
                "cusum: the CUSUM's change point (fitted to its recent windows); votes: the first voter",
            ),
            (
                "onset_earliest_unix_s",
                "the earliest the onset can be (the change point's lower bound, or the voter's start)",
            ),
            ("immediate", "true when a sequential test declared before the votes were in"),
            ("values", "every measure of the window that declared: measure -> value"),
        ),
    ),
    SpoofingCleared.kind: (
        "`detector.declare.clear_after` (0: k) clean judged windows in a row, the declaring CUSUMs at 0",
        _CHANGE_FIELDS,
    ),
    VoDegraded.kind: (
        "VO's steps stop being trustworthy",
        (("reason", "why: no_attitude, too_few_features, tracking_lost, frozen, dark, textureless, ..."),),
    ),
    VoRecovered.kind: ("good frames again", (("after", "the problem it recovered from"),)),
    GpsLost.kind: ("no 3D fix for `gps.lost_after_s`", (("reason", "for how long there was no 3D fix"),)),
    GpsRecovered.kind: ("a 3D fix after a loss", (("fix_type", "GPS_RAW_INT.fix_type of that fix"),)),
    HeadingFault.kind: (
        "the compass's yaw changed between two keyframes by more than the camera turned (10+ degrees)",
        (
            ("step_deg", "the change the camera did not see; later headings are corrected by it"),
            ("compass_deg", "the compass's yaw change between the keyframes"),
            ("camera_deg", "the camera's own rotation between them"),
        ),
    ),
    LatencyEstimated.kind: (
        "the trusted period gave (or could not give) a GPS latency",
        (
            ("latency_s", "the GPS latency in use from then on, seconds"),
            ("configured_s", "`gps.latency_s`"),
            ("observable", "false when the flight so far could not tell (the configured latency stays)"),
            ("uncertainty_s", "how far off latency_s may be, from the cost curve; null when not observable"),
            ("sedcp_per_point_m", "the mean GPS-to-camera deviation per point at latency_s, metres"),
            ("at_configured_m", "the same at the configured latency"),
            ("windows", "windows of the trusted period it was judged on"),
            ("method", "course: the GPS course against ATTITUDE yaw; sedcp: the trusted windows re-judged"),
            ("why", "why the course could not tell it (empty when it did)"),
        ),
    ),
    ClockAligned.kind: (
        "replay aligned the camera clock to the telemetry's (first in the file); or the daemon estimated it",
        (
            ("offset_s", "seconds added to the frame times: the camera's clock onto the telemetry's"),
            (
                "source",
                "estimated (rotation against ATTITUDE yaw), estimated from the sway (a strapdown camera's "
                "image shifts against ATTITUDE roll and pitch: docs/beyond.md, Time), configured, or "
                "recorded (a run directory)",
            ),
            ("observable", "false when it could not be estimated (then offset_s is 0): see why"),
            ("turn_deg", "how much the camera turned over the frames it was estimated on (0 from the sway)"),
            (
                "residual_deg",
                "RMS heading disagreement at offset_s, degrees (from the sway: the image jitter the tilt "
                "leaves unexplained, in degrees of tilt)",
            ),
            ("why", "why it could not be estimated, or what overrides it; empty otherwise"),
            (
                "uncertainty_s",
                "how far off offset_s may be: 0 configured, from the cost curve when estimated; null unknown",
            ),
        ),
    ),
    ReferencesLearned.kind: (
        "the trusted period fixed a course or speed reference (one key each, those just learned)",
        (
            ("course_offset_deg", "the GPS-to-camera course offset while GPS is genuine, degrees"),
            ("speed_log_scale", "log(GPS distance / VO distance) while GPS is genuine"),
        ),
    ),
    ReferencesNotLearned.kind: (
        "the trusted period ended without a course or speed reference (one key each: why not)",
        (
            ("course_offset_deg", "why no course reference: e.g. too few straight, steady windows"),
            ("speed_log_scale", "why no speed reference: e.g. no height above ground"),
        ),
    ),
    ReceiverSpoofing.kind: (
        "a GNSS receiver's own spoofing_state (GNSS_INTEGRITY) changed, or was first reported",
        (
            ("receiver", "GNSS_INTEGRITY.id: which receiver"),
            ("state", "its spoofing_state now: UNKNOWN, NOT_SPOOFED, MITIGATED or DETECTED"),
            ("was", "its previous state; null on its first report (GNSS_INTEGRITY is there at all)"),
        ),
    ),
    TurnCheck.kind: (
        "at the first keyframe, and whenever turns start or stop being judged",
        (
            (
                "on",
                "true: turns are judged from here on (the camera-to-GPS time offset is known to `max_s`); "
                "false: not every turn is (see `steady_pairs`)",
            ),
            ("bound_s", "the offset's uncertainty, the camera clock's plus the GPS latency's; null: unknown"),
            ("camera_clock_s", "the camera clock's part; null: not known"),
            (
                "gps_latency_s",
                "the GPS latency's part: 0 configured, from the course's cost curve, or else the latency "
                "estimator's search range (its farther end from the latency applied)",
            ),
            ("max_s", "`detector.turn.max_timing_s`: the bound turns need"),
            ("why", "why turns are not judged; empty when on"),
            (
                "steady_pairs",
                "true (with `on` false): the turn CUSUM still judges the pairs of steady turns, whose "
                "excess the bound cannot move (`detector.turn.max_timing_share`); false: no turn is judged",
            ),
        ),
    ),
    CameraMirrored.kind: (
        "the image turned with the compass, not against it, over the first 20+ degrees of turns: it is "
        "mirrored (a flip setting, a mirror), and no window is judged from here on",
        (
            ("image_deg", "the image's rotation over those turns, counter-clockwise degrees"),
            ("compass_deg", "ATTITUDE yaw's change over them, clockwise degrees"),
        ),
    ),
    InputSkipped.kind: (
        "a run directory's file was skipped, or cut at a torn last row, when the replay reached it",
        (
            ("file", "its name in the run directory (video-NNNN.avi, video-NNNN.times.csv)"),
            (
                "why",
                "what was skipped and why: the whole segment, a torn last row, frames that do not decode",
            ),
        ),
    ),
}


def window_row(w: WindowResult) -> list[str]:
    return [c.get(w) for c in WINDOW_TABLE]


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
    """A payload's fields as events.jsonl writes them; every type is listed (mypy: `assert_never`)."""
    match p:
        case SpoofingDeclared():
            c = p.change
            return {
                **_change_json(c),
                "onset_time_unix_s": c.onset_time_s,
                "onset_lat": c.onset_lat_deg,
                "onset_lon": c.onset_lon_deg,
                "onset_index": c.onset_index,
                "onset_source": c.onset_source,
                "onset_earliest_unix_s": c.onset_earliest_s,
                "immediate": c.immediate,
                "values": {m: round(v, 6) for m, v in p.values.items()},
            }
        case SpoofingCleared():
            return _change_json(p.change)
        case VoDegraded() | GpsLost():
            return {"reason": p.reason}
        case VoRecovered():
            return {"after": p.after}
        case GpsRecovered():
            return {"fix_type": p.fix_type}
        case HeadingFault():
            return {
                "step_deg": round(p.step_deg, 2),
                "compass_deg": round(p.compass_deg, 2),
                "camera_deg": round(p.camera_deg, 2),
            }
        case LatencyEstimated():
            return {
                "latency_s": round(p.latency_s, 3),
                "configured_s": p.configured_s,
                "observable": p.observable,
                "uncertainty_s": _finite(p.uncertainty_s, 4),
                "sedcp_per_point_m": round(p.sedcp_per_point_m, 3),
                "at_configured_m": round(p.at_configured_m, 3),
                "windows": p.windows,
                "method": p.method,
                "why": p.why,
            }
        case ReceiverSpoofing():
            was = None if p.was is None else spoofing_state_name(p.was)
            return {"receiver": p.receiver, "state": spoofing_state_name(p.state), "was": was}
        case ClockAligned():
            return {
                "offset_s": round(p.offset_s, 4),
                "source": p.source,
                "observable": p.observable,
                "turn_deg": round(p.turn_deg, 1),
                "residual_deg": round(p.residual_deg, 3),
                "why": p.why,
                "uncertainty_s": _finite(p.uncertainty_s, 4),
            }
        case TurnCheck():
            return {
                "on": p.on,
                "bound_s": _finite(p.bound_s, 4),
                "camera_clock_s": _finite(p.camera_clock_s, 4),
                "gps_latency_s": _finite(p.gps_latency_s, 4),
                "max_s": p.max_s,
                "why": p.why,
                "steady_pairs": p.steady_pairs,
            }
        case CameraMirrored():
            return {"image_deg": round(p.image_deg, 1), "compass_deg": round(p.compass_deg, 1)}
        case InputSkipped():
            return {"file": p.file, "why": p.why}
        case ReferencesNotLearned():
            return dict(p.reasons)
        case ReferencesLearned():
            return {k: round(v, 6) for k, v in p.references.items()}
        case _:
            assert_never(p)


def _finite(v: float | None, digits: int) -> float | None:
    """JSON has no nan or inf: null for a value that is not known."""
    return None if v is None or not math.isfinite(v) else round(v, digits)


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


GENERATED_END = "<!-- end generated -->"


def _table(header: tuple[str, ...], rows: Iterable[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def doc_blocks() -> dict[str, str]:
    """The tables of docs/replay.md made from the code: marker name -> Markdown."""
    windows = _table(("column", "what it holds"), ((f"`{c.name}`", c.text) for c in WINDOW_TABLE))
    rows = [("every event" if i == 0 else "", f"`{n}`", d) for i, (n, d) in enumerate(EVENT_COMMON_FIELDS)]
    for kind, (when, fields) in EVENT_FIELDS.items():
        rows.append((f"`{kind}`", "", f"*when* {when}"))
        rows += [("", f"`{n}`", d) for n, d in fields]
    events = _table(("type", "key", "what it holds"), rows)
    return {"windows.csv": windows, "events.jsonl": events}


def render_doc(text: str) -> str:
    """`text` with each `<!-- generated: NAME -->` ... `<!-- end generated -->` block made anew."""
    for name, block in doc_blocks().items():
        start = f"<!-- generated: {name} -->"
        if start not in text:
            raise ValueError(f"no {start} marker")
        head, rest = text.split(start, 1)
        if GENERATED_END not in rest:
            raise ValueError(f"{start} has no {GENERATED_END}")
        tail = rest.split(GENERATED_END, 1)[1]
        text = f"{head}{start}\n{block}\n{GENERATED_END}{tail}"
    return text


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m vospoof_companion.outputs.files",
        description="Regenerate the windows.csv and events.jsonl tables of docs/replay.md from the code.",
    )
    ap.add_argument("--doc", default="docs/replay.md", type=Path, help="the file to rewrite in place")
    args = ap.parse_args(argv)
    text = args.doc.read_text()
    new = render_doc(text)
    if new != text:
        args.doc.write_text(new)
    print(f"{args.doc}: {'updated' if new != text else 'already current'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
