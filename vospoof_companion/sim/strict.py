"""ArduCopter's ways that a kinder simulated autopilot hides, for `SimAutopilot(strict=...)`.

Each is what ArduCopter SITL 4.7.0-dev did to `bench-sitl` and the daemon (issue 22):

- it boots only once something connects to its first port (SITL waits for SERIAL0), and during its
  boot (HEARTBEAT system_status MAV_STATE_BOOT) it accepts a mode change that the end of the boot resets
  to STABILIZE (`Copter::init_ardupilot` sets the initial mode last);
- its default stream rates are 0: on each channel it sends nothing but HEARTBEAT until that channel asks
  by MAV_CMD_SET_MESSAGE_INTERVAL (the rate is per channel, as ArduPilot's are);
- a message it has no stream for (GNSS_INTEGRITY, id 441) is refused with MAV_RESULT_DENIED, and SITL
  says "No ap_message for mavlink id (441)" on every channel each time;
- until its EKF has a position (SITL: some 20 s after the boot) arming is refused (MAV_RESULT_FAILED,
  the pre-arm checks); disarmed, any mode is accepted (`Copter::set_mode` ignores the checks), armed, a
  mode that needs a position (GUIDED, LOITER, RTL, ...) is refused without one;
- a mode change shows in HEARTBEAT a little after its ACK; arming is refused (MAV_RESULT_FAILED) in a mode
  ArduCopter does not arm in (RTL, LAND, BRAKE, ...), NAV_TAKEOFF outside the modes with a user take-off
  (STABILIZE has none) or disarmed, and a vehicle armed without a take-off disarms itself after
  DISARM_DELAY.

Pure: the autopilot feeds it the time and what arrives; it answers what to send and what to refuse.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav

_COPTER: dict[str, int] = mavutil.mode_mapping_byname(mav.MAV_TYPE_QUADROTOR) or {}
STABILIZE = _COPTER["STABILIZE"]
# Mode::allows_arming true (GUIDED: from a ground station), ArduCopter/mode.h
ARMABLE = frozenset(
    _COPTER[n]
    for n in ("STABILIZE", "ACRO", "ALT_HOLD", "GUIDED", "LOITER", "DRIFT", "SPORT", "POSHOLD", "FLOWHOLD")
)
# Mode::requires_GPS true (ArduCopter/mode.h; AUTO: with a mission), those a bench or a failsafe may ask for
POSITIONED = frozenset(
    _COPTER[n] for n in ("AUTO", "GUIDED", "LOITER", "RTL", "CIRCLE", "POSHOLD", "BRAKE", "SMART_RTL")
)
# Mode::has_user_takeoff true
TAKEOFF = frozenset(_COPTER[n] for n in ("ALT_HOLD", "GUIDED", "LOITER", "SPORT", "POSHOLD", "FLOWHOLD"))


@dataclass(frozen=True)
class StrictArduPilot:
    boot_s: float = 2.0  # wall seconds from the first connection to the end of the boot
    position_s: float = 3.0  # wall seconds from the end of the boot until the EKF has a position
    mode_delay_s: float = 0.3  # a mode change shows in HEARTBEAT this long after its ACK
    disarm_delay_s: float = 10.0  # DISARM_DELAY: armed and no take-off this long, it disarms
    refused_streams: frozenset[int] = frozenset({mav.MAVLINK_MSG_ID_GNSS_INTEGRITY})
    system_time_offset_s: float = 0.0  # SYSTEM_TIME ahead of the host clock (SITL's GPS clock: 2-3 s)
    early: float = 0.25  # a message this fraction of its interval before it is due goes (the tlog's jitter)


@dataclass
class ChannelStreams:
    """The rates one channel asked for: message id -> interval in the flight's seconds, and when each
    is next due on it (a fixed schedule, so the rate is the one asked). None asked, nothing but
    HEARTBEAT goes out."""

    intervals_s: dict[int, float] = field(default_factory=dict)
    next_s: dict[int, float] = field(default_factory=dict)

    def ask(self, message_id: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL: -1 stops the stream, 0 is the default rate (0 on ArduCopter)."""
        if interval_us <= 0:
            self.intervals_s.pop(message_id, None)
        else:
            self.intervals_s[message_id] = interval_us / 1e6

    def due(self, message_id: int, t: float, early: float) -> bool:
        """Whether a message of this id at flight time `t` goes out on this channel (and note it sent)."""
        if message_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            return True
        interval = self.intervals_s.get(message_id)
        if interval is None:
            return False
        due = self.next_s.get(message_id, t)
        if t < due - early * interval:
            return False
        # on schedule; behind it by more than an interval (a gap in the flight), from now
        self.next_s[message_id] = due + interval if t - due < interval else t + interval
        return True


@dataclass
class StrictState:
    """The vehicle's boot, mode and arming as ArduCopter keeps them; the autopilot asks it each turn."""

    rules: StrictArduPilot
    booted_at: float | None = None  # wall time the boot ends (None: nobody has connected yet)
    booted: bool = False
    mode: int = STABILIZE
    pending: tuple[float, int] | None = None  # (wall time it shows, mode)
    armed: bool = False
    armed_at: float = 0.0
    took_off: bool = False
    refusals: list[str] = field(default_factory=list)  # what was refused, for the tests to read

    def contact(self, now: float) -> None:
        if self.booted_at is None:
            self.booted_at = now + self.rules.boot_s

    def tick(self, now: float) -> None:
        """The boot's end (mode reset to STABILIZE), a delayed mode change, the auto-disarm."""
        if not self.booted and self.booted_at is not None and now >= self.booted_at:
            self.booted, self.mode, self.pending, self.armed = True, STABILIZE, None, False
        if self.pending is not None and now >= self.pending[0]:
            self.mode, self.pending = self.pending[1], None
        if self.armed and not self.took_off and now - self.armed_at > self.rules.disarm_delay_s:
            self.armed = False

    def system_status(self) -> int:
        if not self.booted:
            return int(mav.MAV_STATE_BOOT)
        return int(mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)

    def positioned(self, now: float) -> bool:
        """The EKF has a position (and the pre-arm checks pass)."""
        return self.booted and self.booted_at is not None and now >= self.booted_at + self.rules.position_s

    def set_mode(self, now: float, mode: int) -> int:
        if mode not in _COPTER.values() or (self.armed and mode in POSITIONED and not self.positioned(now)):
            return self._refuse(f"mode {mode}", mav.MAV_RESULT_FAILED)
        self.pending = (now + self.rules.mode_delay_s, mode)
        return int(mav.MAV_RESULT_ACCEPTED)

    def arm(self, now: float, arm: bool) -> int:
        if not arm:
            self.armed = False
            return int(mav.MAV_RESULT_ACCEPTED)
        if not self.positioned(now) or self.mode not in ARMABLE:
            return self._refuse(f"arm in mode {self.mode}", mav.MAV_RESULT_FAILED)
        if not self.armed:
            self.armed, self.armed_at, self.took_off = True, now, False
        return int(mav.MAV_RESULT_ACCEPTED)

    def takeoff(self) -> int:
        if not self.armed or self.took_off or self.mode not in TAKEOFF:
            return self._refuse(f"take-off in mode {self.mode}, armed {self.armed}", mav.MAV_RESULT_FAILED)
        self.took_off = True
        return int(mav.MAV_RESULT_ACCEPTED)

    def stream(self, message_id: int) -> int:
        if message_id in self.rules.refused_streams:
            return self._refuse(f"stream {message_id}", mav.MAV_RESULT_DENIED)
        return int(mav.MAV_RESULT_ACCEPTED)

    def _refuse(self, what: str, result: int) -> int:
        self.refusals.append(what)
        return int(result)
