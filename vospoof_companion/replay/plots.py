"""report.png (each measure against keyframe, its threshold, unjudged windows and declarations, as the
paper's Fig. 10 shows them) and track.png (the GPS track against the VO track on a map plane)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vospoof_companion.detection.params import PAPER_MEASURES
from vospoof_companion.detection.types import Keyframe, WindowResult
from vospoof_companion.geometry.conformal import fit_least_squares
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.pipeline.events import Event, SpoofingCleared, SpoofingDeclared

LABELS = {
    "sedcp": "SEDCP",
    "hod_ad": "HOD_AD",
    "hod_td": "HOD_TD",
    "course_cusum": "course CUSUM (m across)",
    "speed_cusum": "speed CUSUM (m)",
    "turn_cusum": "turn CUSUM (m)",
}


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def report_png(
    path: Path,
    windows: Sequence[WindowResult],
    events: Sequence[Event],
    thresholds: Mapping[str, float],
    title: str,
) -> None:
    plt = _pyplot()
    shown = [m for m in LABELS if m in PAPER_MEASURES or any(m in w.measures for w in windows)]
    fig, axes = plt.subplots(len(shown), 1, figsize=(10, 2.7 * len(shown)), sharex=True)
    idx = np.array([w.center_index for w in windows])
    for ax, m in zip(axes, shown, strict=True):
        vals = np.array([w.measures.get(m, np.nan) for w in windows], dtype=float)
        flagged = np.array([w.flags.get(m, False) for w in windows])
        ax.plot(idx, vals, "-", color="tab:blue", lw=1, label=LABELS[m])
        ax.plot(idx[flagged], vals[flagged], "o", color="tab:red", ms=3, label="flagged (fake position)")
        if m in thresholds:
            ax.axhline(thresholds[m], color="tab:orange", ls="--", lw=1, label=f"threshold {thresholds[m]:g}")
        for w in windows:
            if not w.judged:
                ax.axvspan(w.center_index - 0.5, w.center_index + 0.5, color="0.85", lw=0)
        _mark_declarations(ax, events)
        ax.set_ylabel(LABELS[m])
        ax.legend(loc="upper left", fontsize=7)
    axes[-1].set_xlabel("keyframe (window centre); grey: window not judged")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _mark_declarations(ax, events: Sequence[Event]) -> None:  # type: ignore[no-untyped-def]
    start = None
    for e in events:
        p = e.payload
        if isinstance(p, SpoofingDeclared):
            start = p.change.center_index
            ax.axvline(start, color="tab:red", lw=1.5)
        elif isinstance(p, SpoofingCleared) and start is not None:
            ax.axvspan(start, p.change.center_index, color="tab:red", alpha=0.08)
            start = None


def track_png(path: Path, keyframes: Sequence[Keyframe], events: Sequence[Event], title: str) -> None:
    """GPS positions at the keyframes, and the VO track chained from the steps in metres, each unbroken
    stretch aligned to GPS by a similarity over its first ten keyframes (VO has no north of its own)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8))
    fixes = [k for k in keyframes if k.gps is not None]
    if fixes:
        plane = LocalTangentPlane(fixes[0].gps.lat_deg, fixes[0].gps.lon_deg)  # type: ignore[union-attr]
        gps = {k.index: complex(*plane.to_en(k.gps.lat_deg, k.gps.lon_deg)) for k in fixes}  # type: ignore[union-attr]
        pts = np.array(list(gps.values()))
        ax.plot(pts.real, pts.imag, ".-", color="tab:orange", ms=3, lw=1, label="GPS (GPS_RAW_INT)")
        for seg_i, seg in enumerate(_vo_segments(keyframes)):
            common = [j for j, k in enumerate(seg[0]) if k in gps][:10]
            if len(common) < 3:
                continue
            src = np.array([seg[1][j] for j in common])
            dst = np.array([gps[seg[0][j]] for j in common])
            fit = fit_least_squares(src, dst, 1.0)
            if fit is None:
                continue
            vo = fit.apply(np.array(seg[1]))
            ax.plot(
                vo.real,
                vo.imag,
                ".-",
                color="tab:blue",
                ms=2,
                lw=1,
                label="camera (VO)" if seg_i == 0 else None,
            )
        for e in events:
            if e.type == "spoofing_declared" and e.lat_deg is not None and e.lon_deg is not None:
                p = plane.to_en(e.lat_deg, e.lon_deg)
                ax.plot(p[0], p[1], "X", color="tab:red", ms=12, label="spoofing declared")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _vo_segments(keyframes: Sequence[Keyframe]) -> list[tuple[list[int], list[complex]]]:
    """Chain steps into metric tracks (in the first keyframe's camera frame), cut at degraded steps."""
    segs: list[tuple[list[int], list[complex]]] = []
    cur: tuple[list[int], list[complex]] | None = None
    pos, frame = 0j, 1 + 0j
    for k in keyframes:
        s = k.step
        if s is None or s.quality.degraded or k.agl_m is None or cur is None:
            cur = ([k.index], [0j])
            segs.append(cur)
            pos, frame = 0j, 1 + 0j
            prev_agl = k.agl_m
            continue
        pos += frame * s.translation * (prev_agl or k.agl_m)
        frame *= np.exp(1j * s.rotation_rad)
        prev_agl = k.agl_m
        cur[0].append(k.index)
        cur[1].append(pos)
    return segs
