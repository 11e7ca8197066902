"""What ArduPilot SITL adds to the simulated autopilot, for `bench-sitl`: SIMSTATE (where the vehicle
really is), the SIM_GPS1_GLTCH_X/Y parameters that shift its GPS, and a ground station's PARAM_SET.

The simulated autopilot replays a flight; it does not fly the GUIDED targets it is sent (it records them),
so the bench's pattern is the replayed flight's. The glitch, like SITL's, is in degrees of latitude (X)
and longitude (Y) added to the GPS position (GPS_RAW_INT, and GLOBAL_POSITION_INT, which the EKF would
follow); SIMSTATE stays where the vehicle is, which is what the synthetic camera renders.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vospoof_companion.sim.motion import TruthSample

GLITCH_X, GLITCH_Y = "SIM_GPS1_GLTCH_X", "SIM_GPS1_GLTCH_Y"
SHIFTED = ("GPS_RAW_INT", "GLOBAL_POSITION_INT")


class SitlSim:
    def __init__(self, truth: Sequence[TruthSample] = ()) -> None:
        self.params: dict[str, float] = {GLITCH_X: 0.0, GLITCH_Y: 0.0}
        self.history: list[tuple[str, float]] = []  # every PARAM_SET taken, in order
        self.truth = list(truth)
        self._times = [s.time_s for s in self.truth]

    def shift(self, msg: Any) -> None:
        """Apply the glitch to a GPS position message, in place."""
        if msg.get_type() in SHIFTED:
            msg.lat += round(self.params[GLITCH_X] * 1e7)
            msg.lon += round(self.params[GLITCH_Y] * 1e7)

    def simstate(self, time_s: float) -> Any:
        """SIMSTATE at `time_s` (the flight's time), interpolated along the truth; None outside it."""
        i = bisect.bisect_left(self._times, time_s)
        if not self.truth or i == 0 or i >= len(self.truth):
            return None
        a, b = self.truth[i - 1], self.truth[i]
        f = (time_s - a.time_s) / max(1e-9, b.time_s - a.time_s)
        lat, lon = a.lat_deg + f * (b.lat_deg - a.lat_deg), a.lon_deg + f * (b.lon_deg - a.lon_deg)
        yaw = a.yaw_deg + f * ((b.yaw_deg - a.yaw_deg + 180.0) % 360.0 - 180.0)
        return mavlink.MAVLink_simstate_message(
            math.radians(a.roll_deg),
            math.radians(a.pitch_deg),
            math.radians(yaw),
            0.0,
            0.0,
            -9.81,
            0.0,
            0.0,
            0.0,
            round(lat * 1e7),
            round(lon * 1e7),
        )

    def param_set(self, msg: Any) -> Any:
        """A PARAM_SET for a parameter this simulation has: set it and answer PARAM_VALUE (else None)."""
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        name = name.rstrip("\0")
        if name not in self.params:
            return None
        self.params[name] = float(msg.param_value)
        self.history.append((name, self.params[name]))
        index = list(self.params).index(name)
        return mavlink.MAVLink_param_value_message(
            name.encode(), self.params[name], mavlink.MAV_PARAM_TYPE_REAL32, len(self.params), index
        )
