"""The true track a synthetic camera follows in replay: SIMSTATE when the tlog has it (ArduPilot SITL
logs it at the vehicle's real position and attitude), else a truth.csv, else the tlog's own GPS track
(a camera that sees what GPS says: a clean flight must then raise no alarm)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from vospoof_companion.camera.frames import FrameSourceError
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.pipeline.telemetry import Series, interpolate_attitude
from vospoof_companion.replay.log_data import LogData
from vospoof_companion.sim.motion import Motion, TruthSample


def read_truth_csv(path: str | Path) -> tuple[list[TruthSample], list[float]]:
    """truth.csv as the simulator writes it: time_unix_s,lat,lon,agl_m,yaw_deg,roll_deg,pitch_deg."""
    p = Path(path)
    try:
        rows = list(csv.DictReader(p.read_text().splitlines()))
    except OSError as e:
        raise FrameSourceError(f"{p}: cannot read: {e.strerror or e}") from e
    need = {"time_unix_s", "lat", "lon", "agl_m", "yaw_deg", "roll_deg", "pitch_deg"}
    if not rows or not need <= set(rows[0]):
        raise FrameSourceError(f"{p}: expected columns {', '.join(sorted(need))}")
    samples, agl = [], []
    for i, r in enumerate(rows, start=2):
        try:
            samples.append(
                TruthSample(
                    float(r["time_unix_s"]),
                    float(r["lat"]),
                    float(r["lon"]),
                    float(r["roll_deg"]),
                    float(r["pitch_deg"]),
                    float(r["yaw_deg"]),
                )
            )
            agl.append(float(r["agl_m"]))
        except ValueError as e:
            raise FrameSourceError(f"{p}:{i}: not a number: {e}") from e
    return samples, agl


def truth_motion(data: LogData, truth_csv: str | Path | None = None) -> tuple[Motion, str]:
    """The motion to render, and where it came from ("simstate", "truth.csv", "gps")."""
    if data.simstate:
        samples, source = data.simstate, "simstate"
        agl = _agl_at([s.time_s for s in samples], data)
    elif truth_csv is not None:
        samples, agl_list = read_truth_csv(truth_csv)
        agl, source = np.array(agl_list), "truth.csv"
    else:
        att: Series = Series(1e9)
        for _, sample in data.attitude:
            att.add(sample)
        samples = []
        for g in data.fixes_3d:
            a = interpolate_attitude(att, g.time_s, 1.0)
            samples.append(
                TruthSample(
                    g.time_s,
                    g.lat_deg,
                    g.lon_deg,
                    a.roll_deg if a else 0.0,
                    a.pitch_deg if a else 0.0,
                    a.yaw_deg if a else 0.0,
                )
            )
        agl, source = _agl_at([s.time_s for s in samples], data), "gps"
    if len(samples) < 2:
        raise FrameSourceError(f"{data.path}: no track to render the synthetic camera along ({source})")
    order = np.argsort([s.time_s for s in samples], kind="stable")
    samples = [samples[i] for i in order]
    agl = np.asarray(agl)[order]
    t = np.array([s.time_s for s in samples])
    keep = np.concatenate(([True], np.diff(t) > 0))
    samples = [s for s, k in zip(samples, keep, strict=True) if k]
    agl = agl[keep]
    plane = LocalTangentPlane(samples[0].lat_deg, samples[0].lon_deg)
    en = plane.to_en([s.lat_deg for s in samples], [s.lon_deg for s in samples])
    yaw = np.degrees(np.unwrap(np.radians([s.yaw_deg for s in samples])))
    return Motion(
        np.array([s.time_s for s in samples]),
        en[:, 0],
        en[:, 1],
        agl,
        yaw,
        np.array([s.roll_deg for s in samples]),
        np.array([s.pitch_deg for s in samples]),
    ), source


def _agl_at(times: list[float], data: LogData) -> np.ndarray:
    """Height above ground from the log's relative altitude (baro), at the given times."""
    if not data.altitude:
        return np.zeros(len(times))
    at = np.array([a.time_s for _, a in data.altitude])
    h = np.array([a.agl_m for _, a in data.altitude])
    order = np.argsort(at, kind="stable")
    return np.interp(times, at[order], h[order])
