"""A simulated autopilot on a real MAVLink link: it replays a (simulated or recorded) tlog's telemetry
in time, `speed` times faster if asked (re-stamping every time field so the flight stays consistent),
and answers commands as the autopilot of the tlog's HEARTBEATs would:

- ArduPilot: COMMAND_ACK ACCEPTED; DO_SET_MODE's param2 is the next HEARTBEAT's custom_mode;
  SET_EKF_SOURCE_SET 1..3 ACCEPTED (else DENIED) and nothing else said, as ArduPilot; PARAM_REQUEST_READ
  of a parameter in `params` (ArduCopter's defaults for the EKF sources and VISO_TYPE unless given)
  answered with its PARAM_VALUE, an unknown one not at all; REQUEST_MESSAGE GPS_GLOBAL_ORIGIN answered
  with the first fix of the flight as the EKF origin. It fuses nothing, but beside each
  GLOBAL_POSITION_INT it reports EKF_STATUS_REPORT and LOCAL_POSITION_NED as ArduPilot's EKF would,
  on the GPS until a source set on ExternalNav is selected, then on the camera's VISION_POSITION_ESTIMATE
  (`ekf.py`; `ekf_follows` False: never, an EKF that rejects the camera).
- PX4: DO_SET_MODE is read as PX4's commander reads it (param1 base mode with
  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 main mode, param3 sub mode, each cast to uint8), and a known
  main/sub mode shows in the next HEARTBEAT as main << 16 | sub << 24; an unknown one is ACCEPTED and
  changes nothing, as PX4 does (only the HEARTBEAT tells). SET_MESSAGE_INTERVAL for a message it has
  no stream for (ArduPilot's own, such as SIMSTATE; development-dialect ones such as GNSS_INTEGRITY
  unless the tlog carries them) is FAILED, as PX4's MavlinkReceiver answers.

Given several connections (`connect` a list), it has one channel on each, as an autopilot has serial
ports: telemetry goes out on every channel, and what arrives on one is forwarded to the others by
ArduPilot's routing rules (`routing.py`), so a ground station on one channel hears a companion on another.
With `sitl` (`sitl.py`) it also plays what `bench-sitl` needs of ArduPilot SITL: SIMSTATE, the GPS glitch
parameters, arming, take-off and GUIDED targets (recorded, not flown: the flight is the replayed one).
With `strict` (`strict.py`) it is as unforgiving as ArduCopter: it boots only once its first channel is
connected to (and resets the mode at the end of its boot), streams nothing but HEARTBEAT that a channel
did not ask for, refuses GNSS_INTEGRITY, changes modes after a delay and arms and takes off only where
ArduCopter does.

Used by `vospoof-companion demo` and by the daemon's end-to-end tests; it prints (or records) what a
ground station on the link would see from the companion.
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav
from pymavlink.dialects.v20 import ardupilotmega, common, development

from vospoof_companion.mavlink import DIALECT  # (MAVLINK20 before pymavlink)
from vospoof_companion.mavlink.autopilots import mode_name, px4_custom_mode
from vospoof_companion.mavlink.connection import local_address
from vospoof_companion.mavlink.pair import PairEnd
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.sim.ekf import SimEkf
from vospoof_companion.sim.routing import Router
from vospoof_companion.sim.sitl import SitlSim
from vospoof_companion.sim.strict import ChannelStreams, StrictArduPilot, StrictState

TELEMETRY = {
    "HEARTBEAT",
    "GPS_RAW_INT",
    "GLOBAL_POSITION_INT",
    "ATTITUDE",
    "SYSTEM_TIME",
    "SIMSTATE",
    "GNSS_INTEGRITY",
}

PX4_MAIN_MODES = {main for _, main, _ in mavutil.px4_map.values()}
# messages PX4 has no stream for: ArduPilot's own, and the development dialect's unless this build (the
# tlog replayed) sends them
ARDUPILOT_ONLY = frozenset(ardupilotmega.mavlink_map) - frozenset(common.mavlink_map)
DEVELOPMENT_ONLY = frozenset(development.mavlink_map) - frozenset(common.mavlink_map)
PX4_MODES = {(main, sub) for _, main, sub in mavutil.px4_map.values()}


# the longest the peer sleeps between looks at its channels and its timers (the strict boot, a delayed
# mode change): its messages are due every 10-25 ms anyway
IDLE_MAX_S = 0.02


@dataclass
class Seen:
    """What the autopilot (a ground station, really) saw from the companion."""

    heartbeats: list[Any] = field(default_factory=list)
    statustexts: list[tuple[int, str]] = field(default_factory=list)
    commands: list[Any] = field(default_factory=list)
    message_intervals: list[tuple[int, float]] = field(default_factory=list)
    named_values: list[tuple[str, float]] = field(default_factory=list)
    acks_sent: list[tuple[int, int]] = field(default_factory=list)
    targets: list[Any] = field(default_factory=list)  # GUIDED SET_POSITION_TARGET_*
    source_sets: list[int] = field(default_factory=list)  # SET_EKF_SOURCE_SET accepted, in order
    vision: list[Any] = field(default_factory=list)  # VISION_POSITION/SPEED_ESTIMATE; ODOMETRY (PX4)
    param_reads: list[str] = field(default_factory=list)


# ArduCopter 4.x's defaults: source set 1 is GPS and compass, sets 2 and 3 are empty, no visual odometry
ARDUPILOT_PARAMS = {
    **{f"EK3_SRC1_{k}": v for k, v in (("POSXY", 3.0), ("VELXY", 3.0), ("POSZ", 1.0), ("YAW", 1.0))},
    **{f"EK3_SRC{n}_{k}": 0.0 for n in (2, 3) for k in ("POSXY", "VELXY", "POSZ", "YAW")},
    "VISO_TYPE": 0.0,
}
PX4_PARAMS = {"EKF2_EV_CTRL": 0.0}


class SimAutopilot:
    def __init__(
        self,
        tlog: str | Path,
        connect: str | PairEnd | Sequence[str | PairEnd],  # pymavlink strings, or an in-process pair's end
        speed: float = 1.0,
        withhold_acks: int = 0,
        armed: bool | None = None,
        start_at_s: float = 0.0,
        start_wall: float | None = None,
        say: Callable[[str], None] | None = None,
        clock: Callable[[], float] = time.time,
        signing_key: bytes | None = None,
        sitl: SitlSim | None = None,
        gps_unix_time: bool = False,
        params: dict[str, float] | None = None,
        strict: StrictArduPilot | None = None,
        ekf_follows: bool = True,
    ) -> None:
        self.sitl = sitl
        self.gps_unix_time = gps_unix_time  # GPS_RAW_INT.time_usec in Unix time, as some receivers stamp
        self.strict = None if strict is None else StrictState(strict)
        self.channel_streams: list[ChannelStreams] = []
        self.texts_sent: list[str] = []  # the autopilot's own STATUSTEXTs (strict: stream refusals)
        self.records = [(t, m) for t, m in read_tlog(tlog) if m.get_type() in TELEMETRY]
        self.connect, self.speed, self.withhold, self.armed = connect, speed, withhold_acks, armed
        self.start_at_s = start_at_s
        self.start_wall = start_wall
        self.say = say or (lambda s: None)
        self.signing_key = (
            signing_key  # sign everything, and refuse what is unsigned, as a locked-down autopilot
        )
        self.clock = clock
        self.seen = Seen()
        self.custom_mode: int | None = None
        heartbeats = [m for _, m in self.records if m.get_type() == "HEARTBEAT"]
        self.autopilot = int(heartbeats[0].autopilot) if heartbeats else mav.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.mav_type = int(heartbeats[0].type) if heartbeats else mav.MAV_TYPE_QUADROTOR
        sent = {int(m.get_msgId()) for _, m in self.records}
        px4 = self.autopilot == mav.MAV_AUTOPILOT_PX4
        self.params = {**(PX4_PARAMS if px4 else ARDUPILOT_PARAMS), **(params or {})}
        fix = next((m for _, m in self.records if m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3), None)
        self.origin = None if fix is None else (int(fix.lat), int(fix.lon), int(fix.alt))
        self.ekf = SimEkf(self.origin, self.params, ekf_follows)
        self.no_stream = (ARDUPILOT_ONLY | (DEVELOPMENT_ONLY - sent)) if px4 else frozenset()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._conns: list[Any] = []
        self.finished = threading.Event()
        self.position = 0
        self.router = Router(1)  # one per channel once the connections are open

    def start(self) -> SimAutopilot:
        """Open the channels (a listener is bound when this returns: `addresses`), then replay."""
        self._conns = self._open()
        self._thread = threading.Thread(target=self._run, name="sim-autopilot", daemon=True)
        self._thread.start()
        return self

    @property
    def addresses(self) -> list[tuple[str, int]]:
        """Each channel's own socket address (`tcpin:127.0.0.1:0` binds a free port: this is it)."""
        return [a for a in (local_address(c) for c in self._conns) if a is not None]

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5.0)

    def _open(self) -> list[Any]:
        channels = [self.connect] if isinstance(self.connect, (str, PairEnd)) else list(self.connect)
        conns = [
            c
            if isinstance(c, PairEnd)
            else mavutil.mavlink_connection(c, source_system=1, source_component=1, dialect=DIALECT)
            for c in channels
        ]
        for conn in conns:
            if self.signing_key is not None:
                conn.setup_signing(self.signing_key, sign_outgoing=True, allow_unsigned_callback=None)
                conn.mav.robust_parsing = True  # an unsigned message is bad data, not an exception
        return conns

    def _run(self) -> None:
        conns = self._conns
        self.router = Router(len(conns))
        self.channel_streams = [ChannelStreams() for _ in conns]
        try:
            self._replay(conns)
        finally:
            for conn in conns:
                conn.close()
            self.finished.set()

    def _replay(self, conns: list[Any]) -> None:
        if not self.records:
            return
        t0 = self.records[0][0]
        boot0 = next((m.time_boot_ms for _, m in self.records if hasattr(m, "time_boot_ms")), 0) / 1e3
        if self.start_wall is not None:  # a shared start with a paced camera keeps both on one timeline
            time.sleep(max(0.0, self.start_wall - self.clock()))
        start_wall = self.start_wall or self.clock()
        if self.strict is not None:
            contact = self._await_contact(conns)
            if contact is None:
                return
            start_wall = max(start_wall, contact)
        start = start_wall - self.start_at_s / self.speed
        for i, (t, msg) in enumerate(self.records):
            if (t - t0) < self.start_at_s:
                continue
            self.position = i
            due = start + (t - t0) / self.speed
            while not self._stop.is_set():
                self._serve(conns)
                wait = due - self.clock()
                if wait <= 0:
                    break
                self._idle(conns, wait)
            if self._stop.is_set():
                return
            if self.sitl is not None:
                self.sitl.shift(msg)
            ardupilot = self.autopilot != mav.MAV_AUTOPILOT_PX4  # PX4 has no EKF_STATUS_REPORT
            ekf = self.ekf.reports(msg) if ardupilot and msg.get_type() == "GLOBAL_POSITION_INT" else []
            for m in [msg, *ekf]:
                self._send(conns, m, boot0, t)
            if self.sitl is not None and msg.get_type() == "ATTITUDE":
                truth = self.sitl.simstate(t)
                if truth is not None:
                    self._send(conns, truth, boot0, t)
        end = self.clock() + 2.0
        while self.clock() < end and not self._stop.is_set():
            self._serve(conns)
            self._idle(conns, end - self.clock())

    def _await_contact(self, conns: list[Any]) -> float | None:
        """Strict: silence until the first channel is connected to (TCP) or heard from; its time."""
        first = conns[0]
        while not self._stop.is_set():
            heard = self._serve(conns)
            listener = getattr(first, "listen", None) is not None
            if (listener and first.port is not None) or (not listener and heard):
                now = self.clock()
                assert self.strict is not None
                self.strict.contact(now)
                return now
            self._idle(conns, IDLE_MAX_S)
        return None

    def _idle(self, conns: list[Any], wait_s: float) -> None:
        """Until a channel has something to read, or `wait_s` (at most IDLE_MAX_S) has passed. Polling
        every 5 ms instead took 4 % of a core per simulated autopilot, most of a daemon test's own CPU."""
        fds = [fd for c in conns if isinstance(fd := getattr(c, "fd", None), int) and fd >= 0]
        timeout = max(0.0, min(wait_s, IDLE_MAX_S))
        try:
            if fds:
                select.select(fds, [], [], timeout)
                return
        except (OSError, ValueError):  # a channel closed under us: its next recv says so
            timeout = min(timeout, 0.005)
        time.sleep(timeout)

    def _restamp(self, value_s: float, boot0: float) -> float:
        return boot0 + (value_s - boot0) / self.speed

    def _send(self, conns: list[Any], msg: Any, boot0: float, t: float) -> None:
        """Re-stamp `msg` once, then send it on every channel (strict: on those that asked for it by
        `t`, the flight's time)."""
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            msg.time_boot_ms = int(self._restamp(msg.time_boot_ms / 1e3, boot0) * 1e3)
        if kind == "GPS_RAW_INT" and msg.time_usec:
            msg.time_usec = (
                int(self.clock() * 1e6)
                if self.gps_unix_time
                else int(self._restamp(msg.time_usec / 1e6, boot0) * 1e6)
            )
        elif kind == "SYSTEM_TIME":
            ahead = 0.0 if self.strict is None else self.strict.rules.system_time_offset_s
            msg.time_unix_usec = int((self.clock() + ahead) * 1e6)
        elif kind == "HEARTBEAT":
            if self.strict is not None:
                self.custom_mode, self.armed = self.strict.mode, self.strict.armed
                msg.system_status = self.strict.system_status()
            if self.custom_mode is not None:
                msg.custom_mode = self.custom_mode
            if self.armed is not None:
                armed = mav.MAV_MODE_FLAG_SAFETY_ARMED
                msg.base_mode = (msg.base_mode | armed) if self.armed else (msg.base_mode & ~armed)
        for channel, conn in enumerate(conns):
            if self.strict is not None:
                rules = self.strict.rules
                if not self.channel_streams[channel].due(int(msg.get_msgId()), t, rules.early):
                    continue
            try:
                conn.mav.send(msg)
            except OSError:
                pass  # the companion is not listening (yet)

    def _say_everywhere(self, conns: list[Any], text: str) -> None:
        """A STATUSTEXT of the autopilot's own, on every channel (ArduPilot's GCS_SEND_TEXT)."""
        self.texts_sent.append(text)
        for conn in conns:
            try:
                conn.mav.statustext_send(mav.MAV_SEVERITY_INFO, text.encode())
            except OSError:
                pass

    def _serve(self, conns: list[Any]) -> bool:
        """Handle what has arrived on every channel; whether anything had."""
        heard = False
        if self.strict is not None:
            self.strict.tick(self.clock())
        for channel, conn in enumerate(conns):
            while (m := conn.recv_match(blocking=False)) is not None:
                heard = True
                routing = self.router.route(channel, m)
                for out in routing.forward_to:
                    try:
                        conns[out].write(m.get_msgbuf())
                    except OSError:
                        pass  # nobody on that channel yet
                if routing.local:
                    self._handle(conns, channel, m)
        return heard

    def _handle(self, conns: list[Any], channel: int, m: Any) -> None:
        """A message for the autopilot itself (or a broadcast); replies go back on its channel."""
        conn = conns[channel]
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
            self._command(conns, channel, m)
        elif kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            self.seen.targets.append(m)
        elif kind == "PARAM_REQUEST_READ":
            self._param_read(conn, m)
        elif kind in ("VISION_POSITION_ESTIMATE", "VISION_SPEED_ESTIMATE", "ODOMETRY"):  # PX4's: ODOMETRY
            self.seen.vision.append(m)
            self.ekf.vision(m)
        elif kind == "PARAM_SET" and self.sitl is not None:
            reply = self.sitl.param_set(m)
            if reply is not None:
                conn.mav.send(reply)

    def _command(self, conns: list[Any], channel: int, m: Any) -> None:
        conn = conns[channel]
        self.seen.commands.append(m)
        if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.seen.message_intervals.append((int(m.param1), float(m.param2)))
            if self.strict is not None:
                result = self.strict.stream(int(m.param1))
                if result == mav.MAV_RESULT_ACCEPTED:
                    self.channel_streams[channel].ask(int(m.param1), float(m.param2))
                else:
                    self._say_everywhere(conns, f"No ap_message for mavlink id ({int(m.param1)})")
                self._ack(conn, m, result)
                return
            refused = int(m.param1) in self.no_stream
            self._ack(conn, m, mav.MAV_RESULT_FAILED if refused else mav.MAV_RESULT_ACCEPTED)
            return
        self.say(
            f"GCS sees  COMMAND_LONG {m.command} params {m.param1:g},{m.param2:g},{m.param3:g} "
            f"confirmation {m.confirmation}"
        )
        if self.withhold > 0:
            self.withhold -= 1
            self.say("          (the autopilot withholds this ACK)")
            return
        if self._nav_command(conn, m):
            return
        if self.strict is not None:
            self._strict_command(conn, m, self.strict)
            return
        if m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = m.param1 == 1
        if m.command == mav.MAV_CMD_DO_SET_MODE:
            mode = self._set_mode(m)
            self._ack(conn, m, mav.MAV_RESULT_ACCEPTED)
            shown = "no change" if mode is None else f"{mode_name(self.autopilot, self.mav_type, mode)}"
            self.say(f"autopilot COMMAND_ACK ACCEPTED; next HEARTBEAT: {shown}")
        else:
            self._ack(conn, m, mav.MAV_RESULT_ACCEPTED)

    def _nav_command(self, conn: Any, m: Any) -> bool:
        """SET_EKF_SOURCE_SET and REQUEST_MESSAGE GPS_GLOBAL_ORIGIN, as ArduPilot answers them (strict or
        not); False for any other command."""
        if m.command == mav.MAV_CMD_SET_EKF_SOURCE_SET:
            ok = 1 <= int(m.param1) <= 3
            if ok:
                self.seen.source_sets.append(int(m.param1))
                self.ekf.switched(int(m.param1))
            self._ack(conn, m, mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_DENIED)
            return True
        if m.command == mav.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            self._ack(conn, m, mav.MAV_RESULT_ACCEPTED if self.origin else mav.MAV_RESULT_FAILED)
            if self.origin is not None:
                conn.mav.send(conn.mav.gps_global_origin_encode(*self.origin, int(self.clock() * 1e6)))
            return True
        return False

    def _param_read(self, conn: Any, m: Any) -> None:
        """PARAM_REQUEST_READ by name: its PARAM_VALUE (REAL32, as ArduPilot sends every value)."""
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode("ascii", "replace")
        name = name.rstrip("\0")
        self.seen.param_reads.append(name)
        if name not in self.params:
            return  # ArduPilot says nothing of a parameter it does not have
        names = sorted(self.params)
        conn.mav.send(
            conn.mav.param_value_encode(
                name.encode(),
                self.params[name],
                mav.MAV_PARAM_TYPE_REAL32,
                len(names),
                names.index(name),
            )
        )

    def _strict_command(self, conn: Any, m: Any, st: StrictState) -> None:
        """Arming, take-off and mode changes as ArduCopter answers them; anything else ACCEPTED."""
        now = self.clock()
        if m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            result = st.arm(now, m.param1 == 1)
        elif m.command == mav.MAV_CMD_NAV_TAKEOFF:
            result = st.takeoff()
        elif m.command == mav.MAV_CMD_DO_SET_MODE:
            result = st.set_mode(now, int(m.param2))
        else:
            result = int(mav.MAV_RESULT_ACCEPTED)
        self._ack(conn, m, result)
        self.say(f"autopilot COMMAND_ACK {result} to {m.command}")

    def _set_mode(self, m: Any) -> int | None:
        """The HEARTBEAT custom_mode DO_SET_MODE leads to, or None when the mode stays as it was."""
        if self.autopilot != mav.MAV_AUTOPILOT_PX4:
            self.custom_mode = int(m.param2)
            return self.custom_mode
        base, main, sub = (int(p) & 0xFF for p in (m.param1, m.param2, m.param3))
        if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or main not in PX4_MAIN_MODES:
            return None
        if main == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO and (main, sub) not in PX4_MODES:
            return None
        self.custom_mode = px4_custom_mode(main, sub if main == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO else 0)
        return self.custom_mode

    def _ack(self, conn: Any, m: Any, result: int) -> None:
        self.seen.acks_sent.append((int(m.command), result))
        conn.mav.send(
            conn.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        )
