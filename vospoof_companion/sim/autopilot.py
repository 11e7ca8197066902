"""A simulated autopilot on a real MAVLink link: it replays a (simulated or recorded) tlog's telemetry
in time, `speed` times faster if asked (re-stamping every time field so the flight stays consistent),
and answers commands as ArduPilot would: COMMAND_ACK, and a DO_SET_MODE shows in its next HEARTBEAT.

Used by `vospoof-companion demo` and by the daemon's end-to-end tests; it prints (or records) what a
ground station on the link would see from the companion.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import vospoof_companion.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)
from vospoof_companion.mavlink.tlog import read_tlog

TELEMETRY = {"HEARTBEAT", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME", "SIMSTATE"}


@dataclass
class Seen:
    """What the autopilot (a ground station, really) saw from the companion."""

    heartbeats: list[Any] = field(default_factory=list)
    statustexts: list[tuple[int, str]] = field(default_factory=list)
    commands: list[Any] = field(default_factory=list)
    message_intervals: list[tuple[int, float]] = field(default_factory=list)
    named_values: list[tuple[str, float]] = field(default_factory=list)
    acks_sent: list[tuple[int, int]] = field(default_factory=list)


class SimAutopilot:
    def __init__(
        self,
        tlog: str | Path,
        connect: str,
        speed: float = 1.0,
        withhold_acks: int = 0,
        armed: bool | None = None,
        start_at_s: float = 0.0,
        start_wall: float | None = None,
        say: Callable[[str], None] | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.records = [(t, m) for t, m in read_tlog(tlog) if m.get_type() in TELEMETRY]
        self.connect, self.speed, self.withhold, self.armed = connect, speed, withhold_acks, armed
        self.start_at_s = start_at_s
        self.start_wall = start_wall
        self.say = say or (lambda s: None)
        self.clock = clock
        self.seen = Seen()
        self.custom_mode: int | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.finished = threading.Event()
        self.position = 0

    def start(self) -> SimAutopilot:
        self._thread = threading.Thread(target=self._run, name="sim-autopilot", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        conn = mavutil.mavlink_connection(
            self.connect, source_system=1, source_component=1, dialect="ardupilotmega"
        )
        try:
            self._replay(conn)
        finally:
            conn.close()
            self.finished.set()

    def _replay(self, conn: Any) -> None:
        if not self.records:
            return
        t0 = self.records[0][0]
        boot0 = next((m.time_boot_ms for _, m in self.records if hasattr(m, "time_boot_ms")), 0) / 1e3
        if self.start_wall is not None:  # a shared start with a paced camera keeps both on one timeline
            time.sleep(max(0.0, self.start_wall - self.clock()))
        start = (self.start_wall or self.clock()) - self.start_at_s / self.speed
        for i, (t, msg) in enumerate(self.records):
            if (t - t0) < self.start_at_s:
                continue
            self.position = i
            due = start + (t - t0) / self.speed
            while not self._stop.is_set():
                self._serve(conn)
                wait = due - self.clock()
                if wait <= 0:
                    break
                time.sleep(min(wait, 0.005))
            if self._stop.is_set():
                return
            self._send(conn, msg, boot0)
        end = self.clock() + 2.0
        while self.clock() < end and not self._stop.is_set():
            self._serve(conn)
            time.sleep(0.005)

    def _restamp(self, value_s: float, boot0: float) -> float:
        return boot0 + (value_s - boot0) / self.speed

    def _send(self, conn: Any, msg: Any, boot0: float) -> None:
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            msg.time_boot_ms = int(self._restamp(msg.time_boot_ms / 1e3, boot0) * 1e3)
        if kind == "GPS_RAW_INT" and msg.time_usec:
            msg.time_usec = int(self._restamp(msg.time_usec / 1e6, boot0) * 1e6)
        elif kind == "SYSTEM_TIME":
            msg.time_unix_usec = int(self.clock() * 1e6)
        elif kind == "HEARTBEAT":
            if self.custom_mode is not None:
                msg.custom_mode = self.custom_mode
            if self.armed is not None:
                armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                msg.base_mode = (msg.base_mode | armed) if self.armed else (msg.base_mode & ~armed)
        try:
            conn.mav.send(msg)
        except OSError:
            pass  # the companion is not listening (yet)

    def _serve(self, conn: Any) -> None:
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                return
            kind = m.get_type()
            if kind == "HEARTBEAT":
                if not self.seen.heartbeats:
                    self.say(
                        f"GCS sees  HEARTBEAT from {m.get_srcSystem()}/{m.get_srcComponent()}: "
                        f"MAV_TYPE {m.type} "
                        f"(ONBOARD_CONTROLLER), autopilot {m.autopilot} (INVALID), status {m.system_status}"
                    )
                elif m.system_status != self.seen.heartbeats[-1].system_status:
                    self.say(
                        f"GCS sees  HEARTBEAT status {self.seen.heartbeats[-1].system_status}"
                        f" -> {m.system_status}"
                    )
                self.seen.heartbeats.append(m)
            elif kind == "STATUSTEXT":
                text = m.text if isinstance(m.text, str) else m.text.decode("ascii", "replace")
                self.seen.statustexts.append((m.severity, text.rstrip("\0")))
                self.say(f"GCS sees  STATUSTEXT [{m.severity}] {text}")
            elif kind == "NAMED_VALUE_FLOAT":
                name = m.name if isinstance(m.name, str) else m.name.decode()
                self.seen.named_values.append((name.rstrip("\0"), m.value))
            elif kind == "COMMAND_LONG":
                self._command(conn, m)

    def _command(self, conn: Any, m: Any) -> None:
        self.seen.commands.append(m)
        if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.seen.message_intervals.append((int(m.param1), float(m.param2)))
            self._ack(conn, m, mavlink.MAV_RESULT_ACCEPTED)
            return
        self.say(
            f"GCS sees  COMMAND_LONG {m.command} params {m.param1:g},{m.param2:g} "
            f"confirmation {m.confirmation}"
        )
        if self.withhold > 0:
            self.withhold -= 1
            self.say("          (the autopilot withholds this ACK)")
            return
        if m.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(m.param2)
            self._ack(conn, m, mavlink.MAV_RESULT_ACCEPTED)
            self.say(f"autopilot COMMAND_ACK ACCEPTED; mode {self.custom_mode} in the next HEARTBEAT")
        else:
            self._ack(conn, m, mavlink.MAV_RESULT_ACCEPTED)

    def _ack(self, conn: Any, m: Any, result: int) -> None:
        self.seen.acks_sent.append((int(m.command), result))
        conn.mav.send(
            conn.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        )
