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
