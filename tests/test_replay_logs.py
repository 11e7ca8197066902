"""Replays of recorded logs (the public ArduPilot/ArduSub logs and the SITL flights in ../shared), in place,
with the synthetic camera: clean ones silent, the SITL GPS jump declared, logs without a fix or a flight
saying so. Skipped where ../shared is absent."""

import json

import numpy as np
import pytest
from vospoof_companion.cli import main
from vospoof_companion.config import load_config
from vospoof_companion.replay.replay import replay

from shared_logs import SHARED, first_seconds, needs_shared

SMALL = {"camera.width": 320, "camera.height": 240}


def replay_shared(name, tmp_path, tlog=None, **overrides):
    cfg = load_config(None, {**SMALL, **overrides})
    tlog = tlog or SHARED / name
    return replay(tlog, cfg, tmp_path, synthetic_camera=True, show_progress=False, plots=False)


@pytest.mark.realtime
@needs_shared
@pytest.mark.parametrize(
    "name,overrides",
    [
        # 5 frames a second: keyframes come by overlap, far fewer than frames, so the same windows (the
        # clean SITL square is test_clock.py's, on the recorder's clock)
        ("uavlogviewer_vtol.tlog", {"camera.fps": 5.0}),
        ("dronekit_flight_replay_flight.tlog", {"camera.fps": 5.0}),
    ],
)
def test_clean_recorded_logs_raise_no_alarm(tmp_path, name, overrides):
    r = replay_shared(name, tmp_path, **overrides)
    assert r.status == "ok" and r.windows
    assert r.declarations == []
    if name.startswith("dronekit"):
        assert r.data.stats.bad_data > 1000  # the corrupt bytes on its radio link, skipped and counted


@pytest.mark.realtime
@needs_shared
def test_sitl_gps_jump_is_declared_within_a_few_keyframes(tmp_path):
    events = json.loads((SHARED / "sitl/copter_square_gps_jump50m_east.tlog.events.json").read_text())[
        "events"
    ]
    jump = next(e["t_wall"] for e in events if e["event"] == "glitch_ramp_start")
    # to the end of the glitch and the corner after it (112 s of its 228 s)
    tlog = first_seconds(SHARED / "sitl/copter_square_gps_jump50m_east.tlog", 112.0, tmp_path / "jump.tlog")
    r = replay_shared("", tmp_path / "replay", tlog=tlog)
    assert r.declarations
    d = r.declarations[0]
    kf_dt = float(np.median(np.diff([k.time_s for k in r.keyframes])))
    assert jump <= d.time_s <= jump + min(3.0, 5 * kf_dt)  # known within 3 s of the jump
    # declared at once by a sequential test (speed, course), on the first windows the jump entered: the
    # window's centre is then (k-1)/2 keyframes before it; by votes, the centre is at the jump
    c = d.payload.change
    assert c.immediate or abs(c.time_s - jump) <= 3 * kf_dt


@pytest.mark.realtime
@needs_shared
@pytest.mark.parametrize(
    "name,status,cli",
    [
        ("dronekit_log_upload_test.tlog", "no_gps_fix", True),
        ("ardusub_log_tools_2023-04-18_11-03-34.tlog", "no_gps_fix", False),
        ("ardusub_log_tools_small.tlog", "no_flight", True),
        ("uavlogviewer_pr_ArduCopter-DynamicNotches-autotest.tlog", "no_flight", False),
    ],
)
def test_logs_without_a_fix_or_a_flight_say_so(tmp_path, name, status, cli, capsys):
    """Each log once through `replay()`; the CLI's words once per status, on the smaller logs."""
    r = replay_shared(name, tmp_path)
    assert r.status == status and r.declarations == []
    if not cli:
        return
    assert (
        main(
            [
                "replay",
                str(SHARED / name),
                "--synthetic-camera",
                "--out",
                str(tmp_path / "cli"),
                "--set",
                "camera.width=320",
                "--set",
                "camera.height=240",
            ]
        )
        == 0
    )
    assert ("no usable GPS fix" if status == "no_gps_fix" else "no flight") in capsys.readouterr().out
