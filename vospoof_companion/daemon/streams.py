"""The telemetry the daemon asks the autopilot for (MAV_CMD_SET_MESSAGE_INTERVAL) and the rates it gets.

An autopilot forgets requests when it reboots, so the requests are re-asserted every `reassert_s`; the rates
are measured over the same period from the messages counted. A ground station on the same channel may ask
for other rates (MAVProxy sets every stream to 4 Hz every 15 s): a stream measured more than `TOLERANCE`
slower than asked is reported (again only if it falls further: the rate it lives with is said, not only the
first period's mix), over periods it flowed from the start of, and from then on only streams below `FLOOR`
of their rate (short of data, or forgotten by a reboot) are asked for again, so the two clients do not take
turns setting the rates and the feeds do not cycle. Each request's COMMAND_ACK is kept: PX4 answers FAILED
for a message it has no stream for (ArduPilot's SIMSTATE, GNSS_INTEGRITY on a build without it), ArduPilot
DENIED (GNSS_INTEGRITY, and SITL prints "No ap_message for mavlink id (441)" on every ground station at each
request); a refusal is reported once, and the refused stream is asked for again only when the autopilot may
have changed its mind: after a reconnection (`reset`) or a reboot (its time since boot going back,
`autopilot_clock`). Pure: given the time, the counts and the answers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from vospoof_companion.mavlink.commands import CommandResult
from vospoof_companion.mavlink.messages import message_id

# streams the daemon asks for where the autopilot has them, and does without otherwise: the receiver's
# own spoofing flag, a downward rangefinder
OPTIONAL = frozenset({"GNSS_INTEGRITY", "DISTANCE_SENSOR"})


@dataclass(frozen=True)
class StreamRequest:
    name: str
    message_id: int
    interval_us: float


TOLERANCE = 0.25  # measured this much slower than asked: another client sets the rates
FLOOR = 0.3  # below this fraction of the asked rate a stream is short of data: ask again (4 of 10 Hz is not)
REBOOT_BACK_S = 5.0  # the autopilot's time since boot went back this far: it rebooted


@dataclass(frozen=True)
class SlowStreams:
    """Streams measured slower than asked, the first time it happens: (name, measured Hz, asked Hz)."""

    streams: list[tuple[str, float, float]] = field(default_factory=list)

    def text(self) -> str:
        return "streams slower than asked: " + ", ".join(f"{n} {m:.1f}/{a:g} Hz" for n, m, a in self.streams)


class StreamRequests:
    def __init__(self, rates_hz: Mapping[str, float], reassert_s: float = 10.0) -> None:
        self.rates_hz: dict[str, float] = {}
        self.reassert_s = reassert_s
        self.add(rates_hz)
        self.refused: dict[str, str] = {}  # stream -> the MAV_RESULT name of its refusal
        self._not_again: set[str] = set()  # refused since the last reconnection or reboot
        self._boot_s: float | None = None
        self._last_counts: dict[str, int] | None = None
        self._last_t = 0.0
        self.overridden = False  # another client has been seen setting the rates
        self._measured: dict[str, float] = {}
        self._said: dict[str, float] = {}  # the slow rates reported, by stream

    def add(self, wanted: Mapping[str, float]) -> None:
        """More messages to ask for (those a camera needs); a rate already asked for is kept if higher."""
        for n, hz in wanted.items():
            if hz:
                message_id(n)  # an unknown name fails here, at start-up
                self.rates_hz[n] = max(self.rates_hz.get(n, 0.0), float(hz))

    @property
    def requests(self) -> list[StreamRequest]:
        return [StreamRequest(n, message_id(n), 1e6 / hz) for n, hz in self.rates_hz.items()]

    def due(self) -> list[StreamRequest]:
        """What to ask for now: everything until another client is seen setting the rates, then only the
        streams short of data (below FLOOR of their rate, or not measured yet)."""
        asked = [r for r in self.requests if r.name not in self._not_again]
        if not self.overridden:
            return asked
        return [r for r in asked if self._measured.get(r.name, 0.0) < FLOOR * self.rates_hz[r.name]]

    def reset(self) -> None:
        """The link came back, or the autopilot rebooted: a refused stream may be there now."""
        self._not_again.clear()

    def autopilot_clock(self, boot_s: float) -> bool:
        """The autopilot's time since boot (of a message accepted as the vehicle's): True, and `reset`,
        when it went back by more than REBOOT_BACK_S (a reboot forgets every request)."""
        latest = self._boot_s
        rebooted = latest is not None and boot_s < latest - REBOOT_BACK_S
        self._boot_s = boot_s if latest is None or rebooted else max(latest, boot_s)
        if rebooted:
            self.reset()
        return rebooted

    def review(self, rates: Mapping[str, float]) -> SlowStreams | None:
        """Note the measured `rates`; the streams slower than asked, the first time each is and again
        whenever one falls further (by TOLERANCE of the rate last said: a first window half at the asked
        rate and half at another client's says 7 Hz, and the 4 Hz the feed then lives with must be
        said too); else None."""
        self._measured.update(rates)
        asked = self.rates_hz
        # a stream that does not arrive at all is not on this vehicle (a rangefinder it lacks), not overridden
        slow = [(n, rates[n], hz) for n, hz in asked.items() if 0 < rates.get(n, hz) < (1 - TOLERANCE) * hz]
        news = [x for x in slow if x[1] < (1 - TOLERANCE) * self._said.get(x[0], math.inf)]
        if not news:
            return None
        self.overridden = True
        self._said.update((n, r) for n, r, _ in news)
        return SlowStreams(news)

    def answered(self, name: str, result: CommandResult) -> bool:
        """Record the autopilot's answer to the request for `name`: True the first time it refuses it.
        No ACK at all says nothing either way (some autopilots do not acknowledge this command)."""
        if result.ok or result.result == "NO_ACK":
            return False
        first = name not in self.refused
        self.refused[name] = result.result
        self._not_again.add(name)
        return first

    def measure(self, now: float, counts: Mapping[str, int]) -> dict[str, float] | None:
        """Rates (Hz) of the requested messages since the previous call (None on the first), of the
        streams that were already flowing when the period began: one that started during it (the
        request answered seconds into the period, one stream after another; LOCAL_POSITION_NED once the
        EKF has an origin) would be measured slow for that, not for another client."""
        current = {n: counts.get(n, 0) for n in self.rates_hz}
        previous, t0 = self._last_counts, self._last_t
        self._last_counts, self._last_t = current, now
        if previous is None:
            return None
        dt = max(1e-6, now - t0)
        return {n: (current[n] - previous[n]) / dt for n in self.rates_hz if previous[n] > 0}
