"""Replay's first pass: the camera clock's offset from the telemetry's, from a video and a tlog.

The video's frames are tracked (VO only, no detection) until the camera has turned enough to tell, and
their headings are matched against the log's ATTITUDE yaw (`pipeline/clock.py`). Works the same for
any recorder: the daemon's own recordings, or an action camera's video with a ground station's tlog
(give its frame times with `--frame-times`; a rough start time is enough, within `max_offset_s`).
"""

from __future__ import annotations

from collections.abc import Iterable

from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.pipeline.clock import ClockOffset, ClockOffsetEstimator, ClockParams
from vospoof_companion.pipeline.telemetry import AttitudeSample
from vospoof_companion.vo.odometry import VisualOdometry, VoParams

ENOUGH_TURN = 4.0  # stop the first pass once the camera has turned this many times min_turn_deg


def estimate_clock_offset(
    frames: Iterable[Frame],
    attitude: Iterable[AttitudeSample],
    intrinsics: Intrinsics,
    vo: VoParams,
    params: ClockParams | None = None,
) -> ClockOffset:
    est = ClockOffsetEstimator(params)
    for a in attitude:
        est.add_attitude(a.time_s, a.yaw_deg)
    # the rotation about the optical axis is what is matched, so roll/pitch compensation (which would
    # need the attitude at a frame time not yet known) is left out
    odometry = VisualOdometry(intrinsics, vo, stabilized=True)
    for f in frames:
        r = odometry.track(f.image, f.time_s)
        est.add_frame(f.time_s, r.heading_rad, r.chain)
        if est.turn_deg >= ENOUGH_TURN * est.p.min_turn_deg:
            break
    return est.estimate()
