"""The simulator's telemetry for a GPS jump: the fix jumps, the EKF's velocity does not."""

import numpy as np
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate, video_inputs

SPEED_MPS = 10.0


def test_a_100_m_jump_is_in_the_fix_and_not_in_the_ekf_velocity(tmp_path):
    sc = load_scenario(
        "clean",
        {
            "camera.width": 64,
            "camera.height": 48,
            "camera.fps": 1.0,
            "flight.legs": [[0.0, 300.0]],
            "flight.speed_mps": SPEED_MPS,
            "spoof.onset_s": 10.0,
            "spoof.jump_m": 100.0,
        },
    )
    records = [m for _, m in read_tlog(simulate(sc, tmp_path / "jump").tlog)]
    fixes = np.array([(m.lat, m.lon) for m in records if m.get_type() == "GPS_RAW_INT"]) * 1e-7
    north_m, east_m = fixes[:, 0] * 111_320.0, fixes[:, 1] * 111_320.0 * np.cos(np.radians(fixes[0, 0]))
    assert np.hypot(np.diff(north_m), np.diff(east_m)).max() > 90.0  # the fix jumps
    speeds = [np.hypot(m.vx, m.vy) / 100 for m in records if m.get_type() == "GLOBAL_POSITION_INT"]
    assert max(speeds) < 2 * SPEED_MPS


def test_without_its_video_a_flight_has_the_same_telemetry_and_no_camera_file(tmp_path):
    """`video=False` (bench-sitl's camera renders from SIMSTATE): every other file as with the video."""
    sc = load_scenario(
        "clean", {"camera.width": 64, "camera.height": 48, "camera.fps": 2.0, "flight.legs": [[0.0, 60.0]]}
    )
    full, bare = simulate(sc, tmp_path / "full"), simulate(sc, tmp_path / "bare", video=False)
    assert full.frames > 0 and full.video.is_file()
    assert (
        bare.frames == 0 and not bare.video.exists() and not (tmp_path / "bare" / "camera.times.csv").exists()
    )
    for name in ("flight.tlog", "truth.csv", "scenario.yaml", "replay.yaml"):
        assert (tmp_path / "bare" / name).read_bytes() == (tmp_path / "full" / name).read_bytes(), name


def test_scenarios_alike_in_their_video_inputs_have_the_same_video(tmp_path):
    """What tests/conftest.py's shared flights rely on to render one video for several: the telemetry's
    settings (spoofing, autopilot, the receiver's flag, baro, rangefinder, compass) change no frame."""
    base = {"camera.width": 64, "camera.height": 48, "camera.fps": 2.0, "flight.legs": [[0.0, 60.0]]}
    telemetry = {
        "spoof.onset_s": 2.0,
        "autopilot": "px4",
        "gps.integrity": [[0.0, "DETECTED"]],
        "baro.bias_m": 30.0,
        "rangefinder.rate_hz": 10.0,
        "compass.step_at_s": 3.0,
        "compass.step_deg": 30.0,
    }
    clean, other = load_scenario("clean", base), load_scenario("redirection", {**base, **telemetry})
    assert video_inputs(clean) == video_inputs(other)
    a, b = simulate(clean, tmp_path / "a"), simulate(other, tmp_path / "b")
    assert a.tlog.read_bytes() != b.tlog.read_bytes()
    assert a.video.read_bytes() == b.video.read_bytes() and a.frames == b.frames
    # and a change to what the video is made of is a video of its own
    for change in (
        {"seed": 9},
        {"flight.legs": [[0.0, 70.0]]},
        {"camera.fps": 3.0},
        {"ground.seed": 5},
        {"start_unix_s": 1780309000.0},
    ):
        assert video_inputs(load_scenario("clean", {**base, **change})) != video_inputs(clean), change
