"""What the ground station is told: the wording of every STATUSTEXT and the NAMED_VALUE_FLOATs.

`event_text` and `window_values` are pure (tested without sockets); `GroundStation` sends them on the
link: STATUSTEXT chunked as ArduPilot does and rate limited in the daemon's time, every line logged
whether or not the rate limit lets it out.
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
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    spoofing_state_name,
)
from vospoof_companion.mavlink.statustext import RateLimiter, statustext_fields
from vospoof_companion.pipeline.events import (
    ClockAligned,
    Event,
    GpsLost,
    GpsRecovered,
    HeadingFault,
    LatencyEstimated,
    ReceiverSpoofing,
    ReferencesLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
    VoRecovered,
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
    """The STATUSTEXT for a pipeline event (None: the ground station is not told)."""
    p = e.payload
    where = "" if e.lat_deg is None else f" at {e.lat_deg:.5f},{e.lon_deg:.5f}"
    if isinstance(p, SpoofingDeclared):
        c = p.change
        since = time.strftime("%H:%M:%S", time.gmtime(c.onset_time_s or e.time_s))
        began = "" if c.onset_lat_deg is None else f" from {c.onset_lat_deg:.5f},{c.onset_lon_deg:.5f}"
        return StatusLine(
            MAV_SEVERITY_CRITICAL,
            f"VOSPOOF GPS SPOOFING declared{where} since {since}Z{began} ({fired_text(c)})",
        )
    if isinstance(p, SpoofingCleared):
        return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF spoofing cleared{where}")
    if isinstance(p, VoDegraded):
        return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF vo degraded: {p.reason}")
    if isinstance(p, GpsLost):
        return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF gps lost: {p.reason}")
    if isinstance(p, VoRecovered):
        return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF vo recovered")
    if isinstance(p, GpsRecovered):
        return StatusLine(MAV_SEVERITY_INFO, "VOSPOOF gps recovered")
    if isinstance(p, HeadingFault):
        return StatusLine(
            MAV_SEVERITY_WARNING,
            f"VOSPOOF heading fault: compass yaw stepped {p.step_deg:+.0f} deg, the camera saw no turn",
        )
    if isinstance(p, LatencyEstimated):
        note = "" if p.observable else " (configured; not observable yet)"
        return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF GPS latency {p.latency_s:.2f} s{note}")
    if isinstance(p, ReceiverSpoofing):
        # the receiver's own flag: a DETECTED is as loud as our declaration (it is not ours, and says so)
        severity = {
            GPS_SPOOFING_STATE_DETECTED: MAV_SEVERITY_CRITICAL,
            GPS_SPOOFING_STATE_MITIGATED: MAV_SEVERITY_WARNING,
        }.get(p.state, MAV_SEVERITY_INFO)
        was = "" if p.was is None else f" (was {spoofing_state_name(p.was)})"
        state = spoofing_state_name(p.state)
        return StatusLine(severity, f"VOSPOOF GNSS receiver {p.receiver}: spoofing {state}{was}")
    if isinstance(p, ClockAligned):
        if not p.observable:
            return StatusLine(MAV_SEVERITY_WARNING, f"VOSPOOF camera clock not aligned: {p.why}")
        how = f"from {p.turn_deg:.0f} deg of turns" if p.source == "estimated" else p.source
        return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF camera clock {p.offset_s:+.3f} s ({how})")
    if isinstance(p, TurnCheck):
        if p.on:
            return StatusLine(
                MAV_SEVERITY_INFO, f"VOSPOOF turn check on: timing known to {1000 * (p.bound_s or 0):.0f} ms"
            )
        return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF turn check off: {p.why}")
    if isinstance(p, ReferencesLearned):
        learned = ", ".join(f"{k} {v:.3g}" for k, v in p.references.items())
        return StatusLine(MAV_SEVERITY_INFO, f"VOSPOOF learned {learned}")
    return None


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

    def event(self, e: Event) -> None:
        line = event_text(e)
        if line is not None:
            self.say(line.severity, line.text)

    def window(self, w: WindowResult) -> None:
        if self.mav is None:
            return
        since_start_ms = int((self.clock() - self._start) * 1000) & 0xFFFFFFFF  # our own time since boot
        for name, value in window_values(w):
            self.send(self.mav.named_value_float_encode(since_start_ms, name.encode(), value))
