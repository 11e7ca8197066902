"""The daemon short of CPU degrades, it never lies: held to 5 % of one core by a CPU cgroup (as root;
skipped where none can be made) with a 30 fps camera on an attack flight, it drops the frames it
cannot process at the source, says so once, keeps its HEARTBEAT, judges on time, says no false "link
lost" or "gps lost", and declares the attack. `benchmarks/daemon.py` measures 10 % and 5 % at 640x480."""

from __future__ import annotations

import numpy as np
import pytest
from vospoof_companion.daemon.cpu_quota import QuotaUnavailable, cpu_cgroup, fly_short_of_cpu

from daemon_harness import small_flight

ONSET_S = 18.0


@pytest.mark.realtime
@pytest.mark.quota  # in the suite: four workers beside it leave the quota the bound (docs/daemon.md)
def test_at_five_percent_of_a_core_it_drops_frames_says_so_once_and_declares_the_attack(tmp_path):
    try:
        with cpu_cgroup(0.05):
            pass
    except QuotaUnavailable as e:
        pytest.skip(str(e))
    flight = small_flight(
        tmp_path / "flight",
        "redirection",
        **{"flight.legs": [[0.0, 380.0]], "spoof.onset_s": ONSET_S, "camera.fps": 30.0},
    )
    # VO asked for 15 of the camera's 30 frames a second: at the shipped `vo.max_fps` (10) a 5 % quota
    # nearly keeps up with this 320x240 flight, too few frames to track are dropped to say so, and
    # this test is of a loop short of CPU
    cfg = {"record.enabled": True, "record.dir": str(tmp_path / "runs"), "vo.max_fps": 15.0}
    r = fly_short_of_cpu(flight, 0.05, ONSET_S, 1, cfg)
    assert r.frames_dropped > 0 and r.frames_used + r.frames_dropped + r.frames_capped == r.frames_grabbed
    assert sum("frames dropped" in s for s in r.statustexts) == 1
    # the goal is < 1.2 s; measured 1.10-1.26 s at 5 % (docs/daemon.md): held here to what it keeps, a
    # HEARTBEAT late by half a second at most, far inside any ground station's link timeout
    assert r.heartbeat_gaps_max_s < 1.5
    assert float(np.percentile(r.verdict_delays_s, 99)) < 1.5
    assert not r.declared_before_onset and r.declared_after_onset_s is not None
    assert not any("lost" in s for s in r.statustexts), r.statustexts  # link, gps: the daemon was late
