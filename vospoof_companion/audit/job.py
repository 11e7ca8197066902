"""One flight of the audit: its config resolved, its inputs hashed, `replay` run, the result as a row.

`judge_flight` is what every runner executes (in this process, a pool's worker or a Dask worker): it
takes and returns plain picklable dataclasses, reads and writes only files, and never raises for a bad
flight; the flight becomes a row with the reason. The replay is the `replay` command's own function, so a
flight audited is judged exactly as `vospoof-companion replay` would judge it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vospoof_companion import __version__
from vospoof_companion.audit.discovery import FlightInputs
from vospoof_companion.audit.table import Declaration, FlightRow, MeasurePeak
from vospoof_companion.camera.frames import FrameSourceError
from vospoof_companion.config.build import settings
from vospoof_companion.config.loader import Config, ConfigError, load_config, load_layers
from vospoof_companion.detection.params import MEASURES
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.mavlink.timebase import plausible_unix
from vospoof_companion.pipeline.events import LatencyEstimated
from vospoof_companion.replay.log_data import LogData
from vospoof_companion.replay.replay import ReplayResult, replay

log = logging.getLogger(__name__)

ROW_FILE = "audit.json"  # in the flight's output folder: its row and the hash it was judged with
OUTPUTS = ("windows.csv", "events.jsonl", "report.png", "track.png", ROW_FILE)
# the flight's problems that are facts about its data, not about this run: a re-run gives the same row
EXPECTED_ERRORS = (FileNotFoundError, FrameSourceError, ConfigError, ValueError, OSError, EOFError)


@dataclass(frozen=True)
class FlightJob:
    flight: FlightInputs
    out_dir: Path  # the audit's --out; the flight's outputs go to out_dir / flight_id
    config: Path | None = None  # the audit's --config, over the flight's own config
    overrides: tuple[tuple[str, Any], ...] = ()  # --set key=value, over both
    plots: bool = True
    time_limit_s: float = 3600.0  # a local worker stops a flight that takes longer (a FIFO among its files)

    @property
    def key(self) -> str:
        return self.flight.flight_id

    def run(self) -> JobResult:
        return judge_flight(self)

    def failed(self, reason: str, ran: bool) -> JobResult:
        """The flight's row when its worker was lost or it ran out of time: the reason, nothing judged."""
        f = self.flight
        return JobResult(FlightRow(f.flight_id, str(f.tlog), error=reason), replayed=ran)


@dataclass(frozen=True)
class JobResult:
    row: FlightRow
    replayed: bool = False  # replay ran in this audit
    reused: bool = False  # the row of an earlier run with the same input hash was taken instead


def judge_flight(job: FlightJob) -> JobResult:
    f = job.flight
    folder = job.out_dir / f.flight_id
    if f.problem:
        return JobResult(FlightRow(f.flight_id, str(f.tlog), error=f.problem))
    try:
        cfg = resolved_config(job)
        built = settings(cfg, _source(job))  # every part checked before the replay starts
        digest = input_hash(f, cfg, job.plots)
    except (ConfigError, OSError) as e:
        return JobResult(FlightRow(f.flight_id, str(f.tlog), error=f"config: {e}"))
    earlier = _earlier_row(folder, digest)
    if earlier is not None:
        # the same bytes, perhaps moved: the row names where the tlog is now
        return JobResult(dataclasses.replace(earlier, tlog=str(f.tlog)), reused=True)
    for name in OUTPUTS:
        (folder / name).unlink(missing_ok=True)
    keep = True
    try:
        r = replay(
            f.tlog,
            built,
            folder,
            video=f.video,
            frame_times=f.frame_times,
            show_progress=False,
            plots=job.plots,
        )
        row = flight_row(f, r, job.out_dir)
    except EXPECTED_ERRORS as e:
        row = FlightRow(f.flight_id, str(f.tlog), error=_reason(e))
    except Exception as e:  # one bad flight never stops the audit
        log.exception("%s: replay failed", f.flight_id)
        row, keep = FlightRow(f.flight_id, str(f.tlog), error=f"replay failed: {_reason(e)}"), False
    row = dataclasses.replace(row, input_hash=digest)
    if keep:  # an unexpected failure is retried next time (it may be this machine, not the flight)
        _save_row(folder, row)
    return JobResult(row, replayed=True)


def resolved_config(job: FlightJob) -> Config:
    """Defaults <- the flight's config (its camera) <- the audit's --config <- --set."""
    cfg = load_config(job.flight.config)
    load_layers(cfg, job.config, dict(job.overrides))
    settings(cfg, _source(job), link=False)  # every part checked before the replay starts
    return cfg


def _source(job: FlightJob) -> str:
    """What replay's messages name as the config."""
    return str(job.config or job.flight.config or "defaults")


def input_hash(f: FlightInputs, cfg: Config, plots: bool = True) -> str:
    """sha256 of the code's version, the resolved config, whether plots are drawn, and every input file's
    name and bytes (the tlog, the video and its frame times; all of a run directory's)."""
    h = hashlib.sha256()
    h.update(f"vospoof-companion {__version__} plots={plots}\n".encode())
    h.update(json.dumps(cfg, sort_keys=True, default=str).encode())
    for p in f.inputs:
        h.update(f"\n{p.name}\n".encode())
        with p.open("rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
    return h.hexdigest()


def flight_row(f: FlightInputs, r: ReplayResult, out_dir: Path) -> FlightRow:
    """The replay reduced to the audit's row: what a fleet operator reads first."""
    d = r.data
    times = [t for t, _ in d.gps] or [t for t, _ in d.attitude]
    base = FlightRow(
        f.flight_id,
        str(f.tlog),
        vehicle=_vehicle(d),
        start_unix_s=min(times) if times else None,
        duration_s=(max(times) - min(times)) if times else None,
        distance_m=_track_length(d),
        time_base=d.timebase.source,
    )
    if base.start_unix_s is not None and not (
        plausible_unix(base.start_unix_s) and plausible_unix(base.start_unix_s + (base.duration_s or 0.0))
    ):
        return dataclasses.replace(
            base,
            error=f"implausible time stamps: GPS from {base.start_unix_s!r} for {base.duration_s!r} s",
        )
    if r.status == "nothing_judged":  # replay's own verdict: windows, none judgeable, and why
        return dataclasses.replace(base, windows=len(r.windows), judged_share=0.0, error=r.message)
    if r.status != "ok":
        return dataclasses.replace(base, error=r.message)
    judged = [w for w in r.windows if w.judged]
    thresholds = r.settings.detector.thresholds
    clock = r.clock.payload if r.clock is not None else None
    plotted = (out_dir / f.flight_id / "report.png").is_file()
    return dataclasses.replace(
        base,
        windows=len(r.windows),
        judged_share=len(judged) / len(r.windows),
        declarations=tuple(
            Declaration(c.time_s, c.lat_deg, c.lon_deg, c.measures)
            for c in (e.payload.change for e in r.declarations)
        ),
        peaks=tuple(
            MeasurePeak(
                m, max((w.measures[m] for w in judged if m in w.measures), default=None), thresholds.get(m)
            )
            for m in MEASURES
        ),
        vo_degraded_share=r.vo_degraded_frames / r.frames if r.frames else None,
        gps_latency_s=r.gps_latency_s,
        gps_latency_estimated=any(
            isinstance(e.payload, LatencyEstimated) and e.payload.observable for e in r.events
        ),
        clock_offset_s=clock.offset_s if clock is not None and clock.observable else None,
        clock_offset=("" if clock is None else clock.source if clock.observable else f"unknown: {clock.why}"),
        report_png=f"{f.flight_id}/report.png" if plotted else "",
        track_png=f"{f.flight_id}/track.png" if plotted else "",
    )


def _vehicle(d: LogData) -> str:
    from pymavlink.dialects.v20 import ardupilotmega as mav

    v = d.vehicle
    if v is None:
        return ""
    kind = mav.enums["MAV_TYPE"].get(v.mav_type)
    name = kind.name.removeprefix("MAV_TYPE_").lower() if kind is not None else f"type {v.mav_type}"
    return f"system {v.system_id} ({name})"


def _track_length(d: LogData) -> float | None:
    fixes = d.fixes_3d
    if len(fixes) < 2:
        return None
    plane = LocalTangentPlane(fixes[0].lat_deg, fixes[0].lon_deg)
    en = plane.to_en([g.lat_deg for g in fixes], [g.lon_deg for g in fixes])
    steps = en[1:] - en[:-1]
    return float(sum(math.hypot(float(e), float(n)) for e, n in steps))


def _earlier_row(folder: Path, digest: str) -> FlightRow | None:
    try:
        saved = json.loads((folder / ROW_FILE).read_text())
        row = FlightRow.from_json(saved)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return row if row.input_hash == digest else None


def _save_row(folder: Path, row: FlightRow) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / (ROW_FILE + ".tmp")
    tmp.write_text(json.dumps(row.to_json(), indent=1))
    tmp.replace(folder / ROW_FILE)


def _reason(e: BaseException) -> str:
    return str(e) or type(e).__name__
