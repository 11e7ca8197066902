"""The daemon end to end over real sockets on 127.0.0.1: a pymavlink peer plays the autopilot by
replaying a simulated flight's tlog (4x faster) and answering commands; the daemon reads the same
flight's video as a live camera. Each run ends at the outcome its test is about."""

import json
import socket
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import all as mav
from vospoof_companion.cli import main
from vospoof_companion.daemon.ground_station import NAMED_VALUES
from vospoof_companion.daemon.sdnotify import SystemdNotifier
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.sim.strict import StrictArduPilot

from daemon_harness import SPEED, both, confirmed, declared, run_daemon, said, small_flight, then_for, windows

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def failsafe_run(attack, tmp_path_factory):
    return run_daemon(
        attack,
        tmp_path_factory.mktemp("run"),
        # every frame of the 10 fps camera tracked (vo.max_fps 10): VO at half of it here failed to
        # declare in one run of four (the cap's recording and replay: test_recording, test_camera_live)
        cfg={"failsafe.action": "mode", "failsafe.mode": "ALT_HOLD"},
        until=then_for(confirmed, 1.0),  # 4 s of flight more: no second command
    )


@pytest.mark.realtime
def test_identity_and_stream_requests(failsafe_run):
    seen = failsafe_run.peers[0].seen
    hb = seen.heartbeats
    assert len(hb) >= 5
    assert all(h.type == 18 and h.autopilot == 8 for h in hb)  # ONBOARD_CONTROLLER, AUTOPILOT_INVALID
    assert all(h.get_srcSystem() == 1 and h.get_srcComponent() == 191 for h in hb)
    assert {h.system_status for h in hb} >= {4, 5}  # ACTIVE, then CRITICAL after the declaration
    assert all(h.get_srcSystem() != 255 for h in hb)
    intervals = dict(seen.message_intervals)
    assert intervals[24] == pytest.approx(2e5) and intervals[33] == pytest.approx(1e5)
    assert intervals[30] == pytest.approx(1e5) and intervals[2] == pytest.approx(1e6)


@pytest.mark.realtime
def test_declaration_reaches_the_ground_station_in_time(attack, failsafe_run):
    critical = [t for s, t in failsafe_run.seen_statustexts if s == 2 and "GPS SPOOFING" in t]
    assert len(critical) == 1
    assert all(len(t) <= 50 and t.isascii() for _, t in failsafe_run.seen_statustexts)
    decl = [e for e in failsafe_run.stats.events if e.type == "spoofing_declared"]
    assert len(decl) == 1
    kfs = [k.time_s for k in failsafe_run.daemon.pipeline._keyframes] or None
    # in flight time: the daemon's clock runs SPEED x faster than the flight's
    onset_wall = failsafe_run.wall_start + 18.0 / SPEED
    kf_dt_wall = 2.0 / SPEED  # ~20 m keyframe steps at 10 m/s
    assert onset_wall <= decl[0].time_s <= onset_wall + (4 + 4) * kf_dt_wall, kfs
    names = {n for n, _ in failsafe_run.peers[0].seen.named_values}
    assert {"SEDCP", "HOD_AD", "HOD_TD"} <= names <= {n for n, _ in NAMED_VALUES} | {"CRS_OFS"}
    assert {"COURSE", "CRS_CUSUM", "SPEED", "SPD_CUSUM"} <= names  # beyond the paper, once learned


@pytest.mark.realtime
def test_exactly_one_mode_command_confirmed(failsafe_run):
    modes = [c for c in failsafe_run.seen_commands if c.command == 176]
    assert len(modes) == 1 and modes[0].param1 == 1 and modes[0].param2 == 2  # ALT_HOLD
    assert modes[0].target_system == 1 and modes[0].target_component == 1
    assert [c.result for c in failsafe_run.stats.commands] == ["ACCEPTED"]
    assert any("confirmed by heartbeat" in t for _, t in failsafe_run.seen_statustexts)
    assert failsafe_run.peers[0].custom_mode == 2


@pytest.mark.realtime
def test_the_daemon_records_its_own_tlog(failsafe_run, tmp_path):
    run_dir = failsafe_run.daemon.recorder.run_dir
    assert run_dir is not None and run_dir.parent == Path(failsafe_run.daemon.settings.record.dir)
    kinds = {m.get_type() for _, m in read_tlog(run_dir / "flight.tlog")}
    assert {"GPS_RAW_INT", "ATTITUDE", "HEARTBEAT", "STATUSTEXT", "COMMAND_LONG", "COMMAND_ACK"} <= kinds


# The three runs below are about what is commanded once spoofing is declared, not how soon: they fly the
# long attack (65 s of flight, not 38) and end at their outcome, so that a daemon short of CPU on a busy
# machine (31 of 213 frames dropped in one fresh-clone run) still declares before the flight's end.


@pytest.mark.realtime
def test_a_withheld_ack_is_retried_with_confirmation_incremented(long_attack, tmp_path):
    run = run_daemon(
        long_attack,
        tmp_path,
        cfg={"failsafe.action": "mode", "failsafe.mode": "GUIDED_NOGPS"},
        peer_kw={"withhold_acks": 1},
        until=confirmed,
    )
    modes = [c for c in run.seen_commands if c.command == 176]
    assert [c.confirmation for c in modes] == [0, 1]
    assert all(c.param2 == 20 for c in modes)
    assert run.stats.commands[0].result == "ACCEPTED" and run.stats.commands[0].attempts == 2


@pytest.mark.realtime
def test_no_command_while_disarmed(long_attack, tmp_path):
    run = run_daemon(
        long_attack,
        tmp_path,
        cfg={"failsafe.action": "mode"},
        peer_kw={"armed": False},
        until=then_for(both(declared, said("disarmed")), 1.0),
    )
    assert [c for c in run.seen_commands if c.command != 511] == []
    assert any("disarmed" in t for _, t in run.seen_statustexts)
    assert any("GPS SPOOFING" in t for _, t in run.seen_statustexts)


@pytest.mark.realtime
def test_ekf_source_set_command(long_attack, tmp_path):
    run = run_daemon(
        long_attack,
        tmp_path,
        cfg={"failsafe.action": "ekf_source_set", "failsafe.source_set": 2},
        until=then_for(lambda stats: bool(stats.commands), 1.0),
    )
    cmds = [c for c in run.seen_commands if c.command != 511]
    assert len(cmds) == 1 and cmds[0].command == 42007 and cmds[0].param1 == 2


@pytest.fixture(scope="module")
def clean_run(clean, tmp_path_factory):
    """A clean flight with the failsafe armed and random bytes sprayed at the daemon's port."""
    return run_daemon(
        clean, tmp_path_factory.mktemp("clean_run"), cfg={"failsafe.action": "mode"}, garbage=True
    )


@pytest.mark.realtime
def test_nothing_at_all_on_a_clean_flight(clean_run):
    run = clean_run
    assert [c for c in run.seen_commands if c.command != 511] == []
    assert [t for s, t in run.seen_statustexts if s <= 3] == []
    assert run.stats.declared == 0 and run.stats.windows > 5
    assert run.daemon._reader is not None and run.daemon._reader.bad_data > 0


@pytest.mark.realtime
def test_calibrate_from_a_recorded_run(clean_run, tmp_path):
    """A clean run as the daemon recorded it is all `calibrate` needs."""
    run_dir = clean_run.daemon.recorder.run_dir
    out = tmp_path / "airframe.yaml"
    config = run_dir / "config.yaml"
    assert main(["calibrate", str(run_dir), "--config", str(config), "--out", str(out)]) == 0
    text = out.read_text()
    assert "1 clean flight(s)" in text and "declarations on these flights with it: 0" in text
    assert (
        main(
            [
                "replay",
                str(run_dir),
                "--config",
                str(config),
                "--out",
                str(tmp_path / "r"),
                "--no-plots",
            ]
        )
        == 0
    )


@pytest.mark.realtime
def test_a_restart_of_the_autopilot_mid_flight_is_survived(attack, tmp_path):
    # the autopilot goes away for 2.5 s (10 s of flight) early on: 1.5 s beyond the 1 s link timeout,
    # three of the daemon's 0.5 s supervision ticks, so the loss is seen however the ticks fall. Not
    # recording, as a drone without a card runs: the reader skips the datagrams of ids nobody reads by
    # their header, and what it keeps is still all the daemon needs to judge
    run = run_daemon(
        attack,
        tmp_path,
        restart_at_s=1.0,
        gap_s=2.5,
        cfg={"mavlink.link_timeout_s": 1.0, "record.enabled": False},
        until=both(said("recovered"), declared),
    )
    assert len(run.peers) == 2
    assert any("recovered" in t for _, t in run.peers[1].seen.statustexts)
    assert run.peers[1].seen.heartbeats  # the daemon kept beating to the new autopilot
    assert run.stats.declared >= 1  # and kept judging after the gap
    reader = run.daemon._reader
    assert reader is not None and reader.keep is not None and reader.stats.ignored > 0


@pytest.mark.realtime
def test_against_an_autopilot_as_strict_as_ardupilot(attack, tmp_path):
    """Boot on connection, nothing streamed unasked, GNSS_INTEGRITY refused: the daemon still declares
    and asks for the refused stream once, however often it re-asserts the rest (`test_bench_sitl.py` arms
    the strict autopilot and sees the daemon's mode command confirmed)."""
    strict = StrictArduPilot()
    run = run_daemon(
        attack,
        tmp_path,
        transport="tcp",
        # not recording: over a stream the reader decodes each frame and lets go the ids nobody reads
        cfg={"failsafe.action": "mode", "record.enabled": False},
        peer_kw={"strict": strict},
    )
    reader = run.daemon._reader
    assert reader is not None and reader.keep is not None and reader.stats.ignored > 0
    ap = run.peers[0]
    asked = [i for i, _ in ap.seen.message_intervals]
    assert asked.count(mav.MAVLINK_MSG_ID_ATTITUDE) >= 2  # re-asserted at least once
    assert asked.count(mav.MAVLINK_MSG_ID_GNSS_INTEGRITY) == 1
    assert ap.texts_sent == ["No ap_message for mavlink id (441)"]
    warnings = [t for sev, t in ap.seen.statustexts if "refused" in t]
    assert warnings == []  # an optional stream: done without, in the log only
    assert run.stats.declared >= 1
    assert any("vehicle disarmed" in t for _, t in ap.seen.statustexts)  # nobody armed it


@pytest.mark.realtime
def test_tcp_link(clean, tmp_path):
    run = run_daemon(clean, tmp_path, transport="tcp", until=windows(6))
    assert run.peers[0].seen.heartbeats and run.stats.windows > 5


@pytest.mark.realtime
def test_sd_notify_ready_and_watchdog(clean, tmp_path):
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    got: list[str] = []
    done = threading.Event()

    def listen() -> None:  # systemd's side: read as the daemon writes
        while not done.is_set():
            try:
                got.append(sock.recv(4096).decode())
            except TimeoutError:
                continue

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    run_daemon(clean, tmp_path, notifier=SystemdNotifier(path), until=windows(3))
    time.sleep(0.3)
    done.set()
    t.join()
    assert got[0].startswith("READY=1")
    assert "WATCHDOG=1" in got and any(g.startswith("STATUS=") for g in got) and got[-1] == "STOPPING=1"


@pytest.mark.parametrize(
    "text,needle",
    [
        ("mavlink:\n  conect: udp:1\n", "unknown key 'mavlink.conect'"),
        ("failsafe:\n  action: land_now\n", "failsafe.action: got 'land_now'"),
        ("failsafe:\n  action: mode\n  mode: NOPE\n", "'NOPE' is not an ArduPilot mode"),
        ("mavlink:\n  component_id: 255\n", "never 255"),
        ("camera:\n  source: webcam\n", "camera.source: got 'webcam'"),
        ("failsafe:\n  require_armed: maybe\n", "'failsafe.require_armed' must be true or false"),
    ],
)
def test_the_daemon_does_not_start_half_configured(tmp_path, caplog, text, needle):
    f = tmp_path / "config.yaml"
    f.write_text(text)
    assert main(["run", "--config", str(f)]) == 2
    assert needle in caplog.text and str(f) in caplog.text


@pytest.mark.realtime
def test_a_recorded_run_replays_to_the_same_declarations(failsafe_run, tmp_path):
    """The daemon's recording (tlog, MJPG segments as the camera delivered them, frame times, config)
    replayed with no other argument: the live declarations again, at the same keyframes."""
    run_dir = failsafe_run.daemon.recorder.run_dir
    assert run_dir is not None and failsafe_run.daemon.recorder.stats.failure == ""
    names = {p.name for p in run_dir.iterdir()}
    assert names >= {"run.json", "config.yaml", "flight.tlog", "windows.csv", "events.jsonl"}
    assert {"video-0000.avi", "video-0000.times.csv"} <= names
    live = [e.payload.change for e in failsafe_run.stats.events if e.type == "spoofing_declared"]
    assert live
    assert failsafe_run.daemon.camera.capped == 0  # 10 fps, under the cap
    assert not any("CPU short" in t for _, t in failsafe_run.seen_statustexts)
    assert main(["replay", str(run_dir), "--out", str(tmp_path / "r"), "--no-plots"]) == 0
    replayed = [
        json.loads(line)
        for line in (tmp_path / "r" / "events.jsonl").read_text().splitlines()
        if '"spoofing_declared"' in line
    ]
    assert [d["center_index"] for d in replayed] == [c.center_index for c in live]
    recorded = [
        json.loads(line)
        for line in (run_dir / "events.jsonl").read_text().splitlines()
        if '"spoofing_declared"' in line
    ]
    assert [d["center_index"] for d in recorded] == [c.center_index for c in live]


@pytest.mark.realtime
def test_the_live_camera_clock_is_estimated_and_reported(tmp_path):
    """Three 90 degree turns: the daemon matches the camera's rotation against ATTITUDE yaw and tells
    the ground station the camera's offset (small here: camera and autopilot share the companion's
    clock, as on a real companion, where it is the camera's latency)."""
    survey = small_flight(
        tmp_path / "f",
        "survey",
        **{"flight.legs": [[0.0, 100.0], [80.0, 100.0], [80.0, 0.0], [160.0, 0.0]], "flight.hover_s": 1.0},
    )
    # the last turn ends with the flight: the estimate may come a few seconds after the camera's last frame
    run = run_daemon(survey, tmp_path, until=said("VOSPOOF camera clock "), drain_s=6.0)
    clock = [e.payload for e in run.stats.events if e.type == "clock_offset_estimated"]
    assert len(clock) == 1 and clock[0].observable, clock
    assert abs(clock[0].offset_s) < 0.15
    assert any(t.startswith("VOSPOOF camera clock ") for _, t in run.seen_statustexts)


def test_the_reader_lets_go_what_the_daemon_does_not_read(clean):
    """Not recording, the reader is told the ids the daemon reads: the EKF's reports beside each
    GLOBAL_POSITION_INT go undecoded, unless camera_nav reads them; recording, every message is kept."""
    from vospoof_companion.camera.live import PacedFileCamera
    from vospoof_companion.config import load_config
    from vospoof_companion.daemon.app import Daemon
    from vospoof_companion.mavlink.messages import message_id

    def kept(overrides: dict) -> frozenset[int] | None:
        cfg = load_config(clean.out_dir / "replay.yaml", overrides)
        return Daemon(cfg, "test", camera=PacedFileCamera(clean.video))._read_ids()

    ids = kept({"record.enabled": False})
    assert ids is not None
    read = ("HEARTBEAT", "COMMAND_ACK", "ATTITUDE", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "SYSTEM_TIME")
    assert {message_id(k) for k in (*read, "GNSS_INTEGRITY", "DISTANCE_SENSOR")} <= ids
    assert not {message_id("LOCAL_POSITION_NED"), message_id("EKF_STATUS_REPORT")} & ids
    nav = kept({"record.enabled": False, "failsafe.action": "camera_nav"})
    assert nav is not None and message_id("LOCAL_POSITION_NED") in nav
    assert kept({"record.enabled": True}) is None


def test_the_watchdog_is_fed_only_while_the_camera_and_reader_threads_run(clean, tmp_path):
    """A dead camera thread or reader thread starves systemd's watchdog, so systemd restarts the daemon
    (the loop itself feeding it would hide a blind or deaf daemon)."""
    from vospoof_companion.camera.live import PacedFileCamera
    from vospoof_companion.config import load_config
    from vospoof_companion.daemon.app import Daemon

    class Thread:
        def __init__(self, alive: bool) -> None:
            self.alive = alive

        def is_alive(self) -> bool:
            return self.alive

    cfg = load_config(clean.out_dir / "replay.yaml", {"record.enabled": False})
    camera = PacedFileCamera(clean.video)
    d = Daemon(cfg, "test", camera=camera)
    d._reader = Thread(True)  # type: ignore[assignment]
    assert not d._threads_alive()  # the camera's thread never started (or died)
    camera._thread = Thread(True)  # type: ignore[assignment]
    assert d._threads_alive()
    d._reader = Thread(False)  # type: ignore[assignment]
    assert not d._threads_alive()
