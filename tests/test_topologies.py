"""Which hookups bring the daemon's alert to the ground station, with MAVProxy as the ground side.

The simulated autopilot forwards between its channels as ArduPilot does (`sim/routing.py`). MAVProxy
(from PyPI, headless: `--daemon --non-interactive`) is the ground station's link to it, and a pymavlink
ground station listens on MAVProxy's output. Everything is TCP on 127.0.0.1, so nothing binds another
address; MAVProxy is killed in a `finally` and every wait is bounded.
"""

import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink import mavutil

from daemon_harness import Links, free_port, run_daemon

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
pytestmark = pytest.mark.skipif(
    not Path(MAVPROXY).is_file(), reason="MAVProxy is not installed (the dev extra installs it)"
)
COMPANION = 191


class GroundStation:
    """A pymavlink ground station on a MAVProxy output: records the companion's messages."""

    def __init__(self, connect: str) -> None:
        self.connect = connect
        self.statustexts: list[str] = []
        self.named_values: list[str] = []
        self.autopilot_heartbeats = 0
        self.connected = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        deadline = time.time() + 20
        conn = None
        while conn is None and time.time() < deadline and not self._stop.is_set():
            try:  # MAVProxy takes a second or two to start listening
                conn = mavutil.mavlink_connection(self.connect, source_system=255, source_component=190)
            except OSError:
                time.sleep(0.2)
        if conn is None:
            return
        self.connected.set()
        try:
            while not self._stop.is_set():
                m = conn.recv_match(blocking=True, timeout=0.2)
                if m is None:
                    continue
                kind, comp = m.get_type(), m.get_srcComponent()
                if kind == "HEARTBEAT" and comp == 1:
                    self.autopilot_heartbeats += 1
                elif kind == "STATUSTEXT" and comp == COMPANION:
                    self.statustexts.append(m.text)
                elif kind == "NAMED_VALUE_FLOAT" and comp == COMPANION:
                    self.named_values.append(m.name)
        finally:
            conn.close()


@contextmanager
def mavproxy(tmp: Path, master: str, outs: list[str], gcs: GroundStation):
    """MAVProxy between the autopilot and the ground station, for as long as the block runs."""
    cmd = [sys.executable, MAVPROXY, f"--master={master}", *(f"--out={o}" for o in outs)]
    cmd += ["--daemon", "--non-interactive", f"--state-basedir={tmp}", "--nodtr"]
    env = {**os.environ, "HOME": str(tmp)}  # no ~/.mavinit.scr of the user's
    log = (tmp / "mavproxy.log").open("wb")
    proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        gcs.start()
        assert gcs.connected.wait(20), (tmp / "mavproxy.log").read_text()
        yield proc
    finally:
        gcs.stop()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def tcp_port() -> int:
    return free_port(socket.SOCK_STREAM)


@pytest.mark.realtime
def test_the_companion_on_its_own_autopilot_port_reaches_the_ground_station(attack, tmp_path):
    """The recommended hookup: GCS - MAVProxy - autopilot channel A; the daemon on channel B."""
    a, b, out = tcp_port(), tcp_port(), tcp_port()
    gcs = GroundStation(f"tcp:127.0.0.1:{out}")
    links = Links([f"tcpin:127.0.0.1:{a}", f"tcpin:127.0.0.1:{b}"], f"tcp:127.0.0.1:{b}")
    run = run_daemon(
        attack,
        tmp_path,
        links=links,
        ground=lambda: mavproxy(tmp_path, f"tcp:127.0.0.1:{a}", [f"tcpin:127.0.0.1:{out}"], gcs),
    )
    assert run.stats.declared == 1
    assert gcs.autopilot_heartbeats > 5  # the ground station was on the link throughout
    assert any("VOSPOOF" in t and "SPOOF" in t.upper() for t in gcs.statustexts), gcs.statustexts
    assert {"SEDCP", "HOD_AD", "HOD_TD"} <= set(gcs.named_values)


@pytest.mark.realtime
def test_the_companion_on_a_mavproxy_out_never_reaches_the_ground_station(attack, tmp_path):
    """The hookup that hides the alert: the daemon on a second MAVProxy --out."""
    a, out, companion = tcp_port(), tcp_port(), tcp_port()
    gcs = GroundStation(f"tcp:127.0.0.1:{out}")
    links = Links([f"tcpin:127.0.0.1:{a}"], f"tcp:127.0.0.1:{companion}")
    outs = [f"tcpin:127.0.0.1:{out}", f"tcpin:127.0.0.1:{companion}"]
    run = run_daemon(
        attack,
        tmp_path,
        links=links,
        ground=lambda: mavproxy(tmp_path, f"tcp:127.0.0.1:{a}", outs, gcs),
    )
    # the daemon worked and the autopilot heard it, through MAVProxy ...
    assert run.stats.declared == 1
    assert any("VOSPOOF" in t for _, t in run.seen_statustexts)
    assert gcs.autopilot_heartbeats > 5
    # ... but the ground station heard nothing of it
    assert gcs.statustexts == [] and gcs.named_values == []
