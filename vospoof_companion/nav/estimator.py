"""The camera's navigation estimate for the autopilot (`failsafe.action: camera_nav`): pure, given the time.

Fed the pipeline's outputs in order (its keyframes, its frames' tracks, the references it learned) and
the autopilot's EKF origin (GPS_GLOBAL_ORIGIN), it answers `at(t)`: the vehicle's position in NED metres
from that origin and its NED velocity, with their variances.

- Before a declaration the position is the GPS-consistent one (each keyframe's fix, in NED from the
  origin); between keyframes it follows the camera's own track at the frame rate.
- At a declaration it is rebased on the last trusted fix (the last keyframe with a 3D fix at or before
  the declaration's onset) and carried forward by the camera's metric track since then: each VO step,
  in its keyframe's frame and height units, scaled by that keyframe's height above ground (the
  pipeline's: a fresh rangefinder, else the altitude) and by the speed reference learned over the
  trusted period (VO's scale calibrated against genuine GPS), and turned north by the trusted
  keyframe's compass yaw (ATTITUDE) turned on by the rotation VO saw since (the autopilot's yaw after
  the onset is its EKF's, which had the spoofed GPS); across a step VO did not see, by the compass,
  less the offset the camera's heading had from it. The position's variance grows with the distance
  flown on the camera.
- Where VO loses the ground for a moment (a restart: the step across the gap unknown), the carried
  position is bridged from the last frame before the gap: by the autopilot's own position where its
  EKF is on the camera (it dead-reckons on its IMU across the gap; up to `INERTIAL_BRIDGE_S`), else by
  the camera's velocity there, its error growing with the gap (`BRIDGE_ACCEL_MPS2`: a copter's
  acceleration unseen); a gap neither covers (over `BRIDGE_S` without the EKF) loses the position
  (`DEGRADED_VAR`), which the daemon stops sending and says.
- The velocity is the camera's at all times (the frames' positions over `VELOCITY_SPAN_S`), its variance
  from VO's own quality (inlier ratio, residual).
- An estimate is only ever of the newest frame: a frame VO could not place gives none (the autopilot
  must not take an old position for a new one).

No clock and no I/O here: the daemon (`daemon/camera_nav.py`) feeds it, asks it at each frame and sends.
"""

from __future__ import annotations

import cmath
import math
from collections import deque
from dataclasses import dataclass

from vospoof_companion.detection.types import Keyframe, StepQuality, VoStep
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.vo.odometry import TrackResult

GPS_SIGMA_M = 1.5  # a genuine fix's horizontal error (1 sigma), the position's floor
DRIFT_PER_M = 0.02  # the carried position's error grows by this much per metre flown on the camera
STEP_SIGMA_REL = 0.01  # a good VO step's relative error; bad inliers and residuals add to it
STEP_SIGMA_MIN_M = 0.02
VELOCITY_SIGMA_MIN = 0.1  # m/s
VELOCITY_SPAN_S = 0.5  # the velocity is the frames' positions differenced over this long
BRIDGE_S = 3.0  # a VO gap up to this long is bridged by the velocity before it; longer: the position is lost
BRIDGE_ACCEL_MPS2 = 3.0  # what the vehicle may have accelerated unseen across a gap (a copter's)
# across a gap the EKF bridged on its IMU (its position fed by the camera until then): up to this long,
# its error growing by these
INERTIAL_BRIDGE_S, INERTIAL_SIGMA_MPS, INERTIAL_ACCEL_MPS2 = 10.0, 0.3, 0.5
HISTORY_S = 300.0  # keyframes kept to rebase on an onset this far back
DEGRADED_VAR = 1.0e4  # m^2, (m/s)^2: what VO cannot see is said with a variance nothing trusts

Ned = tuple[float, float, float]


@dataclass(frozen=True)
class Origin:
    """The autopilot's EKF origin (GPS_GLOBAL_ORIGIN), which is not necessarily home."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class NavEstimate:
    time_s: float  # the data time it describes (a frame's)
    north_m: float
    east_m: float
    down_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    position_var_m2: float  # horizontal, per axis
    velocity_var: float  # (m/s)^2, per axis
    carried: bool  # True: the last trusted fix carried forward by the camera (after a declaration)
    flown_m: float  # distance flown on the camera since that fix (0 before a declaration)
    resets: int  # how many times the position was rebased (MAVLink's reset_counter)


@dataclass
class _Point:
    """A keyframe's place: NED position, its variance, and what turns its next step into metres."""

    time_s: float
    ned: Ned | None
    var: float
    agl_m: float | None
    yaw_deg: float | None
    gps_ned: Ned | None
    step: VoStep | None  # the VO step into it (from the previous keyframe)
    flown_m: float = 0.0
    # the camera's own track (NED metres from where it last restarted, and which restart): the velocity
    # is differenced on it, so a GPS fix's noise or a rebase never shows as a velocity
    cam: tuple[float, float, float] = (0.0, 0.0, 0.0)
    chain: int = 0
    gap: tuple[float, float, float, float] | None = None  # the motion across a VO gap into it (`_gap`)
    # the heading its next step is turned north by: the compass while GPS is trusted; carried, the
    # trusted keyframe's compass heading turned by the camera's own rotation since (`_heading`)
    heading: float | None = None


def step_sigma_rel(q: StepQuality) -> float:
    """A VO step's relative error from its own quality: more outliers and a larger residual, less trust."""
    return STEP_SIGMA_REL + 0.1 * (1.0 - q.inlier_ratio) + 0.005 * min(q.residual_px, 20.0)


def north_east(translation: complex, agl_m: float, yaw_deg: float, scale: float) -> tuple[float, float]:
    """A camera displacement (x right, y towards the top edge, in units of the height above ground) in
    metres north and east, the camera's top edge pointing `yaw_deg` clockwise from north."""
    d = translation * agl_m * scale
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return d.imag * c - d.real * s, d.imag * s + d.real * c


class CameraNav:
    """Feed `origin`, `keyframe`, `track`, `references`, `declared`/`cleared` in order; ask `at(t)`."""

    def __init__(self) -> None:
        self._plane: LocalTangentPlane | None = None
        self._origin_alt = 0.0
        self._scale = 1.0  # exp(speed reference): VO metres to true metres
        self._points: deque[_Point] = deque()
        self._pending: deque[tuple[float, VoStep | None]] = deque()  # camera keyframes not yet in `_points`
        self._since: tuple[float, VoStep] | None = None  # the newest frame's motion from its keyframe
        self._track_s = -math.inf  # the newest frame's time
        self._measured: tuple[float, Ned] | None = None  # the newest velocity measured, and its time
        self._inertial: deque[tuple[float, float, float]] = deque()  # the EKF's position on the camera
        # the frames' (time, position, camera-track position, chain)
        self._frames: deque[tuple[float, Ned, Ned, int]] = deque()
        self._carried = False
        self._resets = 0
        self._quality = 0.0  # the newest step's relative error

    # -- inputs -------------------------------------------------------------------------------------

    def origin(self, o: Origin) -> None:
        """GPS_GLOBAL_ORIGIN: positions are NED from here (a new origin re-expresses the GPS ones)."""
        self._plane = LocalTangentPlane(o.lat_deg, o.lon_deg, o.alt_m)
        self._origin_alt = o.alt_m

    @property
    def has_origin(self) -> bool:
        return self._plane is not None

    @property
    def agl_m(self) -> float | None:
        """The newest keyframe's height above ground (None before one, or where it had none)."""
        return self._points[-1].agl_m if self._points else None

    def references(self, refs: dict[str, float]) -> None:
        """The trusted period's references: `speed_log_scale` is log(GPS distance / VO distance)."""
        log_scale = refs.get("speed_log_scale")
        if log_scale is not None and math.isfinite(log_scale):
            self._scale = math.exp(log_scale)

    def inertial(self, t: float, north_m: float, east_m: float) -> None:
        """The autopilot's own position (LOCAL_POSITION_NED, NED from the same origin) at time `t`, fed
        only while its EKF is on the camera: across a gap the camera did not see it is the EKF's
        inertial dead-reckoning, independent of the GPS."""
        self._inertial.append((t, north_m, east_m))
        while self._inertial and self._inertial[0][0] < t - 2 * INERTIAL_BRIDGE_S:
            self._inertial.popleft()

    def track(self, r: TrackResult) -> None:
        """A frame: a new camera keyframe's step (its place follows once the pipeline's keyframe, with its
        height and yaw, arrives), or the motion since the keyframe."""
        self._track_s = r.time_s
        if r.keyframe is not None:
            placed = self._points[-1].time_s if self._points else -math.inf
            if r.keyframe.time_s > placed:  # the pipeline's keyframe may have come first
                self._pending.append((r.keyframe.time_s, r.keyframe.step))
            self._since = None
        elif r.since_keyframe is not None and not r.problem:
            self._since = (r.time_s, r.since_keyframe)
        else:
            self._since = None
            return  # VO did not place this frame: it is not at the keyframe's place (that is the past)
        pos = self._frame_position()
        if pos is not None:
            self._frames.append((r.time_s, *pos))
            v = self._velocity()
            if v is not None:
                self._measured = (r.time_s, v)
            while self._frames and self._frames[0][0] < r.time_s - 2 * VELOCITY_SPAN_S:
                self._frames.popleft()

    def keyframe(self, kf: Keyframe) -> None:
        """The pipeline's keyframe: its GPS fix, height above ground and compass yaw."""
        while self._pending and self._pending[0][0] < kf.time_s:
            self._pending.popleft()  # a camera keyframe the pipeline dropped: its step is in the next
        if self._pending and self._pending[0][0] == kf.time_s:
            self._pending.popleft()
        gps = self._gps_ned(kf)
        p = _Point(kf.time_s, None, math.inf, kf.agl_m, kf.yaw_deg, gps, kf.step, heading=kf.yaw_deg)
        prev = self._points[-1] if self._points else None
        if prev is not None and self._metric(p.step, prev) is None:
            p.gap = self._gap(p, prev)
        self._follow(p, prev)
        self._place(p, prev)
        self._points.append(p)
        self._place_frame_at(kf.time_s)
        while self._points and self._points[0].time_s < kf.time_s - HISTORY_S:
            self._points.popleft()

    def declared(self, onset_s: float) -> bool:
        """Spoofing declared, GPS untrusted from `onset_s` on: rebase on the last fix before it and carry
        it forward by the camera. False when there is no such fix in the history (nothing to carry)."""
        anchor = next(
            (
                i
                for i in range(len(self._points) - 1, -1, -1)
                if self._points[i].time_s <= onset_s and self._points[i].gps_ned is not None
            ),
            None,
        )
        if anchor is None:
            return False
        self._carried = True
        self._resets += 1
        a = self._points[anchor]
        a.ned, a.var, a.flown_m, a.heading = a.gps_ned, GPS_SIGMA_M**2, 0.0, a.yaw_deg
        for i in range(anchor + 1, len(self._points)):
            self._place(self._points[i], self._points[i - 1])
        self._replace_last_frame()
        return True

    def cleared(self) -> None:
        """Spoofing cleared: GPS is consistent again, positions are its own from the next keyframe."""
        if self._carried:
            self._carried = False
            self._resets += 1
            last = self._points[-1] if self._points else None
            if last is not None and last.gps_ned is not None:
                last.ned, last.var, last.flown_m = last.gps_ned, GPS_SIGMA_M**2, 0.0
            if last is not None:
                last.heading = last.yaw_deg
            self._replace_last_frame()

    def _place_frame_at(self, t: float) -> None:
        """The newest frame is this keyframe's and could not be placed before (VO restarted on it, the
        step across unknown until the keyframe was bridged): placed now, the new chain's first."""
        if self._track_s != t or self._pending or (self._frames and self._frames[-1][0] >= t):
            return
        pos = self._frame_position()
        if pos is not None:
            self._frames.append((t, *pos))

    def _replace_last_frame(self) -> None:
        """After a rebase: the newest frame's position from the rebased keyframes (its camera track and
        so the velocity are unchanged)."""
        pos = self._frame_position()
        if pos is not None and self._frames:
            self._frames[-1] = (self._frames[-1][0], *pos)

    # -- output -------------------------------------------------------------------------------------

    def at(self, t: float) -> NavEstimate | None:
        """The estimate of the frame at data time `t`, or None: no origin, no placed keyframe, no height or
        yaw to scale and turn the camera's track, or that frame not placed (VO lost it): the newest
        frame placed is older than `t`."""
        if not self._frames or self._frames[-1][0] < t:
            return None
        _, (n, e, d), _, _ = self._frames[-1]
        v = self._velocity()
        last = self._points[-1]
        vel_var = DEGRADED_VAR  # one frame on a new chain has no velocity yet
        if v is not None:
            vel_var = max(VELOCITY_SIGMA_MIN, self._quality * math.hypot(v[0], v[1])) ** 2
        v = v or (0.0, 0.0, 0.0)
        pos_var = last.var if math.isfinite(last.var) else DEGRADED_VAR
        if not (math.isfinite(self._quality) and last.step is not None) and self._carried:
            vel_var = pos_var = DEGRADED_VAR
        return NavEstimate(
            t, n, e, d, v[0], v[1], v[2], pos_var, vel_var, self._carried, last.flown_m, self._resets
        )

    # -- internals ----------------------------------------------------------------------------------

    def _velocity(self) -> Ned | None:
        """The newest frame's velocity (NED m/s): its camera-track position differenced over
        `VELOCITY_SPAN_S` on the same chain; None while the chain has one frame."""
        if not self._frames:
            return None
        t_last, _, cam, chain = self._frames[-1]
        old = next(f for f in self._frames if f[0] >= t_last - VELOCITY_SPAN_S and f[3] == chain)
        dt = t_last - old[0]
        if not dt > 0:
            return None
        return (cam[0] - old[2][0]) / dt, (cam[1] - old[2][1]) / dt, (cam[2] - old[2][2]) / dt

    def _gap(self, p: _Point, prev: _Point) -> tuple[float, float, float, float] | None:
        """Where VO did not see the step into keyframe `p` (it lost the ground for a moment): the motion
        from `prev` across the gap (north, east, distance, and the error unseen, in metres) as the
        camera's track to its last frame before the gap, then what moved over the gap: the autopilot's
        own position where its EKF is on the camera (`inertial`: across the gap it dead-reckons on its
        IMU, braking and turning included), up to `INERTIAL_BRIDGE_S`; else the newest velocity the
        camera measured (that frame's, or before it where its chain is one frame: gaps in a row). None
        where there is no such frame, or neither covers the gap (the velocity older than `BRIDGE_S`)."""
        last = self._frames[-1] if self._frames else None
        if last is None or last[3] != prev.chain or last[0] < prev.time_s or p.time_s < last[0]:
            return None
        gap = p.time_s - last[0]
        n0, e0 = last[2][0] - prev.cam[0], last[2][1] - prev.cam[1]
        to_last = math.hypot(n0, e0)
        a, b = self._inertial_at(last[0]), self._inertial_at(p.time_s)
        if a is not None and b is not None and gap <= INERTIAL_BRIDGE_S:
            dn, de = b[0] - a[0], b[1] - a[1]
            unseen = INERTIAL_SIGMA_MPS * gap + 0.5 * INERTIAL_ACCEL_MPS2 * gap**2
            return n0 + dn, e0 + de, to_last + math.hypot(dn, de), unseen
        if self._measured is None:
            return None
        v_time, v = self._measured
        age = p.time_s - v_time
        if age > BRIDGE_S:
            return None
        n, e = n0 + v[0] * gap, e0 + v[1] * gap
        return (
            n,
            e,
            to_last + math.hypot(v[0], v[1]) * gap,
            VELOCITY_SIGMA_MIN * gap + 0.5 * BRIDGE_ACCEL_MPS2 * age**2,
        )

    def _inertial_at(self, t: float) -> tuple[float, float] | None:
        """The autopilot's position at `t`, interpolated between the reports either side (None unless
        there are both, less than a second apart from it)."""
        after = next((i for i, x in enumerate(self._inertial) if x[0] >= t), None)
        if after is None or after == 0:
            return None
        (t0, n0, e0), (t1, n1, e1) = self._inertial[after - 1], self._inertial[after]
        if t1 - t0 > 1.0 or t1 <= t0:
            return None
        f = (t - t0) / (t1 - t0)
        return n0 + (n1 - n0) * f, e0 + (e1 - e0) * f

    def _bridge(self, p: _Point, prev: _Point) -> bool:
        """A carried keyframe placed across a VO gap (`_gap`), the error growing with it."""
        if p.gap is None or prev.ned is None:
            return False
        dn, de, flown, unseen = p.gap
        p.ned = (prev.ned[0] + dn, prev.ned[1] + de, prev.ned[2] - _climb(prev.agl_m, p.agl_m))
        p.var = (math.sqrt(prev.var) + DRIFT_PER_M * flown + unseen) ** 2
        p.flown_m = prev.flown_m + flown
        self._quality = STEP_SIGMA_REL
        return True

    def _gps_ned(self, kf: Keyframe) -> Ned | None:
        if self._plane is None or kf.gps is None or kf.gps.fix_type < 3:
            return None
        e, n, u = (float(x) for x in self._plane.to_enu(kf.gps.lat_deg, kf.gps.lon_deg, kf.gps.alt_m))
        return n, e, -u

    def _follow(self, p: _Point, prev: _Point | None) -> None:
        """The keyframe on the camera's own track: the previous one's moved by the VO step, or a new
        chain where VO did not see the step."""
        moved = None if prev is None else self._metric(p.step, prev)
        if prev is None or moved is None:
            p.cam, p.chain = (0.0, 0.0, 0.0), (0 if prev is None else prev.chain + 1)
            return
        p.cam = (prev.cam[0] + moved[0], prev.cam[1] + moved[1], prev.cam[2] - _climb(prev.agl_m, p.agl_m))
        p.chain = prev.chain

    def _place(self, p: _Point, prev: _Point | None) -> None:
        """A keyframe's position: its fix while GPS is trusted, else the previous keyframe's carried by the
        VO step between them (in the previous keyframe's frame, height and yaw)."""
        if not self._carried and p.gps_ned is not None:
            p.ned, p.var, p.flown_m, p.heading = p.gps_ned, GPS_SIGMA_M**2, 0.0, p.yaw_deg
            self._quality = STEP_SIGMA_REL if p.step is None else step_sigma_rel(p.step.quality)
            return
        p.heading = p.yaw_deg if prev is None else _heading(p, prev)
        moved = None if prev is None else self._metric(p.step, prev)
        if prev is not None and moved is None and self._bridge(p, prev):
            return
        if prev is None or prev.ned is None or moved is None:
            p.ned, p.var = (None, math.inf) if prev is None or prev.ned is None else (prev.ned, DEGRADED_VAR)
            self._quality = math.inf
            return
        dn, de, rel = moved
        step_m = math.hypot(dn, de)
        flown = prev.flown_m + step_m
        down = prev.ned[2] - _climb(prev.agl_m, p.agl_m)
        p.ned = (prev.ned[0] + dn, prev.ned[1] + de, down)
        sigma_step = max(STEP_SIGMA_MIN_M, rel * step_m)
        carried_var = (math.sqrt(max(prev.var - sigma_step**2, 0.0)) + DRIFT_PER_M * step_m) ** 2
        p.var, p.flown_m, self._quality = carried_var + sigma_step**2, flown, rel

    def _metric(self, step: VoStep | None, prev: _Point) -> Ned | None:
        """A keyframe step in metres north and east, and its relative error; None where VO did not see
        it (degraded, absent) or the previous keyframe had no height or yaw."""
        if step is None or step.quality.degraded or not cmath.isfinite(step.translation):
            return None
        if prev.agl_m is None or prev.heading is None or not prev.agl_m > 0:
            return None
        n, e = north_east(step.translation, prev.agl_m, prev.heading, self._scale)
        return n, e, step_sigma_rel(step.quality)

    def _frame_position(self) -> tuple[Ned, Ned, int] | None:
        """The newest frame's position (and on the camera's track): the newest placed keyframe's,
        carried through the camera keyframes the pipeline has not delivered yet (each turned and scaled
        from the last known yaw and height), then by the frame's motion since its keyframe."""
        if not self._points:
            return None
        base = self._points[-1]
        if base.ned is None or base.agl_m is None or base.heading is None or not base.agl_m > 0:
            return None
        n, e, d = 0.0, 0.0, 0.0
        agl, yaw = base.agl_m, base.heading
        steps = [s for _, s in self._pending]
        if self._since is not None:
            steps.append(self._since[1])
        for s in steps:
            if s is None or s.quality.degraded:
                return None  # the camera lost the ground since the keyframe: no track to follow
            dn, de = north_east(s.translation, agl, yaw, self._scale)
            n, e = n + dn, e + de
            new_agl = agl * s.scale
            d -= new_agl - agl
            agl, yaw = new_agl, yaw - math.degrees(s.rotation_rad)  # VO turns counter-clockwise
        at, cam = base.ned, base.cam
        return (at[0] + n, at[1] + e, at[2] + d), (cam[0] + n, cam[1] + e, cam[2] + d), base.chain


def _heading(p: _Point, prev: _Point) -> float | None:
    """A carried keyframe's heading: the previous one's turned by the rotation VO saw between them. The
    autopilot's yaw after the onset is its EKF's, fed the spoofed GPS until the switch (and corrected
    by the pipeline for steps the camera did not see turn): in ArduCopter SITL it was 5 to 23 degrees
    from the truth on the way home. Across a step VO did not see, the compass again, less the offset
    the camera's heading had from it."""
    if prev.heading is None:
        return p.yaw_deg
    if p.step is not None and not p.step.quality.degraded and math.isfinite(p.step.rotation_rad):
        return (prev.heading - math.degrees(p.step.rotation_rad)) % 360.0  # VO turns counter-clockwise
    if p.yaw_deg is None:
        return None
    offset = 0.0 if prev.yaw_deg is None else prev.heading - prev.yaw_deg
    return (p.yaw_deg + offset) % 360.0


def _climb(h0: float | None, h1: float | None) -> float:
    """How much higher above ground (metres) the second keyframe is; 0 where either is unknown."""
    if h0 is None or h1 is None or not (math.isfinite(h0) and math.isfinite(h1)):
        return 0.0
    return h1 - h0
