"""Which vehicle is ours, and whether its autopilot is still there: fed HEARTBEATs with their reception
time, asked for the link state at a given time. No clock, no socket: tested on its own."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from vospoof_companion.daemon.failsafe import Vehicle
from vospoof_companion.mavlink.messages import autopilot_heartbeat


@dataclass(frozen=True)
class LinkChange:
    """The autopilot came into view, went silent, or came back."""

    kind: str  # "found" | "lost" | "recovered" | "other_vehicle"
    silent_s: float = 0.0  # how long it had been silent ("lost")
    system_id: int = 0  # the other vehicle's ("other_vehicle")


class VehicleTracker:
    """The vehicle is `system_id` when configured, else the first system whose autopilot (component 1)
    HEARTBEAT is heard: the rule replay applies to a tlog too (`messages.autopilot_heartbeat`). Once
    locked, it never changes: another vehicle's autopilot is reported once (`other_vehicle`), and
    another component claiming to be ours is not an autopilot at all."""

    def __init__(self, system_id: int = 0, link_timeout_s: float = 3.0) -> None:
        self.system_id = system_id
        self.link_timeout_s = link_timeout_s
        self.vehicle = Vehicle()
        self.last_heartbeat: float | None = None
        self.found_at: float | None = None  # reception time of its first HEARTBEAT
        self.lost = False
        self.others: set[int] = set()  # other vehicles heard (reported once each)

    def heartbeat(self, rx: float, msg: Any) -> LinkChange | None:
        """Feed any HEARTBEAT; returns what changed for our vehicle, if anything."""
        hb = autopilot_heartbeat(msg)
        if hb is None:
            return None  # a GCS, a companion, a gimbal: not an autopilot
        ours = self.system_id or (self.vehicle.system_id if self.vehicle.seen else hb.system_id)
        if hb.system_id != ours:
            if hb.system_id in self.others:
                return None
            self.others.add(hb.system_id)
            return LinkChange("other_vehicle", system_id=hb.system_id)
        first = not self.vehicle.seen
        self.vehicle = Vehicle(
            True, hb.system_id, hb.component_id, hb.mav_type, hb.autopilot, hb.armed, hb.custom_mode
        )
        self.last_heartbeat = rx
        if first:
            self.found_at = rx
            return LinkChange("found")
        if self.lost:
            self.lost = False
            return LinkChange("recovered")
        return None

    def check(self, now: float) -> LinkChange | None:
        """`lost` once when no HEARTBEAT has come for `link_timeout_s`."""
        hb = self.last_heartbeat
        if hb is not None and not self.lost and now - hb > self.link_timeout_s:
            self.lost = True
            return LinkChange("lost", now - hb)
        return None

    def is_ours(self, msg: Any) -> bool:
        """Telemetry of our vehicle (nothing is ours before its HEARTBEAT)."""
        return self.vehicle.seen and msg.get_srcSystem() == self.vehicle.system_id
