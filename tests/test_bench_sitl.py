"""`bench-sitl` against the simulated autopilot standing in for ArduPilot SITL: two channels (the bench's
ground station, the daemon), SIMSTATE for the synthetic camera, GUIDED, arming and the GPS glitch."""

import socket
import time

import pytest
from vospoof_companion.bench.sitl import BenchOptions, run_bench
from vospoof_companion.config import load_config
from vospoof_companion.replay.truth import read_truth_csv
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.sitl import GLITCH_Y, SitlSim

from daemon_harness import SPEED, free_port, small_flight


@pytest.mark.realtime
def test_bench_sitl_declares_the_drag_and_confirms_the_mode(tmp_path):
    f = small_flight(tmp_path / "flight", "clean", **{"flight.legs": [[0.0, 1300.0]]})
    gcs_port, daemon_port = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    sitl = SitlSim(read_truth_csv(f.truth)[0])
    ap = SimAutopilot(
        f.tlog,
        [f"tcpin:127.0.0.1:{gcs_port}", f"tcpin:127.0.0.1:{daemon_port}"],
        speed=SPEED,
        start_wall=time.time() + 1.0,
        armed=False,
        sitl=sitl,
    )
    cfg = load_config(
        f.out_dir / "replay.yaml",
        {"gps.latency_s": 0.1 / SPEED, "record.dir": str(tmp_path / "runs"), "log.statustext_rate_hz": 20},
    )
    o = BenchOptions(
        connect=f"tcp:127.0.0.1:{gcs_port}",
        daemon_connect=f"tcp:127.0.0.1:{daemon_port}",
        clean_s=10.0,  # 40 s of the replayed flight
        drag_mps=20.0,  # 5 m/s of flight time at SPEED
        timeout_s=15.0,
    )
    ap.start()
    try:
        time.sleep(0.3)
        result = run_bench(cfg, o)
    finally:
        ap.stop()
    print(result.table(o))
    assert result.false_alerts == 0
    assert result.warnings == []  # the synthetic camera's start is neither "dark" nor a stall
    assert result.declared_after_s is not None and 0 < result.declared_after_s < o.timeout_s
    assert result.mode_after_s is not None and result.mode_after_s >= result.declared_after_s
    assert "VOSPOOF" in result.alert and result.daemon_declared == 1
    assert ap.custom_mode == 2  # ALT_HOLD, commanded by the daemon
    assert len(ap.seen.targets) > 10  # GUIDED velocity targets
    drags = [v for name, v in sitl.history if name == GLITCH_Y]
    assert max(drags) > 0 and drags[-1] == 0.0  # the glitch ramped, then was reset
