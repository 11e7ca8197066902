"""A downward rangefinder (DISTANCE_SENSOR, PITCH_270) gives VO its metric scale while fresh and in range;
otherwise the baro's height above home does."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.config import load_config
from vospoof_companion.mavlink.messages import rangefinder_sample
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim.scenario import load_scenario


def distance_sensor(cm: int, orientation: int = mavlink.MAV_SENSOR_ROTATION_PITCH_270, max_cm: int = 4000):
    return mavlink.MAVLink_distance_sensor_message(
        1000, 20, max_cm, cm, mavlink.MAV_DISTANCE_SENSOR_LASER, 0, orientation, 0
    )


def test_only_a_downward_rangefinder_in_range_is_read():
    got = rangefinder_sample(distance_sensor(1234), 5.0)
    assert got is not None and got.agl_m == pytest.approx(12.34)
    assert rangefinder_sample(distance_sensor(1234, mavlink.MAV_SENSOR_ROTATION_NONE), 5.0) is None  # forward
    assert rangefinder_sample(distance_sensor(4001), 5.0) is None  # out of range: max + 1
    assert rangefinder_sample(distance_sensor(5), 5.0) is None  # below its minimum


@pytest.mark.realtime
@pytest.mark.parametrize("max_m,expect_agl", [(130.0, 100.0), (50.0, 130.0)])
def test_keyframes_take_the_rangefinder_over_a_biased_baro(
    simulate_sharing_video, tmp_path, max_m, expect_agl
):
    """The baro reads 30 m high (height above home over lower ground); a rangefinder in range gives
    the true 100 m (levelled by the attitude), one out of range (max 50 m) leaves the baro's 130 m.
    The camera is the shared attack's (38 s north): baro and rangefinder are telemetry only."""
    sc = load_scenario(
        "clean",
        {
            "camera.width": 320,
            "camera.height": 240,
            "flight.legs": [[0.0, 380.0]],
            "baro.bias_m": 30.0,
            "rangefinder.rate_hz": 10.0,
            "rangefinder.max_m": max_m,
        },
    )
    flight = simulate_sharing_video(sc, tmp_path / "sim")
    cfg = load_config(flight.out_dir / "replay.yaml")
    r = replay(flight.tlog, cfg, tmp_path / "r", video=flight.video, show_progress=False, plots=False)
    agl = [k.agl_m for k in r.keyframes if k.agl_m is not None]
    assert len(agl) > 5
    assert float(np.median(agl)) == pytest.approx(expect_agl, abs=0.5)
    assert r.declarations == []
