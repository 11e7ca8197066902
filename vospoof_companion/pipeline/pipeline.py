"""The pipeline: frames and telemetry in, keyframes judged, events out.

Inputs arrive in the order they would reach a companion computer: telemetry a little after the moment
it describes, frames at their exposure time. Frames from a strapdown camera wait (briefly) for the
attitude that covers their time; keyframes wait for the GPS fix after them, so the GPS position at the
keyframe is interpolated, never extrapolated. Waiting is measured in data time (the newest input's
time), never by a clock, so a replay reproduces a live run exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

from vospoof_companion.camera.frames import Frame
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.detection.detector import Detector
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.types import DetectorOutput, Keyframe, VoStep, WindowResult
from vospoof_companion.geometry.angles import wrap_deg
from vospoof_companion.pipeline.events import (
    CameraMirrored,
    Event,
    GpsLost,
    GpsRecovered,
    HeadingFault,
    LatencyEstimated,
    Payload,
    ReceiverSpoofing,
    ReferencesLearned,
    ReferencesNotLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
    VoRecovered,
    assert_never,
)
from vospoof_companion.pipeline.lag import LagEstimate, LagEstimator, LagParams
from vospoof_companion.pipeline.receiver import ReceiverFlags
from vospoof_companion.pipeline.rotation import MIRRORED_REASON, RotationSum, Sense
from vospoof_companion.pipeline.telemetry import (
    AltitudeSample,
    ArmedSample,
    AttitudeSample,
    GpsSample,
    IntegritySample,
    RangeSample,
    Series,
    TelemetrySample,
    extrapolate_gps,
    interpolate_altitude,
    interpolate_attitude,
    interpolate_gps,
)
from vospoof_companion.pipeline.timing import OffsetKnown, TimingStatus, search_range_known
from vospoof_companion.vo.odometry import KeyframeStep, TrackedFrame, TrackResult, VisualOdometry, VoParams

STILL_MOVE = 0.05  # a VO step shorter than this (in heights) and no turn: the camera did not move


def _still(step: VoStep, turn_deg: float) -> bool:
    """The camera saw the vehicle neither move nor turn by `turn_deg` between two keyframes."""
    return abs(step.translation) < STILL_MOVE and abs(math.degrees(step.rotation_rad)) < turn_deg


@dataclass(frozen=True)
class PipelineParams:
    """From `camera.stabilized`, `gps` and `pipeline` (their defaults: config/default.yaml only,
    `config.build.shipped`); the last three are the pipeline's own constants."""

    stabilized: bool
    gps_latency_s: float  # GPS_RAW_INT describes a moment this long before its time stamp
    gps_max_gap_s: float  # fixes further apart than this do not interpolate
    gps_lost_after_s: float  # no 3D fix for this long: GPS lost
    attitude_wait_s: float  # a strapdown frame waits at most this long for its attitude
    gps_wait_s: float  # a keyframe waits at most this long for the GPS fix after it
    gps_extrapolate_s: float  # >0: a keyframe this much newer than the last fix does not wait
    # a compass yaw change between keyframes that differs from the camera's own rotation by more than this
    # is a heading fault (an EKF yaw reset, a compass switch), not a turn
    heading_step_deg: float
    lag: LagParams  # the GPS latency, estimated over the trusted period
    attitude_max_gap_s: float = 0.5
    vo_recovered_after: int = 5  # good frames in a row before VO counts as recovered
    rangefinder_fresh_s: float = 0.5  # a downward rangefinder this recent gives the height above ground


@dataclass
class PipelineCounts:
    frames: int = 0
    keyframes: int = 0
    windows: int = 0
    judged: int = 0
    gps: int = 0


@dataclass
class PipelineOutput:
    windows: list[WindowResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    keyframes: list[Keyframe] = field(default_factory=list)
    tracks: list[TrackResult] = field(default_factory=list)

    def extend(self, other: PipelineOutput) -> None:
        self.windows += other.windows
        self.events += other.events
        self.keyframes += other.keyframes
        self.tracks += other.tracks


class Pipeline:
    """Drive with `add` (each sample and frame, in arrival order), `finish` at the end."""

    def __init__(
        self,
        intrinsics: Intrinsics,
        detector: DetectorParams,
        vo: VoParams,
        params: PipelineParams,
    ) -> None:
        self.p = params
        self.vo = VisualOdometry(intrinsics, vo, stabilized=self.p.stabilized)
        self.detector = Detector(detector)
        self.lag = LagEstimator(self.p.lag, self.detector.params, self.p.gps_latency_s, self.p.gps_max_gap_s)
        # fixes are stored as stamped; the moment a fix describes is this much before its stamp: the
        # configured latency, then the estimated one
        self.gps_latency_s = self.p.gps_latency_s
        # how well the camera-to-GPS time offset is known, which decides whether turns are judged: the
        # camera clock's part is the caller's to say (`camera_clock`), the GPS latency's comes from `lag`
        latency = (
            search_range_known(self.p.gps_latency_s, self.p.lag.min_s, self.p.lag.max_s)
            if self.p.lag.enabled
            else OffsetKnown(0.0, "configured")
        )
        self.timing = TimingStatus(
            OffsetKnown.unknown("no clock alignment given"), latency, self.detector.params.max_timing_s
        )
        self._turn_check: TurnCheck | None = None  # the last said
        self._gps: Series[GpsSample] = Series(60.0)
        self._att: Series[AttitudeSample] = Series(10.0)
        self._alt: Series[AltitudeSample] = Series(30.0)
        self._range: Series[AltitudeSample] = Series(10.0)  # slant range along the airframe's down axis
        self._frames: deque[Frame | TrackedFrame] = deque()
        self._keyframes: deque[KeyframeStep] = deque()
        self._kf_index = 0
        self._last_kf_time: float | None = None
        self.receiver = ReceiverFlags()
        self.now = float("-inf")  # the newest input's time
        self._last_3d: float | None = None
        self._gps_ok = False
        self._seen_loss = False
        self._vo_problem = ""
        self._good_run = 0
        self._last_yaw: float | None = None
        self._yaw_correction = 0.0  # the heading faults so far: compass yaw steps the camera did not see
        self._rotation = RotationSum()  # the image's sense of rotation against the compass (a mirror)
        self._armed: list[ArmedSample] = []  # each change of the armed state (none known: armed)
        self.counts = PipelineCounts()

    # -- inputs -------------------------------------------------------------------------------------

    # Each input may carry its arrival time (when it reached the companion, on the data's time base);
    # waiting and timeouts are measured in arrival time. Without it, the sample's own time is used.

    def add(
        self, item: TelemetrySample | Frame | TrackedFrame, arrival_s: float | None = None
    ) -> PipelineOutput:
        """Any input, by its type: the one dispatch of telemetry that replay, `check` and the daemon use
        (a new sample type is a mypy error here until it has its input)."""
        match item:
            case GpsSample():
                return self.gps(item, arrival_s)
            case AttitudeSample():
                return self.attitude(item, arrival_s)
            case RangeSample():  # before AltitudeSample, which it is too
                return self.rangefinder(item, arrival_s)
            case AltitudeSample():
                return self.altitude(item, arrival_s)
            case IntegritySample():
                return self.integrity(item, arrival_s)
            case ArmedSample():
                return self.armed(item, arrival_s)
            case Frame() | TrackedFrame():
                return self.frame(item, arrival_s)
            case _:
                assert_never(item)

    @property
    def gps_ok(self) -> bool:
        """A 3D fix within the last `gps_lost_after_s`."""
        return self._gps_ok

    def gps(self, s: GpsSample, arrival_s: float | None = None) -> PipelineOutput:
        self._gps.add(s)
        self.lag.add_gps(s)
        self.counts.gps += 1
        out = PipelineOutput()
        self._advance(s.time_s if arrival_s is None else arrival_s, out)
        if s.fix_type >= 3:
            self._last_3d = s.time_s
            if not self._gps_ok:
                self._gps_ok = True
                if self._seen_loss:
                    t = s.time_s - self.gps_latency_s
                    out.events.append(Event(t, s.lat_deg, s.lon_deg, GpsRecovered(s.fix_type)))
        # a fix below 3D is not yet a loss: GPS is lost after `gps_lost_after_s` without a 3D fix (_advance),
        # so a receiver flickering between 2D and 3D does not flood the ground station
        return out

    def attitude(self, s: AttitudeSample, arrival_s: float | None = None) -> PipelineOutput:
        self._att.add(s)
        self.lag.add_attitude(s)
        out = PipelineOutput()
        self._advance(s.time_s if arrival_s is None else arrival_s, out)
        return out

    def altitude(self, s: AltitudeSample, arrival_s: float | None = None) -> PipelineOutput:
        self._alt.add(s)
        out = PipelineOutput()
        self._advance(s.time_s if arrival_s is None else arrival_s, out)
        return out

    def integrity(self, s: IntegritySample, arrival_s: float | None = None) -> PipelineOutput:
        """GNSS_INTEGRITY: a change of a receiver's spoofing state is an event; keyframes carry it."""
        out = PipelineOutput()
        t = self.receiver.add(s)
        if t is not None:
            out.events.append(self._event(t.time_s, ReceiverSpoofing(t.receiver, t.state, t.was)))
        self._advance(s.time_s if arrival_s is None else arrival_s, out)
        return out

    def rangefinder(self, s: RangeSample, arrival_s: float | None = None) -> PipelineOutput:
        """A downward rangefinder in range (DISTANCE_SENSOR): preferred to `altitude` while fresh."""
        self._range.add(s)
        out = PipelineOutput()
        self._advance(s.time_s if arrival_s is None else arrival_s, out)
        return out

    def armed(self, s: ArmedSample, arrival_s: float | None = None) -> PipelineOutput:
        """The vehicle's armed state (HEARTBEAT), kept as its changes so that a keyframe judged later is
        judged by the state at its own time."""
        if not self._armed or self._armed[-1].armed != s.armed:
            self._armed.append(s)
        out = PipelineOutput()
        self._advance(s.time_s if arrival_s is None else arrival_s, out)
        return out

    def _disarmed_at(self, t: float) -> bool:
        state = next((s for s in reversed(self._armed) if s.time_s <= t), None)
        return state is not None and not state.armed

    def frame(self, f: Frame | TrackedFrame, arrival_s: float | None = None) -> PipelineOutput:
        """A frame, or one already tracked (replay's one pass; a stabilized camera only)."""
        if isinstance(f, TrackedFrame) and not self.p.stabilized:
            raise ValueError("a strapdown camera's frames are tracked here, with the attitude at their time")
        self._frames.append(f)
        self.counts.frames += 1
        out = PipelineOutput()
        self._advance(f.time_s if arrival_s is None else arrival_s, out)
        return out

    def finish(self) -> PipelineOutput:
        """End of data: process what is still waiting, with whatever telemetry there is."""
        out = PipelineOutput()
        self._drain_frames(out, force=True)  # drains the waiting keyframes too
        return out

    def camera_clock(self, known: OffsetKnown) -> None:
        """How well the camera clock's offset is known (configured, estimated, or not): replay says it
        before the first frame, from its clock alignment; the daemon, from its configuration."""
        self.timing = dataclasses.replace(self.timing, camera_clock=known)

    # -- internals ----------------------------------------------------------------------------------

    def _advance(self, t: float, out: PipelineOutput) -> None:
        if t > self.now:
            self.now = t
        silent = self.now - (self._last_3d or 0.0)
        if self._gps_ok and silent > self.p.gps_lost_after_s:
            self._lose_gps(self.now, f"no 3D fix for {silent:.1f} s", out)
        self._drain_frames(out)  # and, at its end, the keyframes

    def _lose_gps(self, t: float, why: str, out: PipelineOutput) -> None:
        self._gps_ok = False
        self._seen_loss = True
        latest = self._gps.latest
        lat, lon = (latest.lat_deg, latest.lon_deg) if latest else (None, None)
        out.events.append(Event(t, lat, lon, GpsLost(why)))

    def _drain_frames(self, out: PipelineOutput, force: bool = False) -> None:
        while self._frames:
            f = self._frames[0]
            attitude = None
            if not self.p.stabilized:
                covered = self._att.latest is not None and self._att.latest.time_s >= f.time_s
                if not (covered or force or self.now - f.time_s > self.p.attitude_wait_s):
                    break  # this frame waits for its attitude; keyframes already made need not
                a = interpolate_attitude(self._att, f.time_s, self.p.attitude_max_gap_s)
                attitude = None if a is None else (a.roll_deg, a.pitch_deg)
            self._frames.popleft()
            r = f.result if isinstance(f, TrackedFrame) else track(self.vo, f, attitude)
            out.tracks.append(r)
            self._vo_state(r, out)
            if r.keyframe is not None:
                self._keyframes.append(r.keyframe)
        self._drain_keyframes(out, force)

    def _vo_state(self, r: TrackResult, out: PipelineOutput) -> None:
        if r.problem:
            self._good_run = 0
            if not self._vo_problem:
                self._vo_problem = r.problem
                out.events.append(self._event(r.time_s, VoDegraded(r.problem)))
        elif self._vo_problem:
            self._good_run += 1
            if self._good_run >= self.p.vo_recovered_after:
                out.events.append(self._event(r.time_s, VoRecovered(self._vo_problem)))
                self._vo_problem = ""

    def _event(self, t: float, payload: Payload) -> Event:
        """An event at data time `t`, placed where the GPS said the vehicle was then."""
        g = interpolate_gps(self._gps, t + self.gps_latency_s, self.p.gps_max_gap_s) or self._gps.latest
        return Event(t, g.lat_deg if g else None, g.lon_deg if g else None, payload)

    def _drain_keyframes(self, out: PipelineOutput, force: bool = False) -> None:
        while self._keyframes:
            k = self._keyframes[0]
            latest = self._gps.latest
            t_gps = k.time_s + self.gps_latency_s  # the stamp of a fix describing the keyframe's moment
            covered = latest is not None and latest.time_s >= t_gps
            ahead = latest is not None and 0 < t_gps - latest.time_s <= self.p.gps_extrapolate_s
            if not (covered or ahead or force or self.now - k.time_s > self.p.gps_wait_s):
                return
            # and for the ATTITUDE after it (where there is any): at 4 Hz (a ground station's rate on
            # the channel) the fix often comes first, and a keyframe without a yaw has no course
            att = self._att.latest
            if (
                att is not None
                and att.time_s < k.time_s
                and not (force or self.now - k.time_s > self.p.gps_wait_s)
            ):
                return
            self._keyframes.popleft()
            fix = (
                extrapolate_gps(self._gps, t_gps, self.p.gps_max_gap_s)
                if ahead and not covered
                else interpolate_gps(self._gps, t_gps, self.p.gps_max_gap_s)
            )
            att = interpolate_attitude(self._att, k.time_s, self.p.attitude_max_gap_s)
            agl = self._height(k.time_s, att)
            yaw = self._heading(k, att, out)
            step = k.step
            if self._rotation.sense is Sense.MIRRORED and step is not None:
                # a mirrored image is not the ground's motion: never judged (the event said why)
                step = dataclasses.replace(step, quality=step.quality.degrade(MIRRORED_REASON))
            receiver = self.receiver.worst(self._last_kf_time, k.time_s) if self.receiver.seen else None
            self._say_turn_check(k.time_s, out)
            timing = self.timing.bound_s
            kf = Keyframe(self._kf_index, k.time_s, step, fix, agl, yaw, receiver, timing)
            self._last_kf_time = k.time_s
            self._kf_index += 1
            self.counts.keyframes += 1
            out.keyframes.append(kf)
            self._judge(self.detector.update(kf), out)
            estimate = self.lag.add_keyframe(dataclasses.replace(kf, gps=None))
            if estimate is not None:
                self._apply_lag(estimate, kf.time_s, out)

    def _say_turn_check(self, t: float, out: PipelineOutput) -> None:
        """At the first keyframe, and whenever it changes: whether turns are judged, and why not."""
        s = self.timing
        pairs = not s.on and s.bound_s is not None and self.detector.params.turn_max_timing_deg > 0
        check = TurnCheck(
            s.on, s.bound_s, s.camera_clock.uncertainty_s, s.gps_latency.uncertainty_s, s.max_s, s.why, pairs
        )
        last = self._turn_check
        if last is None or (last.on, last.why, last.steady_pairs) != (check.on, check.why, pairs):
            self._turn_check = check
            out.events.append(self._event(t, check))

    def _heading(self, k: KeyframeStep, att: AttitudeSample | None, out: PipelineOutput) -> float | None:
        """The keyframe's compass heading, checked against what the camera saw turn: a yaw change the
        images do not show (an EKF yaw reset, a compass switch) is a heading-source fault, not a turn of
        the GPS course. That keyframe's heading abstains, the step is reported, and later headings are
        corrected by it, so the course goes on against the same reference. On a vehicle disarmed and
        still (the camera saw it neither turn nor move) the step is its attitude estimator settling after
        the autopilot's boot (ArduCopter SITL: two steps of about 20 degrees at each boot): no fault,
        nothing to correct, that keyframe's heading abstains."""
        if att is None:
            self._last_yaw = None
            return None
        yaw, last = att.yaw_deg, self._last_yaw
        self._last_yaw = yaw
        step = k.step
        if last is None or step is None or step.quality.degraded:
            return (yaw - self._yaw_correction) % 360.0
        seen = -math.degrees(step.rotation_rad)  # VO turns counter-clockwise positive, the compass clockwise
        unexplained = wrap_deg(yaw - last - seen)
        mirrored = abs(wrap_deg(yaw - last + seen)) <= self.p.heading_step_deg  # the turn, the wrong way
        if abs(unexplained) <= self.p.heading_step_deg or mirrored:
            self._sense(k.time_s, -seen, wrap_deg(yaw - last), out)
        if abs(unexplained) <= self.p.heading_step_deg or self._rotation.sense is Sense.MIRRORED:
            return (yaw - self._yaw_correction) % 360.0
        if self._disarmed_at(k.time_s) and _still(step, self.p.heading_step_deg):
            return None
        self._yaw_correction += unexplained
        out.events.append(self._event(k.time_s, HeadingFault(unexplained, yaw - last, seen)))
        return None

    def _sense(self, t: float, image_deg: float, compass_deg: float, out: PipelineOutput) -> None:
        """The image's sense of rotation against the compass (`pipeline/rotation.py`, as `check`
        judges it): once mirrored, said once, and no keyframe is judged from then on."""
        if self._rotation.add(image_deg, compass_deg) is Sense.MIRRORED:
            r = self._rotation
            out.events.append(self._event(t, CameraMirrored(r.image_deg, r.compass_deg)))

    def _height(self, t: float, att: AttitudeSample | None) -> float | None:
        """Height above ground at `t`: the rangefinder's range levelled by the attitude while it is fresh
        (it measures the ground itself), else the altitude source (height above home)."""
        r = interpolate_altitude(self._range, t, self.p.rangefinder_fresh_s)
        if r is not None and att is not None:
            return r * math.cos(math.radians(att.roll_deg)) * math.cos(math.radians(att.pitch_deg))
        return interpolate_altitude(self._alt, t, 1.0)

    def _apply_lag(self, e: LagEstimate, t: float, out: PipelineOutput) -> None:
        self.gps_latency_s = e.latency_s
        latency = (
            OffsetKnown(e.uncertainty_s, "estimated")
            if e.observable and e.method == "course"
            else search_range_known(e.latency_s, self.p.lag.min_s, self.p.lag.max_s)
        )
        self.timing = dataclasses.replace(self.timing, gps_latency=latency)
        payload = LatencyEstimated(
            e.latency_s,
            self.p.gps_latency_s,
            e.observable,
            e.uncertainty_s,
            e.cost_m,
            e.configured_cost_m,
            e.windows,
            e.method,
            e.why,
        )
        out.events.append(self._event(t, payload))

    def _judge(self, d: DetectorOutput, out: PipelineOutput) -> None:
        w = d.window
        if w is None:
            return
        if d.learned:
            # the trusted period's references, reported once: what "genuine" means for this airframe
            out.events.append(self._event(w.end_time_s, ReferencesLearned(dict(d.learned))))
        if d.not_learned:
            # the trusted period is over and some reference could not be learned in it: say why
            out.events.append(self._event(w.end_time_s, ReferencesNotLearned(dict(d.not_learned))))
        self.counts.windows += 1
        self.counts.judged += w.judged
        out.windows.append(w)
        c = d.change
        if c is not None:
            # the event's time is when it became known (the window's last keyframe); the change's own time
            # and place (the window's centre) are the paper's "time and location of spoofing"
            payload = (
                SpoofingDeclared(c, dict(w.measures))
                if c.kind == SpoofingDeclared.kind
                else SpoofingCleared(c)
            )
            out.events.append(Event(w.end_time_s, c.lat_deg, c.lon_deg, payload))


def track(vo: VisualOdometry, f: Frame, attitude_deg: tuple[float, float] | None = None) -> TrackResult:
    """One frame through VO, as the pipeline tracks it (replay's one pass tracks the same way): a frame
    whose time is uncertain is blind."""
    return vo.track(f.image, f.time_s, attitude_deg, blind="time_uncertain" if f.time_uncertain else "")
