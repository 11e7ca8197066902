"""The daemon under an intruder on its port (loopback only): forged and stale telemetry, forged ACKs,
impostor autopilots, values off the globe. Each sender is a real UDP socket beside the simulated
autopilot, speaking valid MAVLink with the vehicle's system id."""

import math
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.config import load_config
from vospoof_companion.daemon.telemetry_guard import StreamGuard
from vospoof_companion.mavlink.messages import attitude_sample, autopilot_heartbeat, gps_sample
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.replay.replay import replay
from vospoof_companion.sim.scenario import load_scenario

from daemon_harness import SPEED, confirmed, run_daemon, then_for


def sender(port: int, system: int, component: int):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)

    def send(msg) -> None:
        sock.sendto(bytes(msg.pack(mav)), ("127.0.0.1", port))

    return sock, send


@pytest.mark.realtime
def test_stale_copies_of_the_vehicles_own_fixes_are_refused(clean, tmp_path):
    """200 valid GPS_RAW_INT of the flight's first seconds, sent again later from another socket (as a
    replay attack would): refused as stale and counted, no alarm."""
    old = [m for _, m in read_tlog(clean.tlog) if m.get_type() == "GPS_RAW_INT"][:200]
    boot0 = next(m.time_boot_ms for _, m in read_tlog(clean.tlog) if hasattr(m, "time_boot_ms")) / 1e3

    def replay_attack(port: int, stop: threading.Event) -> None:
        sock, send = sender(port, 1, 1)
        stop.wait(2.5 + 20.0 / SPEED)  # 20 s into the flight: the vehicle's own stream is well under way
        for m in old:
            m.time_usec = int((boot0 + (m.time_usec / 1e6 - boot0) / SPEED) * 1e6)  # as the autopilot stamps
            send(m)
            if stop.wait(0.01):
                break
        sock.close()

    run = run_daemon(clean, tmp_path, intruder=replay_attack)
    refused = run.daemon.guard.refused
    assert refused["GPS_RAW_INT stale"] + refused["GPS_RAW_INT ahead of the stream"] >= 150, refused
    fired = [e.payload.change.fired for e in run.stats.events if e.type == "spoofing_declared"]
    assert run.stats.declared == 0 and run.stats.windows > 5, (fired, refused)


@pytest.mark.realtime
def test_forged_acks_do_not_answer_and_the_failsafe_keeps_trying(long_attack, tmp_path):
    """The autopilot withholds its ACKs for a whole round of retries; meanwhile an intruder answers every
    DO_SET_MODE: from component 100, and from the autopilot's id but addressed to another ground
    station. Neither counts; the daemon waits, tries again, and the real ACK is the one taken."""

    def forge_acks(port: int, stop: threading.Event) -> None:
        _, from_gimbal = sender(port, 1, 100)
        _, from_ap = sender(port, 1, 1)
        while not stop.wait(0.05):
            accepted = mavlink.MAV_RESULT_ACCEPTED
            from_gimbal(
                mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, accepted, 0, 0, 1, 191)
            )
            from_ap(
                mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, accepted, 0, 0, 255, 190)
            )

    run = run_daemon(
        long_attack,
        tmp_path,
        cfg={"failsafe.action": "mode", "failsafe.mode": "ALT_HOLD"},
        peer_kw={"withhold_acks": 4},
        intruder=forge_acks,
        until=confirmed,
    )
    results = [c.result for c in run.stats.commands]
    assert results[0] == "NO_ACK" and results[-1] == "ACCEPTED", results
    assert run.daemon.acks.refused > 0
    texts = [t for _, t in run.seen_statustexts]
    assert sum("failsafe command NO_ACK" in t for t in texts) == 1  # said once, however many rounds
    assert any("confirmed by heartbeat" in t for t in texts), (texts, results)
    modes = [c for c in run.seen_commands if c.command == mavlink.MAV_CMD_DO_SET_MODE]
    assert len(modes) >= 5 and all(c.target_component == 1 for c in modes)


@pytest.mark.realtime
def test_impostor_autopilots_are_neither_followed_nor_commanded(attack, tmp_path):
    """Before the vehicle speaks, a second vehicle's autopilot (system 2) and a gimbal of ours claiming
    to be an autopilot (1/154) send HEARTBEATs: with mavlink.system_id 1, the daemon stays on 1/1,
    says once that system 2 is there, and commands only 1/1."""

    def impostors(port: int, stop: threading.Event) -> None:
        _, other = sender(port, 2, 1)
        _, gimbal = sender(port, 1, 154)
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )
        while not stop.wait(0.2):
            other(hb)
            gimbal(hb)

    run = run_daemon(
        attack,
        tmp_path,
        cfg={"failsafe.action": "mode", "failsafe.mode": "ALT_HOLD", "mavlink.system_id": 1},
        intruder=impostors,
        until=confirmed,
    )
    v = run.daemon.tracker.vehicle
    assert (v.system_id, v.component_id) == (1, 1)
    said = [line.text for line in run.stats.statustexts]  # sent (before the vehicle's GCS may be there)
    assert sum("another autopilot on the link: system 2" in t for t in said) == 1
    assert run.stats.declared >= 1
    modes = [c for c in run.seen_commands if c.command == mavlink.MAV_CMD_DO_SET_MODE]
    assert modes and all((c.target_system, c.target_component) == (1, 1) for c in modes)


def test_values_off_the_globe_are_no_fix_and_bad_attitudes_are_refused():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    fix = mavlink.MAVLink_gps_raw_int_message(1, 3, 2**31 - 1, 1_490_000_000, 500_000, 70, 120, 0, 0, 14)
    s = gps_sample(fix, 5.0)
    assert s.fix_type == 0 and math.isnan(s.lat_deg)  # no fix, never a 2000 km jump
    for roll, pitch, yaw in ((0.0, 0.0, math.inf), (0.0, 0.0, 4.0), (math.nan, 0.0, 0.0), (0.0, 2.0, 0.0)):
        assert attitude_sample(mavlink.MAVLink_attitude_message(1, roll, pitch, yaw, 0, 0, 0), 5.0) is None
    assert attitude_sample(mavlink.MAVLink_attitude_message(1, 0.1, -0.1, -3.0, 0, 0, 0), 5.0) is not None
    hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3
    )
    hb.pack(mav)
    assert autopilot_heartbeat(hb) is not None
    gimbal = mavlink.MAVLink(None, srcSystem=1, srcComponent=154)
    hb2 = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3
    )
    hb2.pack(gimbal)
    assert autopilot_heartbeat(hb2) is None  # component 154 is not the autopilot, whatever it claims


def test_the_stream_guard_refuses_stale_and_leaping_stamps_and_follows_a_reboot():
    g = StreamGuard()
    t0 = time.time()
    assert g.accept("GPS_RAW_INT", 100.0, t0)
    assert g.accept("GPS_RAW_INT", 100.2, t0 + 0.2)
    assert not g.accept("GPS_RAW_INT", 99.0, t0 + 0.3)  # an old copy
    assert not g.accept("GPS_RAW_INT", 500.0, t0 + 0.4)  # 400 s ahead of 0.2 s of our clock
    assert g.accept("GPS_RAW_INT", 100.4, t0 + 0.4)
    assert g.accept("GPS_RAW_INT", 2.0, t0 + 4.0)  # nothing for 3.6 s: the autopilot rebooted
    assert g.refused == {"GPS_RAW_INT stale": 1, "GPS_RAW_INT ahead of the stream": 1}


def naive_fastest(offsets: list[tuple[float, float]], now: float, settle_s: float) -> float:
    """The stream's clock mapping by its definition: a scan of the minute kept."""
    settled = [d for t, d in offsets if t <= now - settle_s]
    return min(settled) if settled else min(d for _, d in offsets)


@pytest.mark.parametrize("seed", range(6))
def test_the_stream_guard_s_sliding_minimum_is_the_scan_s(seed):
    """The guard keeps the smallest settled offset as a sliding minimum instead of scanning the last
    minute at every message; it must give what the scan gives: a jittery stream, copies ahead, gaps, a
    wall clock stepped back (where it scans)."""
    rng = np.random.default_rng(seed)
    g = StreamGuard(window_s=20.0)
    rx, boot, kept, scanned = 1.8e9, 100.0, [], False
    for i in range(3000):
        dt = float(rng.choice([0.1, 0.1, 0.1, 0.02, 1.0]))
        rx += dt - (30.0 if seed % 2 and i == 1500 else 0.0)  # odd seeds: the clock steps back at 1500
        boot += 0.1 if dt != 1.0 else 1.0
        stamp = boot + float(rng.normal(0, 0.03)) + (0.5 if rng.random() < 0.02 else 0.0)
        st = g._streams.get("ATTITUDE")
        if st is not None and rx - st.rx < g.reset_after_s and len(st.offsets):
            assert st.fastest(rx, g.settle_s) == naive_fastest(list(st.offsets), rx, g.settle_s)
            scanned |= not st._ordered
        if g.accept("ATTITUDE", stamp, rx):
            kept.append(stamp)
    assert len(kept) > 1500 and g.refused  # it judged, and refused some
    assert scanned == (seed % 2 == 1)  # the clock stepped back: scanned (until the stream restarts)


@pytest.mark.realtime
def test_a_compass_step_the_camera_did_not_see_is_a_heading_fault_not_spoofing(
    simulate_sharing_video, tmp_path
):
    """ATTITUDE yaw steps 30 degrees mid-flight (an EKF yaw reset) while the vehicle flies straight:
    reported as a heading fault, the heading corrected by the step, no declaration. Without the check
    the same flight declares spoofing on course."""
    sc = load_scenario(
        "clean",
        {
            "camera.width": 320,
            "camera.height": 240,
            # 19 s past the step: without the check it declares 3.9 s after it
            "flight.legs": [[0.0, 650.0]],
            "compass.step_at_s": 50.0,
            "compass.step_deg": 30.0,
        },
    )
    flight = simulate_sharing_video(sc, tmp_path / "sim")  # long_attack's video: the camera saw no step
    cfg = load_config(flight.out_dir / "replay.yaml")
    r = replay(flight.tlog, cfg, tmp_path / "r", video=flight.video, show_progress=False, plots=False)
    faults = [e.payload for e in r.events if e.type == "heading_fault"]
    assert len(faults) == 1 and abs(faults[0].step_deg - 30.0) < 2.0
    assert r.declarations == []
    unchecked = load_config(flight.out_dir / "replay.yaml", {"pipeline.heading_step_deg": 360.0})
    r2 = replay(flight.tlog, unchecked, tmp_path / "r2", video=flight.video, show_progress=False, plots=False)
    assert r2.declarations and "course" in "".join(r2.declarations[0].payload.change.fired)


@pytest.mark.realtime
def test_signing_a_locked_down_autopilot_takes_the_mode_change_only_with_the_key(attack, tmp_path):
    """The simulated autopilot signs everything and refuses unsigned messages. With the passphrase the
    daemon's DO_SET_MODE is accepted and confirmed; without it the autopilot hears nothing from it."""
    from vospoof_companion.mavlink.signing import key_from_passphrase

    key = key_from_passphrase("vospoof test key")
    failsafe = {"failsafe.action": "mode", "failsafe.mode": "ALT_HOLD"}
    signed = run_daemon(
        attack,
        tmp_path / "signed",
        cfg={**failsafe, "mavlink.signing_passphrase": "vospoof test key", "mavlink.require_signed": True},
        peer_kw={"signing_key": key},
        until=confirmed,
    )
    assert [c.result for c in signed.stats.commands][-1] == "ACCEPTED"
    assert any("confirmed by heartbeat" in t for _, t in signed.seen_statustexts)
    unsigned = run_daemon(
        attack,
        tmp_path / "unsigned",
        cfg=failsafe,
        peer_kw={"signing_key": key},
        until=then_for(lambda stats: bool(stats.commands), 1.0),  # commanded, in vain
    )
    assert unsigned.peers[0].seen.heartbeats == [] and unsigned.peers[0].seen.commands == []
    assert unsigned.peers[0].custom_mode is None  # nothing it sent was taken


@pytest.mark.realtime
def test_values_off_the_globe_from_the_autopilot_itself_are_no_fix_not_spoofing(clean, tmp_path):
    """The vehicle's own link carries every 10th GPS_RAW_INT at latitude INT32_MAX and every 10th
    ATTITUDE with an infinite yaw (a broken receiver, a bad bridge): over loopback, no alarm, the
    attitudes refused and counted."""
    import dataclasses

    from vospoof_companion.mavlink.tlog import TlogWriter

    bad = tmp_path / "bad.tlog"
    n = {"GPS_RAW_INT": 0, "ATTITUDE": 0}
    with TlogWriter(bad, 1, 1) as w:
        for t, m in read_tlog(clean.tlog):
            kind = m.get_type()
            if kind in n:
                n[kind] += 1
                if n[kind] % 10 == 0 and kind == "GPS_RAW_INT":
                    m.lat = 2**31 - 1
                elif n[kind] % 10 == 0:
                    m.yaw = math.inf
            w.write(t, m)
    run = run_daemon(dataclasses.replace(clean, tlog=bad), tmp_path)
    assert run.stats.refused["ATTITUDE out of range"] >= 10
    assert run.stats.declared == 0 and run.stats.windows > 5
