"""MAVLink at the edge: pymavlink behind small functions and classes, MAVLink 2 throughout.

`import vospoof_companion.mavlink` sets MAVLINK20 before pymavlink is first imported: pymavlink picks
its protocol version from the environment at import time, and a MAVLink 2 dialect also reads v1.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
