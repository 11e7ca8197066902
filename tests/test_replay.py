"""simulate -> replay end to end over real files (tlog, AVI, CSV, YAML); the recorded logs are
`test_replay_logs.py`'s."""

import csv
import json
import shutil

import numpy as np
import pytest
from vospoof_companion.camera.frames import Frame, FrameSourceError
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.cli import main
from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params, settings
from vospoof_companion.config.loader import load_layers
from vospoof_companion.mavlink.tlog import TlogStats, read_tlog
from vospoof_companion.outputs.files import WINDOW_COLUMNS
from vospoof_companion.pipeline.events import LatencyEstimated
from vospoof_companion.replay.replay import _checked_size, replay
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

SMALL = {"camera.width": 320, "camera.height": 240}


def sim(tmp_path_factory, name, **overrides):
    out = tmp_path_factory.mktemp(name)
    flight = simulate(load_scenario(name, {**SMALL, **overrides}), out)
    return flight


def run(flight, out, **kw):
    cfg = load_config(flight.out_dir / "replay.yaml")
    return replay(flight.tlog, cfg, out, video=flight.video, show_progress=False, **kw)


@pytest.fixture(scope="module")
def attack_replay(attack, tmp_path_factory):
    return run(attack, tmp_path_factory.mktemp("attack_replay"))


@pytest.mark.realtime
def test_simulate_writes_what_a_real_flight_leaves_behind(attack):
    out = attack.out_dir
    for name in (
        "flight.tlog",
        "camera.avi",
        "camera.times.csv",
        "truth.csv",
        "scenario.yaml",
        "replay.yaml",
    ):
        assert (out / name).stat().st_size > 0
    stats = TlogStats()
    msgs = list(read_tlog(attack.tlog, stats))
    assert stats.bad_data == 0
    hb = [m for _, m in msgs if m.get_type() == "HEARTBEAT"]
    assert hb and all(
        m.type == 2 and m.autopilot == 3 and m.base_mode & 128 and m.custom_mode == 3 for m in hb
    )
    assert all(m.get_srcSystem() == 1 for _, m in msgs)
    duration = attack.duration_s
    assert stats.by_type["GPS_RAW_INT"] == pytest.approx(5 * duration, rel=0.05)
    assert stats.by_type["ATTITUDE"] == pytest.approx(10 * duration, rel=0.05)
    assert stats.by_type["GLOBAL_POSITION_INT"] == pytest.approx(10 * duration, rel=0.05)
    # the raw packets are MAVLink 2
    assert attack.tlog.read_bytes()[8] == 0xFD
    # GPS follows the spoofed track: far from the truth at the end, close to it before the onset
    truth = list(csv.DictReader((out / "truth.csv").open()))
    gps = [m for _, m in msgs if m.get_type() == "GPS_RAW_INT"]
    lat_err_end = abs(gps[-1].lon / 1e7 - float(truth[-1]["lon"]))
    lat_err_start = abs(gps[50].lon / 1e7 - float(truth[100]["lon"]))
    assert lat_err_end > 5e-4 > lat_err_start  # ~ 50 m east against < 1 m
    frames = list(csv.DictReader((out / "camera.times.csv").open()))
    assert len(frames) == attack.frames and float(frames[0]["time_unix_s"]) == pytest.approx(
        float(truth[0]["time_unix_s"]), abs=0.05
    )


@pytest.mark.realtime
def test_attack_is_declared_near_its_onset(attack, attack_replay):
    r = attack_replay
    assert r.status == "ok" and len(r.declarations) >= 1
    d = r.declarations[0]
    kf_dt = np.median(np.diff([k.time_s for k in r.keyframes]))
    # the window centred on the first fake position is judged (k-1)/2 = 4 keyframes later
    assert attack.onset_unix_s <= d.time_s <= attack.onset_unix_s + (4 + 3) * kf_dt
    c = d.payload.change
    assert c.time_s == pytest.approx(attack.onset_unix_s, abs=3 * kf_dt)
    assert d.lat_deg is not None and c.measures and c.fired
    for m, (value, threshold) in c.fired.items():  # which measure fired, and by how much
        assert m in c.measures and value > threshold


def test_outputs_are_readable(attack_replay):
    out = attack_replay.out_dir
    rows = list(csv.DictReader((out / "windows.csv").open()))
    assert list(rows[0]) == WINDOW_COLUMNS and len(rows) == len(attack_replay.windows)
    for row in rows:
        assert row["flag_sedcp"] in ("0", "1") and row["vo_ok"] in ("0", "1")
        if row["judged"] == "0":
            assert row["sedcp"] == "" and row["flag_sedcp"] == "0"
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert all({"type", "time_unix_s", "lat", "lon"} <= set(e) for e in events)
    declared = [e for e in events if e["type"] == "spoofing_declared"]
    first = attack_replay.declarations[0].payload.change
    assert declared and declared[0]["center_index"] == first.center_index
    for f in declared[0]["fired"].values():  # which measure fired, and by how much
        assert f["value"] > f["threshold"] and f["ratio"] > 1
    for png in ("report.png", "track.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_replay_is_exact(attack, attack_replay, tmp_path):
    again = run(attack, tmp_path, plots=False)
    assert (tmp_path / "windows.csv").read_text() == (attack_replay.out_dir / "windows.csv").read_text()
    assert again.events == attack_replay.events


@pytest.mark.realtime
@pytest.mark.parametrize(
    "name,overrides",
    [
        ("survey", None),  # the shared survey (tests/conftest.py), test_clock's too
        ("strapdown", {"flight.legs": [[0.0, 300.0], [200.0, 300.0]]}),
        ("water", {"flight.legs": [[0.0, 700.0]]}),
        ("clean", {"flight.legs": [[0.0, 650.0]], "gps.latency_s": 0.2}),  # long_attack's video
    ],
)
def test_clean_flights_raise_no_alarm(
    shared_flights, simulate_sharing_video, tmp_path_factory, name, overrides
):
    """Stops, hovers, turns on the spot, a swaying strapdown camera, blind water, 100 ms more GPS lag."""
    if overrides is None:
        flight = shared_flights(name)
    else:
        sc = load_scenario(name, {**SMALL, **overrides})
        flight = simulate_sharing_video(sc, tmp_path_factory.mktemp(name))
    r = run(flight, tmp_path_factory.mktemp(name + "_replay"), plots=False)
    assert r.status == "ok" and sum(w.judged for w in r.windows) >= 10
    assert r.declarations == []
    if name == "water":
        assert any(e.type == "vo_degraded" for e in r.events)
        assert any(w.reason == "vo_degraded" for w in r.windows)


@pytest.mark.realtime
def test_corrupt_and_truncated_logs_replay_with_the_bad_bytes_counted(attack, tmp_path):
    raw = bytearray(attack.tlog.read_bytes())
    rng = np.random.default_rng(0)
    for pos in sorted(rng.integers(100, len(raw) - 100, 40), reverse=True):
        raw[pos:pos] = rng.integers(0, 256, 17, dtype=np.uint8).tobytes()
    bad = tmp_path / "corrupt.tlog"
    bad.write_bytes(bytes(raw[: len(raw) - 7]))  # and cut mid-packet
    shutil.copy(attack.video, tmp_path / "camera.avi")
    shutil.copy(attack.video.with_name("camera.times.csv"), tmp_path / "camera.times.csv")
    cfg = load_config(attack.out_dir / "replay.yaml")
    r = replay(bad, cfg, tmp_path / "out", video=tmp_path / "camera.avi", show_progress=False, plots=False)
    assert r.data.stats.bad_data > 0
    assert r.status == "ok" and r.declarations


@pytest.mark.realtime
def test_cli_replay_and_its_errors(attack, tmp_path, capsys):
    assert (
        main(
            [
                "replay",
                str(attack.tlog),
                "--video",
                str(attack.video),
                "--config",
                str(attack.out_dir / "replay.yaml"),
                "--out",
                str(tmp_path / "o"),
                "--no-plots",
            ]
        )
        == 0
    )
    assert "SPOOFING DECLARED" in capsys.readouterr().out
    assert (
        main(["replay", str(attack.tlog), "--video", str(tmp_path / "none.avi"), "--out", str(tmp_path)]) == 2
    )
    assert main(["replay", str(attack.tlog), "--out", str(tmp_path)]) == 2  # no video, no synthetic camera
    assert main(["replay", str(attack.tlog), "--video", str(attack.video), "--set", "detector.nope=1"]) == 2
    # the default config is for 640x480: a 320x240 video without its replay.yaml is refused, clearly
    assert main(["replay", str(attack.tlog), "--video", str(attack.video), "--out", str(tmp_path / "p")]) == 2


def test_cli_simulate_flags(tmp_path, capsys):
    assert (
        main(
            [
                "simulate",
                "velocity_1_2",
                "--out",
                str(tmp_path),
                "--set",
                "flight.legs=[[0, 60]]",
                "--set",
                "camera.width=160",
                "--set",
                "camera.height=120",
                "--onset",
                "2",
                "--seed",
                "3",
            ]
        )
        == 0
    )
    sc = (tmp_path / "scenario.yaml").read_text()
    assert "speed_ratio: 1.2" in sc and "onset_s: 2" in sc and "seed: 3" in sc
    assert "replay it:" in capsys.readouterr().out
    assert main(["simulate", "nope", "--out", str(tmp_path)]) == 2
    assert main(["simulate", "clean", "--out", str(tmp_path), "--set", "flight.bogus=1"]) == 2


def test_course_offset_shows_the_redirection_for_as_long_as_it_lasts(attack, attack_replay):
    """ATTITUDE yaw (the compass) references the camera trajectory to north: the fit's rotation then
    measures how far GPS's course is turned from the camera's, long after the bend left the window."""
    judged = [w for w in attack_replay.windows if w.judged and w.course_offset_deg is not None]
    before = [w.course_offset_deg for w in judged if w.end_time_s < attack.onset_unix_s]
    after = [w.course_offset_deg for w in judged if w.start_time_s > attack.onset_unix_s + 1.0]
    assert before and after
    assert max(abs(v) for v in before) < 1.0
    assert np.median(after) == pytest.approx(20.0, abs=1.0)  # the spoof's 20 deg, clockwise
    assert not any(w.flags["sedcp"] for w in judged if w.start_time_s > attack.onset_unix_s + 1.0)


@pytest.mark.realtime
def test_gps_latency_is_estimated_from_the_turns_and_applied(tmp_path_factory):
    """The GPS reports 0.3 s late; the config says 0.1 s. Over the trusted period's turns and stops the
    pipeline finds the latency that makes GPS and camera agree, applies it, and says so."""
    legs = [[0.0, 150.0], [80.0, 150.0], [80.0, 0.0], [160.0, 0.0]]
    flight = sim(
        tmp_path_factory, "survey", **{"gps.latency_s": 0.3, "flight.legs": legs, "flight.hover_s": 0.0}
    )
    cfg = load_config(flight.out_dir / "replay.yaml", {"gps.latency_s": 0.1})
    r = replay(
        flight.tlog, cfg, tmp_path_factory.mktemp("lag"), video=flight.video, show_progress=False, plots=False
    )
    est = [e.payload for e in r.events if isinstance(e.payload, LatencyEstimated)]
    assert len(est) == 1 and est[0].observable
    assert est[0].latency_s == pytest.approx(0.3, abs=0.04)
    assert abs(est[0].latency_s - 0.3) <= est[0].uncertainty_s  # its cost curve's valley covers it
    assert est[0].sedcp_per_point_m < 0.5 * est[0].at_configured_m
    assert r.declarations == []


@pytest.mark.realtime
def test_calibrate_writes_a_fragment_the_daemon_loads(attack, clean, tmp_path_factory, caplog):
    """Calibrated on a clean flight: a YAML fragment with thresholds, references and the margin found,
    that loads over the defaults, passes the daemon's checks and, loaded over another flight's config,
    still declares that flight's attack near its onset (thresholds that no clean window reaches hold by
    construction on the flight they came from; these must also stay low enough to catch a spoof)."""
    out = tmp_path_factory.mktemp("cal") / "airframe.yaml"
    args = ["calibrate", str(clean.tlog), "--video", str(clean.video), "--out", str(out)]
    assert main([*args, "--config", str(clean.out_dir / "replay.yaml")]) == 0
    text = out.read_text()
    assert "margin found" in text and "declarations on these flights with it: 0" in text
    cfg = load_config(out)
    settings(cfg, str(out))
    for m in ("sedcp", "course", "course_cusum", "speed", "speed_cusum"):
        assert cfg["detector"]["thresholds"][m] > 0
    assert abs(cfg["detector"]["course"]["offset_deg"]) < 1.0
    assert abs(cfg["detector"]["speed"]["log_scale"]) < 0.02
    # each threshold is the margin (1.25) x the largest value of its measure over the clean flight's windows
    seen = run(clean, tmp_path_factory.mktemp("cal_clean"), plots=False).windows
    for m in ("sedcp", "hod_td"):
        largest = max(w.measures[m] for w in seen if w.judged)
        assert cfg["detector"]["thresholds"][m] == pytest.approx(1.25 * largest, rel=1e-3)
    calibrated = load_layers(load_config(attack.out_dir / "replay.yaml"), out)
    assert detector_params(calibrated).thresholds["sedcp"] == cfg["detector"]["thresholds"]["sedcp"]
    r = replay(
        attack.tlog,
        calibrated,
        tmp_path_factory.mktemp("cal_attack"),
        video=attack.video,
        show_progress=False,
        plots=False,
    )
    assert r.declarations, "the calibrated thresholds miss a 20 deg redirection"
    kf_dt = np.median(np.diff([k.time_s for k in r.keyframes]))
    assert attack.onset_unix_s <= r.declarations[0].time_s <= attack.onset_unix_s + (4 + 3) * kf_dt
    assert main(["calibrate", str(clean.tlog), "--out", str(out)]) == 2  # no video, no synthetic camera
    assert "one --video per tlog" in caplog.text


def test_a_video_of_another_size_than_the_config_s_is_named_by_its_own_size_when_decoded_reduced():
    """A 640x480 video decoded at a quarter (160x120 grey) against a config for 1280x960: the error says
    640x480, the video's size, not the decoded image's."""
    intr = Intrinsics(1280, 960, 1000.0, 1000.0, 640.0, 480.0)
    frames = iter([Frame(0, 0.0, np.zeros((120, 160), np.uint8), reduce=4)])
    with pytest.raises(FrameSourceError, match=r"the video is 640x480 but camera\.width/height"):
        next(_checked_size(frames, intr))
