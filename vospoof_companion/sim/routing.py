"""How ArduPilot forwards MAVLink between its ports, for the simulated autopilot's channels.

Whether the companion's alert reaches the ground station depends on this alone, so the simulated
autopilot follows the rules of ArduPilot's `GCS_MAVLink/MAVLink_routing.cpp` (written anew here):

- every message teaches which (system, component) is on which channel;
- a HEARTBEAT goes out on every other channel except those where its sender was seen;
- a broadcast (no target, or target system 0: STATUSTEXT, NAMED_VALUE_FLOAT) goes out on every other
  channel on which anyone was seen;
- a message for another system goes where that system was seen; one for another component of this
  system where that component was seen;
- RADIO, RADIO_STATUS and ADSB_VEHICLE are never forwarded, and nothing goes back on the channel it
  came from (so a client that shares the ground station's channel, e.g. a MAVProxy `--out`, is never
  heard by the ground station).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

NOT_FORWARDED = frozenset({"RADIO", "RADIO_STATUS", "ADSB_VEHICLE"})


@dataclass(frozen=True)
class Routing:
    forward_to: tuple[int, ...]  # channels to resend the message on, unchanged
    local: bool  # the autopilot itself handles it


class Router:
    def __init__(self, channels: int, system: int = 1, component: int = 1) -> None:
        self.channels = channels
        self.own = (system, component)
        self.seen: set[tuple[int, int, int]] = set()  # (system, component, channel)

    def route(self, channel: int, msg: Any) -> Routing:
        """Where `msg`, received on `channel`, goes; learns its sender's channel first."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == self.own:  # our own message looped back by a wiring mistake
            return Routing((), True)
        if src[0] != 0:
            self.seen.add((*src, channel))
        kind = msg.get_type()
        if kind in NOT_FORWARDED:
            return Routing((), True)
        if kind == "HEARTBEAT":
            sources = {ch for s, c, ch in self.seen if (s, c) == src}
            others = tuple(ch for ch in range(self.channels) if ch != channel and ch not in sources)
            return Routing(others, True)
        fields = msg.get_fieldnames()
        target_sys = msg.target_system if "target_system" in fields else 0
        target_comp = msg.target_component if "target_component" in fields else 0
        any_system, any_component = target_sys == 0, target_comp == 0
        ours = any_system or target_sys == self.own[0]
        local = ours and (any_component or target_comp == self.own[1])
        if local and not any_system and not any_component:
            return Routing((), True)  # addressed to the autopilot exactly
        out = sorted(
            {
                ch
                for s, c, ch in self.seen
                if ch != channel
                and (any_system or (target_sys == s and (any_component or target_comp == c or not ours)))
            }
        )
        return Routing(tuple(out), local or (not out and ours))
