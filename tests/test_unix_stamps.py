"""GPS_RAW_INT stamped in Unix time (some receivers' firmware): such a stamp is not a time base, but the
stream guard still holds it to moving forward, so old fixes sent again from another socket are refused."""

import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.daemon.telemetry_guard import StreamGuard
from vospoof_companion.mavlink.messages import boot_time_s, stream_stamp_s
from vospoof_companion.mavlink.tlog import read_tlog

from daemon_harness import SPEED, run_daemon

UNIX0 = 1_780_000_000.0  # 2026


def fix(unix_s: float, i: int):
    return mavlink.MAVLink_gps_raw_int_message(
        int(unix_s * 1e6), 3, 473_977_000 + 10 * i, 85_456_000, 500_000, 70, 120, 1000, 0, 14
    )


def test_old_unix_stamped_fixes_cycling_back_are_refused():
    """A genuine 5 Hz stream stamped in Unix time; 20 s in, 200 copies of its first 51 fixes (its first
    10 s) at 10/s, cycling: every copy refused as stale, every genuine fix taken."""
    genuine = [(UNIX0 + j / 5, fix(UNIX0 + j / 5, j)) for j in range(5 * 60)]
    assert boot_time_s(genuine[0][1]) is None  # not a time base: stamped by arrival
    assert stream_stamp_s(genuine[0][1]) == pytest.approx(UNIX0)
    old = [m for _, m in genuine[:51]]
    arrivals = [(t + 0.12, "genuine", m) for t, m in genuine]
    arrivals += [(UNIX0 + 20 + k / 10, "copy", old[k % len(old)]) for k in range(200)]
    g = StreamGuard()
    taken = {"genuine": 0, "copy": 0}
    for rx, who, m in sorted(arrivals, key=lambda a: a[0]):
        taken[who] += g.accept("GPS_RAW_INT", stream_stamp_s(m), rx)
    assert taken == {"genuine": len(genuine), "copy": 0}
    assert g.refused == {"GPS_RAW_INT stale": 200}


def test_a_stamp_less_fix_is_not_judged_by_time():
    assert stream_stamp_s(fix(0.0, 0)) is None  # time_usec 0: no stamp at all


@pytest.mark.realtime
def test_old_unix_stamped_fixes_from_another_socket_raise_no_alarm(clean, tmp_path):
    """The autopilot's receiver stamps GPS_RAW_INT in Unix time; 12 s into a clean flight another socket
    sends 200 of the flight's first 10 s of fixes (51 distinct), at 10/s of flight time, with the Unix
    stamps they had. Before the guard read Unix stamps this flight was declared spoofing (SEDCP 15.7)."""
    records = [(t, m) for t, m in read_tlog(clean.tlog) if m.get_type() == "GPS_RAW_INT"]
    t0 = records[0][0]
    first = [m for t, m in records if t - t0 <= 10.2]
    assert len(first) == 51

    def replay_attack(port: int, stop: threading.Event) -> None:
        start = time.time() + 1.0  # the harness starts the flight a second after it starts us
        stamps = [start + (t - t0) / SPEED for t, _ in records[: len(first)]]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            if stop.wait(1.0 + 12.0 / SPEED):
                return
            for k in range(200):
                m = first[k % len(first)]
                m.time_usec = int(stamps[k % len(first)] * 1e6)
                s.sendto(bytes(m.pack(mav)), ("127.0.0.1", port))
                if stop.wait(0.1 / SPEED):  # 10 a second of flight time
                    return

    run = run_daemon(clean, tmp_path, peer_kw={"gps_unix_time": True}, intruder=replay_attack)
    refused = run.daemon.guard.refused
    fired = [e.payload.change.fired for e in run.stats.events if e.type == "spoofing_declared"]
    assert run.stats.declared == 0 and run.stats.windows > 5, (fired, refused)
    assert refused["GPS_RAW_INT stale"] >= 150, refused
