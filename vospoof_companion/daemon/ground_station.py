"""What the ground station is told: the wording of every STATUSTEXT and the NAMED_VALUE_FLOATs.

`event_text`, the daemon's own lines (camera, receiver, link, streams, recording, failsafe) and
`window_values` are pure (tested without sockets): each returns a `StatusLine`, which the rules that
decide when to say it (`supervision.py`, `failsafe_action.py`) hand to `GroundStation.send_line`.
`GroundStation` sends them on the link: STATUSTEXT chunked as ArduPilot does and rate limited in the
daemon's time, every line logged whether or not the rate limit lets it out.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from vospoof_companion.detection.types import StateChange, WindowResult
from vospoof_companion.mavlink.messages import (
    GPS_SPOOFING_STATE_DETECTED,
    GPS_SPOOFING_STATE_MITIGATED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_ERROR,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    spoofing_state_name,
)
from vospoof_companion.mavlink.statustext import RateLimiter, statustext_fields
from vospoof_companion.pipeline.events import (
    CameraMirrored,
    ClockAligned,
    Event,
    GpsLost,
    GpsRecovered,
    HeadingFault,
    InputSkipped,
    LatencyEstimated,
    Payload,
    ReceiverSpoofing,
    ReferencesLearned,
    ReferencesNotLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
    VoRecovered,
    assert_never,
)

log = logging.getLogger(__name__)

# NAMED_VALUE_FLOAT names (10 characters at most) of the window measures sent after each judged window
NAMED_VALUES = (
    ("SEDCP", "sedcp"),
    ("HOD_AD", "hod_ad"),
    ("HOD_TD", "hod_td"),
    ("COURSE", "course"),
    ("CRS_CUSUM", "course_cusum"),
    ("SPEED", "speed"),
    ("SPD_CUSUM", "speed_cusum"),
    ("TURN", "turn"),
    ("TRN_CUSUM", "turn_cusum"),
)
COURSE_OFFSET = "CRS_OFS"


@dataclass(frozen=True)
class StatusLine:
    severity: int  # MAV_SEVERITY
    text: str


def event_text(e: Event) -> StatusLine | None:
    """The STATUSTEXT for a pipeline event (None: the ground station is not told). Every payload type
    is listed, so that a new one is a type error here until it is decided what the operator hears."""
    p: Payload = e.payload  # typed: a bare `Event`'s payload would be Any, which matches anything
    where = "" if e.lat_deg is None else f" at {e.lat_deg:.5f},{e.lon_deg:.5f}"
    match p:
        case SpoofingDeclared():
            c = p.change
            since = time.strftime("%H:%M:%S", time.gmtime(c.onset_time_s or e.time_s))
            began = "" if c.onset_lat_deg is None else f" from {c.onset_lat_deg:.5f},{c.onset_lon_deg:.5f}"
            return StatusLine(
                MAV_SEVERITY_CRITICAL,
                f"VOSPOOF GPS SPOOFING declared{where} since {since}Z{began} ({fired_text(c)})",
            )
        case SpoofingCleared():
            return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF spoofing cleared{where}")
        case VoDegraded():
            return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF vo degraded: {p.reason}")
        case GpsLost():
            return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF gps lost: {p.reason}")
        case VoRecovered():
            return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF vo recovered")
        case GpsRecovered():
            return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF gps recovered")
        case HeadingFault():
            return StatusLine(
                MAV_SEVERITY_WARNING,
                f"VOSPOOF heading fault: compass yaw stepped {p.step_deg:+.0f} deg, the camera saw no turn",
            )
        case CameraMirrored():
            return StatusLine(
                MAV_SEVERITY_WARNING,
                f"VOSPOOF camera mirrored: image turned {p.image_deg:+.0f} deg for a "
                f"{p.compass_deg:+.0f} deg turn; not judging (turn off its flip/mirror setting)",
            )
        case LatencyEstimated():
            how = {"course": "GPS course against yaw", "sedcp": "SEDCP"}.get(p.method, p.method)
            note = f" (from {how})" if p.observable else " (configured; not observable yet)"
            return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF GPS latency {p.latency_s:.2f} s{note}")
        case ReceiverSpoofing():
            # the receiver's own flag: a DETECTED is as loud as our declaration (it is not ours, and says so)
            severity = {
                GPS_SPOOFING_STATE_DETECTED: MAV_SEVERITY_CRITICAL,
                GPS_SPOOFING_STATE_MITIGATED: MAV_SEVERITY_WARNING,
            }.get(p.state, MAV_SEVERITY_INFO)
            was = "" if p.was is None else f" (was {spoofing_state_name(p.was)})"
            state = spoofing_state_name(p.state)
            return StatusLine(severity, f"VOSPOOF GNSS receiver {p.receiver}: spoofing {state}{was}")
        case ClockAligned():
            if not p.observable:
                return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF camera clock not aligned: {p.why}")
            how = f"from {p.turn_deg:.0f} deg of turns" if p.source == "estimated" else p.source
            return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF camera clock {p.offset_s:+.3f} s ({how})")
        case TurnCheck():
            if p.on:
                known = f"timing known to {1000 * (p.bound_s or 0):.0f} ms"
                return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF turn check on: {known}")
            return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF turn check off: {p.off_text}")
        case ReferencesLearned():
            learned = ", ".join(f"{k} {v:.3g}" for k, v in p.references.items())
            return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF learned {learned}")
        case ReferencesNotLearned():
            return None  # in the log and events.jsonl: the operator needs no line for it in flight
        case InputSkipped():
            return None  # replay's alone: a recording read back, never a live flight
        case _:
            assert_never(p)


# -- the daemon's own lines: what it says of its camera, link, receiver, streams and recording ------------


def camera_stalled(error: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF camera stalled: {error or 'no frames'}")


def frames_dropped(dropped: int, grabbed: int) -> StatusLine:
    return StatusLine(
        MAV_SEVERITY_WARNING,
        f"VOSPOOF CPU short: {dropped} of {grabbed} frames dropped, judging on the rest",
    )


def camera_back() -> StatusLine:
    return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF camera back")


def no_receiver_flag() -> StatusLine:
    return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF no receiver spoofing flag (GNSS_INTEGRITY)")


def other_autopilot(system_id: int, ours: int) -> StatusLine:
    return StatusLine(
        MAV_SEVERITY_WARNING,
        f"VOSPOOF another autopilot on the link: system {system_id}; staying on system {ours}",
    )


def link_lost(silent_s: float) -> StatusLine:
    text = f"VOSPOOF link to autopilot lost: no HEARTBEAT for {silent_s:.1f} s"
    return StatusLine(MAV_SEVERITY_WARNING, text)


def link_recovered() -> StatusLine:
    return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF link to autopilot recovered")


def recording_stopped(why: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF recording stopped: {why}")


def streams_slow(text: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF {text}")


def stream_refused(autopilot: str, stream: str, result: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF {autopilot} refused stream {stream} ({result})")


# -- the failsafe's lines: what the companion did to the drone, and why ------------------------------


def failsafe_ready(ok: bool, text: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_INFO if ok else MAV_SEVERITY_ERROR, f"VOSPOOF {text}")


def failsafe_not_sent(reason: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe not sent: {reason}")


def failsafe_sending(why: str) -> StatusLine:
    return StatusLine(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe: {why}")


def failsafe_failed(result: str, retry_max_s: float) -> StatusLine:
    more = f"; trying again every {retry_max_s:g} s at most" if result == "NO_ACK" else ""
    return StatusLine(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe command {result}{more}")


def failsafe_step_done(what: str) -> StatusLine:
    first = what.split(", then")[0]
    return StatusLine(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe {first} acknowledged")


def camera_nav_ready(ok: bool, text: str) -> StatusLine:
    if ok:
        return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF camera_nav ready: {text}")
    return StatusLine(MAV_SEVERITY_ERROR, f"VOSPOOF camera_nav refused: {text}")


def camera_nav_follow(ok: bool, text: str) -> StatusLine:
    """After the source set's ACK: whether the autopilot's EKF took the camera's position."""
    return StatusLine(
        MAV_SEVERITY_CRITICAL, f"VOSPOOF camera_nav: {text}" if ok else f"VOSPOOF camera_nav FAILED: {text}"
    )


def failsafe_mode_shown(confirmed: bool) -> StatusLine:
    return StatusLine(
        MAV_SEVERITY_CRITICAL,
        "VOSPOOF failsafe mode " + ("confirmed" if confirmed else "NOT confirmed") + " by heartbeat",
    )


def fired_text(c: StateChange) -> str:
    """What fired and by how much: `sedcp 0.52>0.31, course 3.1>1.2`."""
    return ", ".join(f"{m} {v:.3g}>{thr:g}" for m, (v, thr) in c.fired.items())


def window_values(w: WindowResult) -> list[tuple[str, float]]:
    """The NAMED_VALUE_FLOATs of a judged window: its measures, then the course offset."""
    out = [(name, w.measures[key]) for name, key in NAMED_VALUES if key in w.measures]
    if w.course_offset_deg is not None:
        out.append((COURSE_OFFSET, w.course_offset_deg))
    return out


@dataclass
class SigningRejects:
    """Signed packets refused on the link (`mavlink.signing.CheckedSignature`'s counts), said to the
    ground station: the first at once, then at most every `every_s`, each line with the count since the
    last one said and why. The autopilot's own packets are never refused this way (it signs with the
    key and its timestamp only grows): a bad signature is someone on the link without the key (or with
    the wrong one), a replayed one a copy (an attacker's, or the same packet come by two routes)."""

    every_s: float = 60.0
    _said: Counter[str] = field(default_factory=Counter)
    _at: float | None = None

    def line(self, now: float, rejected: Counter[str]) -> StatusLine | None:
        new = rejected - self._said
        if not new or (self._at is not None and now - self._at < self.every_s):
            return None
        self._said, self._at = Counter(rejected), now
        why = ", ".join(f"{n} {reason}" for reason, n in new.most_common())
        return StatusLine(
            MAV_SEVERITY_WARNING, f"VOSPOOF {new.total()} signed packets refused on the link: {why}"
        )


class GroundStation:
    """Sends STATUSTEXT and NAMED_VALUE_FLOAT through `send`, encoding with `mav` (pymavlink's)."""

    def __init__(
        self, send: Callable[[Any], None], rate_hz: float, clock: Callable[[], float], burst: int = 5
    ) -> None:
        self.send = send
        self.clock = clock
        self.mav: Any = None  # set when the link is open
        self.limiter = RateLimiter(rate_hz, burst)
        self.sent: list[StatusLine] = []
        self._text_id = 0
        self._start = clock()

    def say(self, severity: int, text: str) -> None:
        """Send `text` (chunked as ArduPilot does), rate limited; it is always logged."""
        level = logging.WARNING if severity <= MAV_SEVERITY_WARNING else logging.INFO
        log.log(level, "STATUSTEXT %d: %s", severity, text)
        if self.mav is None or not self.limiter.allow(self.clock()):
            return
        self._text_id = self._text_id % 255 + 1
        for part, text_id, seq in statustext_fields(text, self._text_id):
            self.send(self.mav.statustext_encode(severity, part, text_id, seq))
        self.sent.append(StatusLine(severity, text))

    def send_line(self, line: StatusLine | None) -> None:
        if line is not None:
            self.say(line.severity, line.text)

    def event(self, e: Event) -> None:
        self.send_line(event_text(e))

    def window(self, w: WindowResult) -> None:
        if self.mav is None:
            return
        since_start_ms = int((self.clock() - self._start) * 1000) & 0xFFFFFFFF  # our own time since boot
        for name, value in window_values(w):
            self.send(self.mav.named_value_float_encode(since_start_ms, name.encode(), value))
