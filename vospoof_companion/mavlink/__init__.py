"""MAVLink at the edge: pymavlink behind small functions and classes, MAVLink 2 throughout.

`import vospoof_companion.mavlink` sets MAVLINK20 before pymavlink is first imported: pymavlink picks
its protocol version from the environment at import time, and a MAVLink 2 dialect also reads v1.

DIALECT is pymavlink's `all`: ardupilotmega (ArduPilot's messages: SIMSTATE, ...) plus development
(GNSS_INTEGRITY, the receiver's own spoofing state, defined only there so far), with the same ids and
CRCs as ardupilotmega for every message ardupilotmega has. One dialect for the link, the tlogs and the
simulator, so none of them drops a message another understood.
"""

import os

os.environ.setdefault("MAVLINK20", "1")

DIALECT = "all"
