"""PX4 end to end: `simulate` plays a PX4 multicopter (with the receiver's GNSS_INTEGRITY), the simulated
autopilot answers as PX4 over a loopback socket, replay reads the receiver's flag from the tlog, and the
daemon commands PX4's ALTCTL on a declaration and refuses at connection what PX4 cannot do."""

import json
import time

import pytest
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav
from vospoof_companion.config import load_config
from vospoof_companion.daemon import supervision
from vospoof_companion.daemon.streams import StreamRequests
from vospoof_companion.mavlink import DIALECT
from vospoof_companion.mavlink.autopilots import PX4, mode_command, mode_name
from vospoof_companion.mavlink.commands import CommandResult
from vospoof_companion.mavlink.connection import local_address
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.replay.replay import replay, summary
from vospoof_companion.sim.autopilot import SimAutopilot

from daemon_harness import both, confirmed, run_daemon, said, then_for

RECEIVER = [[0.0, "NOT_SPOOFED"], [20.0, "DETECTED"]]
ALTCTL = mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL << 16


@pytest.mark.realtime
def test_simulate_plays_a_px4_multicopter_with_gnss_integrity(px4_attack):
    msgs = list(read_tlog(px4_attack.tlog))
    hb = [m for _, m in msgs if m.get_type() == "HEARTBEAT"]
    assert hb and all(m.autopilot == PX4 and m.type == mav.MAV_TYPE_QUADROTOR for m in hb)
    assert {mavutil.mode_string_v10(m) for m in hb} == {"MISSION"}
    assert all(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED for m in hb)
    t0 = msgs[0][0]
    states = [(t - t0, m.spoofing_state) for t, m in msgs if m.get_type() == "GNSS_INTEGRITY"]
    assert len(states) >= 35
    assert {s for t, s in states if t < 19.5} == {mav.GPS_SPOOFING_STATE_NOT_SPOOFED}
    assert {s for t, s in states if t > 20.5} == {mav.GPS_SPOOFING_STATE_DETECTED}


def replay_events(flight, out, **overrides):
    cfg = load_config(flight.out_dir / "replay.yaml", overrides)
    r = replay(flight.tlog, cfg, out, video=flight.video, show_progress=False, plots=False)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    return r, events


@pytest.mark.realtime
def test_replay_shows_the_receivers_transitions_in_events_jsonl(px4_attack, tmp_path):
    r, events = replay_events(px4_attack, tmp_path)
    receiver = [(e["state"], e["was"]) for e in events if e["type"] == "gnss_spoofing_state"]
    assert receiver == [("NOT_SPOOFED", None), ("DETECTED", "NOT_SPOOFED")]
    detected = next(e for e in events if e["type"] == "gnss_spoofing_state" and e["state"] == "DETECTED")
    assert abs(detected["time_unix_s"] - (px4_attack.onset_unix_s + 2.0)) < 0.2  # 20 s into the flight
    assert "GNSS_INTEGRITY from receiver 0" in summary(r) and "1 transitions" in summary(r)
    assert len(r.declarations) == 1  # the camera declares by itself: the vote is off by default
    assert "gnss_spoofing" not in r.declarations[0].payload.change.measures


@pytest.mark.realtime
@pytest.mark.parametrize(
    "overrides,declared",
    [
        ({}, False),  # off by default
        ({"detector.declare.measures": ["sedcp", "course", "speed", "gnss_spoofing"]}, True),
        ({"detector.declare.measures": ["sedcp", "gnss_spoofing"], "detector.declare.combine": "all"}, False),
    ],
)
def test_with_the_vote_the_receivers_flag_declares_as_configured(px4_clean, tmp_path, overrides, declared):
    _, events = replay_events(px4_clean, tmp_path, **overrides)
    decl = [e for e in events if e["type"] == "spoofing_declared"]
    assert bool(decl) is declared
    if declared:
        assert decl[0]["measures"] == ["gnss_spoofing"]
        assert decl[0]["fired"]["gnss_spoofing"]["value"] == mav.GPS_SPOOFING_STATE_DETECTED
        start = yaml.safe_load((px4_clean.out_dir / "scenario.yaml").read_text())["start_unix_s"]
        assert decl[0]["time_unix_s"] > start + 20.0  # after the receiver's DETECTED, not before
    assert sum(1 for e in events if e["type"] == "gnss_spoofing_state") == 2


@pytest.mark.realtime
def test_a_log_without_gnss_integrity_says_so(short_clean, tmp_path):
    r, _ = replay_events(short_clean, tmp_path / "r")
    assert "no GNSS_INTEGRITY in the log" in summary(r)


@pytest.mark.realtime
def test_the_simulated_px4_answers_as_px4(px4_attack):
    peer = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", source_system=1, source_component=191, dialect=DIALECT
    )
    address = local_address(peer)  # port 0: the one it got
    assert address is not None
    ap = SimAutopilot(px4_attack.tlog, f"udpout:127.0.0.1:{address[1]}", speed=4.0).start()
    try:

        def command(cmd, *params):
            p = list(params) + [0.0] * (7 - len(params))
            peer.mav.command_long_send(1, 1, cmd, 0, *p)
            end = time.time() + 3
            while time.time() < end:
                m = peer.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
                if m is not None and m.command == cmd:
                    return m.result
            return None

        def heartbeat_mode():
            deadline = time.time() + 3
            while time.time() < deadline:  # skip heartbeats sent before the command took effect
                m = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if m is not None and m.custom_mode == ap.custom_mode:
                    return m.custom_mode
            return None

        assert peer.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        altctl = mode_command(PX4, mav.MAV_TYPE_QUADROTOR, "ALTCTL")
        assert altctl is not None
        assert command(mav.MAV_CMD_DO_SET_MODE, *altctl.params) == mav.MAV_RESULT_ACCEPTED
        assert heartbeat_mode() == ALTCTL and mode_name(PX4, 2, ALTCTL) == "ALTCTL"
        # ArduPilot's GUIDED_NOGPS (custom mode 20): PX4 acknowledges it, and nothing changes
        assert command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 20) == 0
        assert ap.custom_mode == ALTCTL
        interval = mav.MAV_CMD_SET_MESSAGE_INTERVAL
        assert command(interval, mav.MAVLINK_MSG_ID_GPS_RAW_INT, 2e5) == mav.MAV_RESULT_ACCEPTED
        assert command(interval, mav.MAVLINK_MSG_ID_SIMSTATE, 1e5) == mav.MAV_RESULT_FAILED
    finally:
        ap.stop()
        peer.close()


@pytest.fixture(scope="module")
def px4_run(px4_attack, tmp_path_factory):
    return run_daemon(
        px4_attack,
        tmp_path_factory.mktemp("px4_run"),
        cfg={"failsafe.action": "mode"},
        until=then_for(both(confirmed, said("spoofing DETECTED")), 1.0),
    )


def told(run):
    """What the ground station read, chunks joined (a long STATUSTEXT comes in 50-character chunks)."""
    return "".join(t for _, t in run.seen_statustexts)


@pytest.mark.realtime
def test_a_declaration_on_px4_sends_altctl_as_px4_expects_and_sees_it_confirmed(px4_run):
    modes = [c for c in px4_run.seen_commands if c.command == mav.MAV_CMD_DO_SET_MODE]
    assert len(modes) == 1
    assert int(modes[0].param1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert (modes[0].param2, modes[0].param3) == (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0)
    assert [c.result for c in px4_run.stats.commands] == ["ACCEPTED"]
    assert px4_run.peers[0].custom_mode == ALTCTL
    text = told(px4_run)
    assert "VOSPOOF PX4 QUADROTOR: failsafe mode ALTCTL" in text  # at connection
    assert "VOSPOOF failsafe: spoofing declared: mode ALTCTL" in text
    assert "VOSPOOF failsafe mode confirmed by heartbeat" in text and "ALT_HOLD" not in text


@pytest.mark.realtime
def test_the_receivers_transitions_reach_the_ground_station(px4_run):
    seen = px4_run.seen_statustexts
    assert (6, "VOSPOOF GNSS receiver 0: spoofing NOT_SPOOFED") in seen
    assert "VOSPOOF GNSS receiver 0: spoofing DETECTED (was NOT_SPOOFED)" in told(px4_run)
    assert any(s == mav.MAV_SEVERITY_CRITICAL and "spoofing DETECTED" in t for s, t in seen)
    assert "no receiver spoofing flag" not in told(px4_run)
    requested = {m for m, _ in px4_run.peers[0].seen.message_intervals}
    assert mav.MAVLINK_MSG_ID_GNSS_INTEGRITY in requested


@pytest.mark.realtime
@pytest.mark.parametrize(
    "cfg,line",
    [
        (
            {"failsafe.action": "mode", "failsafe.px4_mode": "GUIDED_NOGPS"},
            "VOSPOOF PX4 QUADROTOR: failsafe refused: GUIDED_NOGPS is not a mode of PX4 QUADROTOR "
            "(failsafe.px4_mode)",
        ),
        (
            {"failsafe.action": "ekf_source_set"},
            "VOSPOOF PX4 QUADROTOR: failsafe refused: ekf_source_set is ArduPilot's; "
            "PX4 has no EKF source sets",
        ),
    ],
)
def test_what_px4_cannot_do_is_refused_at_connection(px4_short, tmp_path, monkeypatch, cfg, line):
    """At connection, over an in-process pair, the receiver's wait shortened: a rule, not a flight."""
    monkeypatch.setattr(supervision, "RECEIVER_WAIT_S", 0.5)
    run = run_daemon(
        px4_short,
        tmp_path,
        transport="pair",
        cfg=cfg,
        until=both(said("failsafe refused"), said("no receiver spoofing flag")),
    )
    assert line in told(run)
    assert (mav.MAV_SEVERITY_ERROR, line[:50]) in run.seen_statustexts
    assert [c for c in run.seen_commands if c.command != mav.MAV_CMD_SET_MESSAGE_INTERVAL] == []
    assert (
        mav.MAV_SEVERITY_INFO,
        "VOSPOOF no receiver spoofing flag (GNSS_INTEGRITY)",
    ) in run.seen_statustexts
    # this PX4 streams no GNSS_INTEGRITY, and says so: FAILED, noted once, without a STATUSTEXT
    assert run.daemon.streams.refused == {"GNSS_INTEGRITY": "FAILED"}
    assert "refused stream" not in told(run)


def test_a_refused_stream_is_reported_once_and_no_ack_is_no_refusal():
    s = StreamRequests({"GPS_RAW_INT": 5.0, "GNSS_INTEGRITY": 1.0})
    failed = CommandResult(mav.MAV_CMD_SET_MESSAGE_INTERVAL, False, "FAILED", 1)
    assert s.answered("GNSS_INTEGRITY", failed) and not s.answered("GNSS_INTEGRITY", failed)
    assert not s.answered("GPS_RAW_INT", CommandResult(mav.MAV_CMD_SET_MESSAGE_INTERVAL, False, "NO_ACK", 1))
    assert not s.answered("GPS_RAW_INT", CommandResult(mav.MAV_CMD_SET_MESSAGE_INTERVAL, True, "ACCEPTED", 1))
    assert s.refused == {"GNSS_INTEGRITY": "FAILED"}
