"""`vospoof-companion check` over loopback TCP against the simulated autopilot, with a file camera: all
ok on a good setup, and a failing line that names the fix for each fault an operator makes."""

import json
import time

import pytest
from vospoof_companion.camera.files import VideoFileSource, VideoWriter
from vospoof_companion.camera.live import PacedFileCamera
from vospoof_companion.check.run import run_check
from vospoof_companion.config import load_config
from vospoof_companion.cvcompat import cv2
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.strict import StrictArduPilot

from daemon_harness import SPEED, small_flight

SIDE = 240  # square frames, so that a video turned 90 deg keeps its size
# 15 s north, a 90 deg turn to the east, 12 s east: movement for the course, a turn for the rotation
LEGS = [[0.0, 150.0], [120.0, 150.0]]
SECONDS = 9.0  # of wall time: 36 s of flight at SPEED, the turn in it for the camera's checks
# for a check judged on the link, the clock, the disk or the failsafe alone: HEARTBEATs, a stream's rate
# over a few seconds, SYSTEM_TIME, the parameters
LINK_SECONDS = 3.0


def flight(tmp_path_factory, name, scenario, **kw):
    return small_flight(
        tmp_path_factory.mktemp(name),
        scenario,
        **{"camera.width": SIDE, "camera.height": SIDE, "flight.legs": LEGS, "flight.agl_m": 60.0, **kw},
    )


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return flight(tmp_path_factory, "good", "clean")


@pytest.fixture(scope="module")
def swaying(tmp_path_factory):
    return flight(tmp_path_factory, "strapdown", "strapdown", **{"flight.legs": [[0.0, 400.0]]})


def check(f, tmp_path, video=None, edit_records=None, peer=None, seconds=SECONDS, **overrides):
    """Run the check for `seconds` against the simulated autopilot replaying `f` (`peer`: its keyword
    arguments), its video as the camera (none with camera.source synthetic)."""
    start = time.time() + 1.0
    ap = SimAutopilot(f.tlog, "tcpin:127.0.0.1:0", speed=SPEED, start_wall=start, **(peer or {}))
    if edit_records:
        ap.records = edit_records(ap.records)
    port = ap.start().addresses[0][1]  # listening from here on
    cfg = load_config(
        f.out_dir / "replay.yaml",
        {
            "mavlink.connect": f"tcp:127.0.0.1:{port}",
            "camera.source": f"file:{video or f.video}",
            "gps.latency_s": 0.1 / SPEED,
            "record.dir": str(tmp_path / "runs"),
            "record.min_free_mb": 1.0,
            **overrides,
        },
    )
    try:
        synthetic = cfg["camera"]["source"] == "synthetic"
        camera = None if synthetic else PacedFileCamera(video or f.video, speed=SPEED, start_wall=start)
        return run_check(cfg, "test", seconds, camera=camera)
    finally:
        ap.stop()


def failing(report):
    return {ln.check: ln.text for ln in report.lines if ln.status == "fail"}


@pytest.mark.realtime
def test_a_good_setup_is_all_ok(good, tmp_path):
    r = check(good, tmp_path, **{"camera.fx": 180.0, "camera.fy": 180.0})
    assert not r.failed, r.text()
    assert [ln for ln in r.lines if ln.status != "ok"] == [], r.text()
    names = {ln.check for ln in r.lines}
    for expected in (
        "camera.size",
        "camera.fps",
        "image.quality",
        "link.heartbeat",
        "stream.GPS_RAW_INT",
        "stream.ATTITUDE",
        "gps.fix",
        "attitude.yaw",
        "camera.rotation",
        "camera.heading",
        "camera.stabilized",
        "disk",
        "failsafe",
    ):
        assert expected in names, r.text()
    as_json = json.loads(r.json())
    assert as_json["ok"] is True and len(as_json["checks"]) == len(r.lines)


def transformed(f, tmp_path, transform):
    """The flight's video with every frame transformed, at the same frame times."""
    src = VideoFileSource(f.video)
    out = tmp_path / "transformed.avi"
    w = VideoWriter(out, SIDE, SIDE, 10.0)
    for fr in src.frames():
        w.write(transform(fr.image), fr.time_s)
    w.close()
    src.close()
    return out


@pytest.mark.realtime
def test_a_camera_turned_90_deg(good, tmp_path):
    turned = transformed(good, tmp_path, lambda im: cv2().rotate(im, cv2().ROTATE_90_CLOCKWISE))
    r = check(good, tmp_path, video=turned)
    fix = failing(r)["camera.heading"]
    assert "turned about" in fix and "90 deg on its mount" in fix and "toward the nose" in fix


@pytest.mark.realtime
def test_a_mirrored_image(good, tmp_path):
    r = check(good, tmp_path, video=transformed(good, tmp_path, lambda im: cv2().flip(im, 1)))
    assert "mirrored" in failing(r)["camera.rotation"]


@pytest.mark.realtime
def test_stabilized_true_on_a_swaying_strapdown_camera(swaying, tmp_path):
    r = check(swaying, tmp_path, **{"camera.stabilized": True})
    assert "set camera.stabilized: false" in failing(r)["camera.stabilized"]


@pytest.mark.realtime
def test_a_companion_clock_3_s_off_the_vehicle_s_gps_time_wants_ntp(good, tmp_path):
    strict = StrictArduPilot(system_time_offset_s=3.0)
    r = check(good, tmp_path, peer={"strict": strict}, seconds=LINK_SECONDS)
    clock = r.line("clock")
    assert clock.status == "warn" and "-3.0" in clock.text and "run NTP" in clock.text, r.text()


@pytest.mark.realtime
def test_against_sitl_its_gps_clock_is_not_judged_and_the_skipped_camera_check_is_said(good, tmp_path):
    """SITL (the synthetic camera): SYSTEM_TIME is its simulated GPS's clock, 3 s off; no camera to check."""
    strict = StrictArduPilot(system_time_offset_s=3.0)
    r = check(good, tmp_path, peer={"strict": strict}, seconds=LINK_SECONDS, **{"camera.source": "synthetic"})
    clock = r.line("clock")
    assert clock.status == "ok" and "NTP" not in clock.text and "simulated GPS" in clock.text, r.text()
    camera = r.line("camera")
    assert camera.status == "skip" and "not run" in camera.text and "synthetic" in camera.text
    assert not any(ln.check.startswith("camera.") for ln in r.lines)
    assert "SKIP  camera" in r.text()


@pytest.mark.realtime
def test_a_companion_set_up_wrong_in_four_ways_gets_a_fix_for_each(good, tmp_path):
    """One check, four faults an operator makes at once: the camera's size configured wrong, ATTITUDE not
    streamed, no GPS fix yet, a disk below the quota. Each is its own failing line, naming its fix."""

    def no_attitude_no_fix(recs):
        kept = [r for r in recs if r[1].get_type() != "ATTITUDE"]
        for _, m in kept:
            if m.get_type() == "GPS_RAW_INT":
                m.fix_type, m.satellites_visible = 1, 3
        return kept

    r = check(
        good,
        tmp_path,
        edit_records=no_attitude_no_fix,
        seconds=LINK_SECONDS,
        **{"camera.width": 320, "camera.height": 240, "record.min_free_mb": 1e12},
    )
    fails = failing(r)
    assert "set camera.width: 240 and camera.height: 240" in fails["camera.size"]
    fix = fails["stream.ATTITUDE"]
    assert "0.0 Hz after SET_MESSAGE_INTERVAL" in fix and "stream-rate requests" in fix
    assert "wait for a 3D fix" in fails["gps.fix"]
    assert "below record.min_free_mb" in fails["disk"]


@pytest.mark.realtime
def test_camera_nav_on_a_source_set_left_at_its_defaults_fails(good, tmp_path):
    report = check(good, tmp_path, seconds=LINK_SECONDS, **{"failsafe.action": "camera_nav"})
    line = failing(report)["failsafe"]
    assert line.startswith("camera_nav refused: EK3_SRC2_POSXY 0 is not ExternalNav (6)")
    assert "VISO_TYPE 0" in line
