"""`bench-sitl` against the simulated autopilot standing in for ArduPilot SITL, made as strict as ArduCopter
(boot on connection with its mode reset, no stream unasked, GNSS_INTEGRITY refused, delayed mode changes,
arming and take-off only where ArduCopter does them): two channels (the bench's ground station, the
daemon), SIMSTATE for the synthetic camera, GUIDED, arming and the GPS glitch."""

import csv
import json
import math
import time
from pathlib import Path

import pytest
from vospoof_companion.bench.sitl import M_PER_DEG, BenchOptions, run_bench
from vospoof_companion.cli import main
from vospoof_companion.config import load_config
from vospoof_companion.replay.truth import read_truth_csv
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.sitl import GLITCH_Y, SitlSim
from vospoof_companion.sim.strict import StrictArduPilot

from daemon_harness import SPEED, small_telemetry


class TimedSitl(SitlSim):
    """SitlSim noting when each glitch parameter was set (wall time), to measure the drag applied."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.timed: list[tuple[float, str, float]] = []

    def param_set(self, msg):
        reply = super().param_set(msg)
        if reply is not None:
            self.timed.append((time.time(), *self.history[-1]))
        return reply


@pytest.mark.realtime
def test_bench_sitl_declares_the_drag_and_confirms_the_mode(tmp_path):
    # the camera is synthetic, rendered from SIMSTATE: the flight's telemetry without its video
    f = small_telemetry(tmp_path / "flight", "clean", **{"flight.legs": [[0.0, 1300.0]]})
    truth = read_truth_csv(f.truth)[0]
    sitl = TimedSitl(truth)
    ap = SimAutopilot(
        f.tlog,
        ["tcpin:127.0.0.1:0", "tcpin:127.0.0.1:0"],  # SERIAL0 and SERIAL1, each a port of its own
        speed=SPEED,
        start_wall=time.time() + 1.0,
        armed=False,
        sitl=sitl,
        strict=StrictArduPilot(),
    )
    (_, gcs_port), (_, daemon_port) = ap.start().addresses  # listening from here on
    try:
        cfg = load_config(
            f.out_dir / "replay.yaml",
            {
                "gps.latency_s": 0.1 / SPEED,
                "record.dir": str(tmp_path / "runs"),
                "log.statustext_rate_hz": 20,
            },
        )
        o = BenchOptions(
            connect=f"tcp:127.0.0.1:{gcs_port}",
            daemon_connect=f"tcp:127.0.0.1:{daemon_port}",
            clean_s=10.0,  # 40 s of the replayed flight
            drag_mps=20.0,  # 5 m/s of flight time at SPEED
            timeout_s=15.0,
        )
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
    st = ap.strict
    assert st is not None and st.took_off and st.mode == 2  # armed in GUIDED, took off, then ALT_HOLD
    assert [r for r in st.refusals if r.startswith("stream")] == ["stream 441"]  # GNSS_INTEGRITY, once
    assert any(r.startswith("arm") for r in st.refusals)  # retried until the EKF had a position
    assert ap.texts_sent == ["No ap_message for mavlink id (441)"]
    # the drag east, in metres at the flight's latitude, is the one asked for (not 1.63 of 2 m/s)
    ramp = [(t, v) for t, name, v in sitl.timed if name == GLITCH_Y and v > 0]
    (t0, v0), (t1, v1) = ramp[0], ramp[-1]
    m_per_deg = M_PER_DEG * math.cos(math.radians(truth[0].lat_deg))
    assert (v1 - v0) * m_per_deg / (t1 - t0) == pytest.approx(o.drag_mps, rel=0.05)
    # the synthetic camera's run replays exactly: the same declarations at the same keyframes and times
    (run_dir,) = (tmp_path / "runs").glob("run-*")
    assert main(["replay", str(run_dir), "--out", str(tmp_path / "r"), "--no-plots"]) == 0
    assert declared(tmp_path / "r" / "events.jsonl") == declared(run_dir / "events.jsonl") != []
    # the measures as judged live: 0.6-0.8 % apart when live judged the raw images and replay the JPEG
    live, replayed = windows(run_dir / "windows.csv"), windows(tmp_path / "r" / "windows.csv")
    assert live.keys() == replayed.keys() and live
    for k, (sedcp_hod, course) in live.items():
        assert replayed[k][0] == pytest.approx(sedcp_hod, rel=1e-3, nan_ok=True), k
        assert replayed[k][1] == pytest.approx(course, abs=0.01, nan_ok=True), k  # degrees, near 0


def windows(path: Path) -> dict[str, tuple[list[float], float]]:
    """keyframe -> the window's SEDCP, HOD AD and TD, and its course measure (NaN where not judged)."""
    with path.open() as f:
        rows = list(csv.DictReader(f))

    def value(v: str) -> float:
        return float(v) if v else math.nan

    return {
        r["keyframe"]: ([value(r[c]) for c in ("sedcp", "hod_ad", "hod_td")], value(r["course"]))
        for r in rows
    }


def declared(events: Path) -> list[tuple[int, float]]:
    """(keyframe, time) of each declaration in an events.jsonl."""
    rows = [json.loads(line) for line in events.read_text().splitlines()]
    return [(r["center_index"], r["time_unix_s"]) for r in rows if r["type"] == "spoofing_declared"]
