"""Data that flows through the core. Frozen dataclasses: a keyframe is a fact, not a mutable object."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field


@dataclass(frozen=True)
class StepQuality:
    """How much a VO step can be trusted. `degraded` steps are never judged (blindness is not an alarm)."""

    inliers: int = 0
    inlier_ratio: float = 1.0
    residual_px: float = 0.0
    degraded: bool = False
    reason: str = ""

    def degrade(self, reason: str) -> StepQuality:
        """The same figures, marked degraded for `reason` (never judged)."""
        return dataclasses.replace(self, degraded=True, reason=reason)


@dataclass(frozen=True)
class VoStep:
    """Camera motion from the previous keyframe to this one, as a downward camera sees it.

    `translation` is the camera displacement (x right, y towards the nose, i.e. image up) expressed in
    the previous keyframe's camera frame, in units of the previous keyframe's height above ground
    (normalised image coordinates: pixels / focal length). `rotation_rad` is the rotation of this
    keyframe's camera frame relative to the previous one, counter-clockwise positive (a turn of the
    nose to the right is negative). `scale` is the height ratio h_this / h_previous: the paper's
    lambda between consecutive stereo models (Eq. 4).
    """

    translation: complex
    rotation_rad: float = 0.0
    scale: float = 1.0
    quality: StepQuality = field(default_factory=StepQuality)


@dataclass(frozen=True)
class GpsFix:
    """A GPS position as the receiver reported it (GPS_RAW_INT), at the keyframe's time."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    fix_type: int = 3


@dataclass(frozen=True)
class Keyframe:
    """One keyframe: its time (Unix seconds, from the data), the VO step into it and the GPS fix."""

    index: int
    time_s: float
    step: VoStep | None
    gps: GpsFix | None
    agl_m: float | None = None  # height above ground, when known: gives VO a metric scale
    yaw_deg: float | None = None  # compass heading of the camera's top edge (ATTITUDE yaw), when known
    # the worst GNSS_INTEGRITY.spoofing_state any receiver reported since the keyframe before (held
    # from earlier when none came in between); None without GNSS_INTEGRITY (detection/receiver.py)
    gnss_spoofing: int | None = None
    # how well the camera-to-GPS time offset of this keyframe's GPS fix is known, seconds (a bound: the
    # camera clock's uncertainty plus the GPS latency's; 0 where both are configured); None: not known.
    # The turn check judges only where it is within `max_timing_s` (pipeline/timing.py)
    timing_s: float | None = None


@dataclass(frozen=True)
class WindowResult:
    """The comparison of one window, centred on keyframe `center_index`.

    Unjudged windows (`judged` False) carry the reason and no measures; they are never flagged.
    Distances (SEDCP, HOD_TD) are in units of the window's first VO step, as in the paper.
    """

    center_index: int
    center_time_s: float
    start_time_s: float
    end_time_s: float
    lat_deg: float | None
    lon_deg: float | None
    judged: bool
    reason: str = ""
    # the window's newest keyframe (judged windows): with the centres, every fix a CUSUM's samples
    # span, where its change point is placed
    newest: Onset | None = None
    measures: dict[str, float] = field(default_factory=dict)
    flags: dict[str, bool] = field(default_factory=dict)
    sedcp_m: float | None = None
    unit_m: float | None = None
    unit_source: str = ""
    fit_scale: float | None = None
    fit_rotation_deg: float | None = None
    # the endpoint fit's lever: the GPS points' mean distance from the first over the chord (1/2 on a
    # straight window; the distance floor's factor is made from it, `window.floor_factor`)
    fit_lever: float | None = None
    # the fit's rotation less the first keyframe's compass yaw: how far the GPS course is turned from the
    # camera's (constant while GPS is genuine: mounting, declination); None without ATTITUDE yaw
    course_offset_deg: float | None = None
    gps_span_m: float | None = None  # GPS distance between the window's first and last fixes
    # how much the camera's track turns along the window (sum of the angles between consecutive VO
    # displacements): where it turns, a small GPS-to-camera time offset looks like a course offset
    track_turn_deg: float | None = None
    # GPS length of the window's straight, steady steps, on which course is judged (see
    # detection/window.py `_straight_steps`): a window holding a turn keeps its straight legs
    course_span_m: float | None = None
    # the same for one step alone, the window's second newest (the newest whose turn on both sides is
    # known): as the window slides, every step is that step of one window only, so the course CUSUM,
    # fed these, counts each metre of track once (`detection/course_speed.py`); None where it is not
    # straight and steady, or without a yaw
    step_offset_deg: float | None = None
    step_span_m: float | None = None  # its GPS length
    step_time_s: tuple[float, float] | None = None  # its first and last keyframes' times
    # how much more the GPS track turns than the camera's per step, in each turn's direction (degrees,
    # weighted by length; see detection/window.py `_turn_excess`), over the window's turning pairs, and
    # their GPS length: None where no pair is judged (no turn, or the time offset is not known)
    turn_excess_deg: float | None = None
    turn_span_m: float | None = None
    # the same for one pair alone, the window's second newest (into its second newest keyframe: the
    # newest with a step after it), measured between the two-step chords either side
    # (`detection/window.py` `_pair_excess`): as the window slides, every pair is that pair of one
    # window only, so the turn CUSUM, fed these, counts each pair once (`detection/course_speed.py`);
    # its weight (the shorter GPS step, metres, signed as the camera turns: + clockwise), and its
    # three keyframes' times. None where that pair is not judged for turn
    turn_pair_deg: float | None = None
    turn_pair_m: float | None = None
    turn_pair_time_s: tuple[float, float, float] | None = None
    # the same where that pair goes straight (the camera turns by at most course.max_step_turn_deg
    # there, at steady speed, both GPS steps long enough, the timing known): not judged for turn, but
    # a run of pairs turning one way may go on through it (`CourseSpeed._pair_across`), its excess
    # signed as a clockwise turn's
    turn_bridge_deg: float | None = None
    turn_bridge_m: float | None = None
    turn_bridge_time_s: tuple[float, float, float] | None = None
    # log(GPS distance / VO distance in metres) between the window's ends: about 0 while GPS is genuine;
    # None without a height above ground to give VO its scale
    log_scale: float | None = None
    # the window's steps in metres, GPS and camera, for the speed CUSUM (None without a height above
    # ground to give VO its scale)
    speed_steps: SpeedSteps | None = None
    # log of VO's height ratio across the window less the altitude source's: the ground is not level
    # (or the altitude is not the height above it) where this is far from 0
    level_mismatch: float | None = None

    @property
    def flagged(self) -> bool:
        return any(self.flags.values())

    @functools.cached_property
    def where(self) -> Onset:
        """Its centre as an onset: a CUSUM's change point is one window, asked for by every window after
        it while the sum stays over 0, so it is made once (a frozen dataclass still has a __dict__)."""
        return Onset(self.center_index, self.center_time_s, self.lat_deg, self.lon_deg)


@dataclass(frozen=True)
class SpeedSteps:
    """A window's steps as the speed CUSUM takes them (`detection/course_speed.py`): its keyframes'
    times (k), and each step's GPS length along the camera's step and the camera's length (k - 1,
    into keyframes 1 .. k-1), metres (VO's step times its first keyframe's height above ground). As
    the window slides, each window's newest step is news, and steps of windows not judged for speed
    are in a later window that is."""

    time_s: tuple[float, ...]
    gps_m: tuple[float, ...]
    vo_m: tuple[float, ...]


@dataclass(frozen=True)
class Onset:
    """Where and when a departure began: the time, and the keyframe (a window's centre) at or before it,
    the last fix known genuine, and its place."""

    index: int
    time_s: float
    lat_deg: float | None
    lon_deg: float | None


@dataclass(frozen=True)
class ChangePoint:
    """A CUSUM's estimate of where its departure began (`detection/sequential.py`), and the earliest time
    its fit finds plausible: GPS is trusted up to that (camera_nav rebases on the last fix before it)."""

    onset: Onset
    earliest_s: float


@dataclass(frozen=True)
class StateChange:
    """Spoofing declared or cleared: the paper's "time and location of spoofing"."""

    kind: str  # "spoofing_declared" | "spoofing_cleared"
    time_s: float
    lat_deg: float | None
    lon_deg: float | None
    center_index: int
    onset_time_s: float | None = None
    onset_lat_deg: float | None = None
    onset_lon_deg: float | None = None
    onset_index: int | None = None
    votes: int = 0
    of: int = 0
    measures: tuple[str, ...] = ()
    # what fired, by how much: measure -> (value, threshold), for each flagging declaration measure
    fired: dict[str, tuple[float, float]] = field(default_factory=dict)
    immediate: bool = False  # declared by a sequential test at once, not by ceil(k/2) votes
    # where the onset comes from: "cusum" (the declaring CUSUM's change point, fitted to its recent
    # samples) or "votes" (the first voting window in the history)
    onset_source: str = ""
    # the earliest the departure could have begun: the change point's lower bound, or the first voting
    # window's start (its fake positions may be anywhere in it); GPS is trusted up to here
    onset_earliest_s: float | None = None


@dataclass(frozen=True)
class DetectorOutput:
    """What one keyframe produced: at most one window (the one it completed) and one state change."""

    window: WindowResult | None = None
    change: StateChange | None = None
    learned: dict[str, float] | None = None  # references just learned over the trusted period
    # references the trusted period could not yield, reported once at its end: name -> why
    not_learned: dict[str, str] | None = None
