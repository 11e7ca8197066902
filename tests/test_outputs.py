"""windows.csv: each column holds its own field (two values swapped fail here, not only a count)."""

from __future__ import annotations

import csv

from vospoof_companion.detection.params import MEASURES
from vospoof_companion.detection.types import WindowResult
from vospoof_companion.outputs.files import WINDOW_COLUMNS, WindowsCsv


def test_each_windows_csv_column_holds_its_own_field(tmp_path):
    # every field a value of its own, so a column written from another field cannot match
    measures = {m: 0.1 * (i + 1) for i, m in enumerate(MEASURES)}
    flags = {m: i % 2 == 0 for i, m in enumerate(MEASURES)}
    w = WindowResult(
        7,
        101.5,
        100.25,
        102.75,
        47.123456789,
        8.987654321,
        judged=True,
        reason="",
        measures=measures,
        flags=flags,
        sedcp_m=11.0,
        unit_m=12.0,
        unit_source="altitude",
        fit_scale=13.0,
        fit_rotation_deg=14.0,
        course_offset_deg=15.0,
        gps_span_m=16.0,
        turn_excess_deg=17.0,
        turn_span_m=18.0,
        log_scale=19.0,
        level_mismatch=20.0,
    )
    expected = {
        "keyframe": "7",
        "center_time_unix_s": "101.500",
        "start_time_unix_s": "100.250",
        "end_time_unix_s": "102.750",
        "lat": "47.12345679",
        "lon": "8.987654321",
        **{m: f"{0.1 * (i + 1):.6g}" for i, m in enumerate(MEASURES)},
        **{f"flag_{m}": "1" if i % 2 == 0 else "0" for i, m in enumerate(MEASURES)},
        "vo_ok": "1",
        "judged": "1",
        "reason": "",
        "sedcp_m": "11",
        "unit_m": "12",
        "unit_source": "altitude",
        "fit_scale": "13",
        "fit_rotation_deg": "14",
        "course_offset_deg": "15",
        "gps_span_m": "16",
        "turn_excess_deg": "17",
        "turn_span_m": "18",
        "log_scale": "19",
        "level_mismatch": "20",
    }
    path = tmp_path / "windows.csv"
    out = WindowsCsv(path)
    out.write([w, WindowResult(8, 1.0, 0.0, 2.0, None, None, judged=False, reason="vo_degraded")])
    out.close()
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == WINDOW_COLUMNS == list(expected)
    assert rows[0] == expected
    unjudged = rows[1]
    assert (unjudged["vo_ok"], unjudged["judged"], unjudged["reason"]) == ("0", "0", "vo_degraded")
    assert unjudged["lat"] == unjudged["sedcp"] == unjudged["fit_scale"] == ""
