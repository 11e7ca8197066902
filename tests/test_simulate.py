"""The simulator's telemetry for a GPS jump: the fix jumps, the EKF's velocity does not."""

import numpy as np
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.simulate import simulate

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
