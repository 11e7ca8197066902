"""Replay's clock alignment: the camera clock's offset from the telemetry's, from a video and a tlog,
in the same pass over the video as the detection.

The video's frames are tracked until the camera has turned enough to tell, and their headings matched
against the log's ATTITUDE yaw (`pipeline/clock.py`); a strapdown camera's are also matched by their
image shifts against the roll and pitch, from a minute of frames (`pipeline/sway_clock.py`), which
tells the offset where the heading cannot (a straight line, an orbit's steady turn). A stabilized
camera's tracks do not depend on the offset (only the frames' times do), so those tracks are the
pipeline's: each frame is decoded and tracked once, the offset estimated, then every frame handed on
with its time shifted. A strapdown camera's tracking needs the roll and pitch at each frame's time,
which the offset decides: the frames seen while aligning are held (decoded) and tracked again, with the
attitude, by the pipeline; a flight that turns too little for that within `MAX_HELD_BYTES` is read a
second time instead.

Works the same for any recorder: the daemon's own recordings, or an action camera's video with a
ground station's tlog (give its frame times with `--frame-times`; a rough start time is enough, within
`max_offset_s`).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.pipeline.clock import ClockOffset, ClockOffsetEstimator, ClockParams
from vospoof_companion.pipeline.pipeline import track
from vospoof_companion.pipeline.sway_clock import SwayClockEstimator
from vospoof_companion.pipeline.telemetry import AttitudeSample
from vospoof_companion.vo.odometry import TrackedFrame, VisualOdometry, VoParams

ENOUGH_TURN = 4.0  # the offset is estimated once the camera has turned this many times min_turn_deg
# a strapdown camera's frames held while aligning (work-size grey: 77 kB at 320x240, about 3,500 frames)
MAX_HELD_BYTES = 256 * 2**20


@dataclass
class Aligned:
    """The offset, and every frame of the video once, in order, on the camera's own clock: tracked
    (a stabilized camera) or still to track (a strapdown one)."""

    clock: ClockOffset
    frames: Iterator[Frame | TrackedFrame]


def align(
    frames: Iterator[Frame],
    attitude: Iterable[AttitudeSample],
    intrinsics: Intrinsics,
    vo: VoParams,
    stabilized: bool,
    reread: Callable[[], Iterator[Frame]],
    params: ClockParams | None = None,
    max_held_bytes: int = MAX_HELD_BYTES,
) -> Aligned:
    """Track `frames` until the offset can be told, estimate it, and hand every frame on. `reread`
    opens the video again from its start: only for a strapdown camera's long flight without turns."""
    est = ClockOffsetEstimator(params)
    sway = None if stabilized else SwayClockEstimator()
    by_sway: ClockOffset | None = None
    for a in attitude:
        est.add_attitude(a.time_s, a.yaw_deg)
        if sway is not None:
            sway.add_attitude(a.time_s, a.roll_deg, a.pitch_deg)
    # the rotation about the optical axis is what is matched, so roll/pitch compensation (which needs
    # the attitude at a frame time not yet known) is left out: a stabilized camera's tracking exactly
    odometry = VisualOdometry(intrinsics, vo, stabilized=True)
    held: list[Frame | TrackedFrame] | None = []
    held_bytes = 0
    for f in frames:
        r = track(odometry, f)
        est.add_frame(f.time_s, r.heading_rad, r.chain)
        if sway is not None:
            kf = r.keyframe
            sway.add_frame(f.time_s, r.chain, kf.step if kf else None, r.since_keyframe, kf is not None)
        if held is not None:
            held_bytes += 0 if stabilized else f.image.nbytes
            held.append(TrackedFrame(r) if stabilized else f)
            if held_bytes > max_held_bytes:
                held = None  # the strapdown frames are read again after the estimate
        if est.turn_deg >= ENOUGH_TURN * est.p.min_turn_deg:
            break
        if sway is not None and by_sway is None and sway.span_s >= sway.p.enough_s:
            by_sway = sway.estimate(est)  # once: where it cannot tell yet, the turns (or more sway) may
            if by_sway.observable:
                break
    if sway is not None and not (by_sway and by_sway.observable):
        by_sway = sway.estimate(est)  # over every frame seen
    clock = est.estimate() if by_sway is None else _strapdown(by_sway, est)
    if held is None:
        return Aligned(clock, iter(reread()))
    rest = (TrackedFrame(track(odometry, f)) for f in frames) if stabilized else frames
    return Aligned(clock, itertools.chain(held, rest))


def _strapdown(clock: ClockOffset, heading: ClockOffsetEstimator) -> ClockOffset:
    """A strapdown camera's clock: from its sway (`clock`) where that tells it (every swaying flight,
    orbits included, and sharper than the heading's), else from its turns as a stabilized camera's."""
    if clock.observable:
        return clock
    by_heading = heading.estimate()
    if by_heading.observable:
        return by_heading
    return dataclasses.replace(by_heading, why=f"{by_heading.why}; {clock.why}")


def estimate_clock_offset(
    frames: Iterable[Frame],
    attitude: Iterable[AttitudeSample],
    intrinsics: Intrinsics,
    vo: VoParams,
    params: ClockParams | None = None,
) -> ClockOffset:
    """The offset alone (the frames after the estimate are left unread)."""
    return align(iter(frames), attitude, intrinsics, vo, True, lambda: iter(()), params).clock
