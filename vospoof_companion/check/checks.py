"""The preflight's judgements: each function looks at what the session recorded (or what the pipeline made
of it) and adds its lines to the report, naming what to change when something is wrong.

The camera-against-telemetry checks run the recorded frames and telemetry through the daemon's own
pipeline (as replay does): the keyframes give the image's rotation and course, which must agree with the
compass (ATTITUDE yaw) and the GPS. A camera turned 90 or 180 deg on its mount shows as a course offset,
a mirrored image as a rotation of the wrong sense, and a wrong `camera.stabilized` as a pipeline that
fits the GPS clearly better with the other setting.
"""

from __future__ import annotations

import itertools
import math
import shutil
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink import mavutil

from vospoof_companion.check.report import Report, Status
from vospoof_companion.check.session import CameraRecord, LinkRecord
from vospoof_companion.config.build import Settings
from vospoof_companion.daemon.streams import OPTIONAL
from vospoof_companion.detection.types import Keyframe
from vospoof_companion.geometry.angles import wrap_deg
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.nav.autopilot_params import nav_readiness
from vospoof_companion.pipeline.rotation import MIN_TURN_DEG, MIRRORED_REASON, Sense, rotation_sense
from vospoof_companion.vo.odometry import TrackResult

SLOW_FPS = 0.8  # a camera below this fraction of camera.fps: warn
STREAM_WARN, STREAM_FAIL = 0.75, 0.3  # measured / requested rate
MIN_SATELLITES = 6
YAW_TURN_DEG = MIN_TURN_DEG  # 20: the drone turned at least this much during the check (by hand, or flying)
MIN_STEP_M = 5.0  # GPS displacement for a keyframe step's course to count
COURSE_OFF_DEG = 30.0
STABILIZED_BETTER = 0.6  # the other `stabilized` setting fits the GPS with this fraction of the residual
CLOCK_WARN_S = 1.0


def camera_lines(r: Report, s: Settings, cam: CameraRecord, nominal_lens: bool) -> None:
    want = (s.intrinsics.width, s.intrinsics.height)
    if cam.frames == 0:
        r.add(
            "camera.open",
            "fail",
            f"{cam.name}: no frame ({cam.error or 'nothing delivered'}): check "
            "camera.source, the cable and that no other program holds the camera",
        )
        return
    r.add("camera.open", "ok", f"{cam.name}: {cam.frames} frames")
    if cam.size != want:
        assert cam.size is not None
        r.add(
            "camera.size",
            "fail",
            f"delivers {cam.size[0]}x{cam.size[1]}, the config says {want[0]}x{want[1]}: "
            f"set camera.width: {cam.size[0]} and camera.height: {cam.size[1]} (with intrinsics for that "
            "size), or a camera mode of the configured size",
        )
    else:
        r.add("camera.size", "ok", f"{want[0]}x{want[1]} as configured")
    fmt = {1: "grey", 3: "BGR"}.get(cam.channels, f"{cam.channels} channels")
    r.add("camera.format", "ok" if cam.channels in (1, 3) else "fail", f"{fmt} 8-bit frames")
    if cam.fps < SLOW_FPS * s.camera.fps:
        r.add(
            "camera.fps",
            "warn",
            f"{cam.fps:.1f} fps delivered, camera.fps is {s.camera.fps:g}: lower "
            "camera.fps or the resolution, or check the USB bus and the exposure time",
        )
    else:
        r.add("camera.fps", "ok", f"{cam.fps:.1f} fps (camera.fps {s.camera.fps:g})")
    if nominal_lens:
        r.add(
            "camera.intrinsics",
            "warn",
            "camera.fx/fy are 0: a nominal 65 deg lens is assumed; calibrate the "
            "lens (OpenCV calibrateCamera) and set camera.fx, fy, cx, cy and distortion",
        )
    else:
        r.add("camera.intrinsics", "ok", f"fx {s.intrinsics.fx:g}, fy {s.intrinsics.fy:g}")


FIXES = {
    "dark": "too dark: raise the exposure or gain, or fly in daylight",
    "saturated": "saturated: lower the exposure or gain",
    "textureless": "no texture: VO needs ground with detail (not water, snow or a blank floor)",
    "frozen": "the same image again and again: the camera has frozen (driver, cable)",
    "no_attitude": "no ATTITUDE for a strapdown camera: check the ATTITUDE stream",
}


def image_lines(r: Report, tracks: Sequence[TrackResult]) -> None:
    if not tracks:
        return
    problems = Counter(t.problem for t in tracks if t.problem)
    bad = sum(problems.values())
    if not bad:
        r.add("image.quality", "ok", f"VO can use all {len(tracks)} frames (exposure and texture)")
        return
    worst = problems.most_common(1)[0][0]
    share = bad / len(tracks)
    status: Status = "fail" if share > 0.5 else "warn" if share > 0.1 else "ok"
    r.add(
        "image.quality",
        status,
        f"VO would abstain on {bad} of {len(tracks)} frames, mostly {FIXES.get(worst, worst)}",
    )


def link_lines(r: Report, s: Settings, link: LinkRecord, seconds: float) -> None:
    if link.heartbeat is None:
        r.add(
            "link.heartbeat",
            "fail",
            f"no autopilot HEARTBEAT on {link.connect} in {seconds:g} s"
            + (f" ({link.error})" if link.error else "")
            + ": check mavlink.connect, the wiring, the baud "
            "rate and that the port is MAVLink2 (SERIALn_PROTOCOL = 2)",
        )
        return
    hb = link.heartbeat
    r.add(
        "link.heartbeat",
        "ok",
        f"autopilot system {hb.system_id} component {hb.component_id}, "
        f"MAV_TYPE {hb.mav_type}, {'armed' if hb.armed else 'disarmed'}",
    )
    for name, asked in link.requested.items():
        if name in OPTIONAL:
            continue  # asked for where the vehicle has it (a rangefinder has its own line)
        rate = link.counts.get(name, 0) / max(link.counted_s, 1e-6)
        if rate < STREAM_FAIL * asked:
            r.add(
                f"stream.{name}",
                "fail",
                f"{rate:.1f} Hz after SET_MESSAGE_INTERVAL for {asked:g} Hz: the "
                "autopilot does not send it; check that the port does not ignore stream-rate requests "
                "(MAVn_OPTIONS bit 2) and that the message exists on this autopilot",
            )
        elif rate < STREAM_WARN * asked:
            r.add(
                f"stream.{name}",
                "warn",
                f"{rate:.1f} Hz, {asked:g} Hz asked: the link is short of "
                "bandwidth (raise the baud rate) or another client sets lower rates",
            )
        else:
            r.add(f"stream.{name}", "ok", f"{rate:.1f} Hz ({asked:g} Hz asked)")
    gps_lines(r, link)
    if link.rangefinder_m is not None:
        r.add("rangefinder", "ok", f"{link.rangefinder_m:.2f} m")
    else:
        r.add("rangefinder", "ok", "none: the height above ground is GLOBAL_POSITION_INT's height above home")
    if link.clock_offsets_s:
        clock_line(r, s, link)


def clock_line(r: Report, s: Settings, link: LinkRecord) -> None:
    """The companion's clock against the autopilot's SYSTEM_TIME (its GPS's time on a vehicle). SITL's is
    its simulated GPS's clock, seconds off the host's: nothing to set right on the companion."""
    off = sorted(link.clock_offsets_s)[len(link.clock_offsets_s) // 2]
    said = f"the companion's clock is {off:+.2f} s from the autopilot's (SYSTEM_TIME)"
    if s.camera.source == "synthetic" or link.counts.get("SIMSTATE", 0):
        r.add("clock", "ok", f"{said}: not judged, SITL's SYSTEM_TIME is its simulated GPS's clock")
    elif abs(off) > CLOCK_WARN_S:
        r.add(
            "clock",
            "warn",
            f"{said}: frames and recordings are stamped by the companion's clock; run NTP (chrony)",
        )
    else:
        r.add("clock", "ok", said)


def gps_lines(r: Report, link: LinkRecord) -> None:
    g = link.gps
    if g is None:
        return  # the stream line says it is missing
    if g.fix_type < 3:
        r.add(
            "gps.fix",
            "fail",
            f"no 3D fix (fix_type {g.fix_type}, {g.satellites_visible} satellites): "
            "wait for a 3D fix with a clear view of the sky before take-off; the daemon judges 3D fixes only",
        )
    elif g.satellites_visible < MIN_SATELLITES:
        r.add(
            "gps.fix",
            "warn",
            f"3D fix with {g.satellites_visible} satellites: wait for {MIN_SATELLITES} or more",
        )
    else:
        r.add("gps.fix", "ok", f"3D fix (fix_type {g.fix_type}), {g.satellites_visible} satellites")


@dataclass(frozen=True)
class StepGeometry:
    """One keyframe step seen by the camera (rotated to north by the compass) and by the GPS."""

    yaw_change_deg: float
    rotation_deg: float  # the image's rotation, counter-clockwise positive
    vo_en: complex | None  # camera displacement east + i north, metres (None: no height or GPS)
    gps_en: complex | None


def step_geometry(keyframes: Sequence[Keyframe], yaw_at: Callable[[float], float]) -> list[StepGeometry]:
    """`yaw_at` is the compass as ATTITUDE reported it (the pipeline's keyframe yaw is corrected by what
    the camera saw turn, which would hide a camera that turns the wrong way)."""
    out = []
    for a, b in itertools.pairwise(keyframes):
        st = b.step
        if st is None or (st.quality.degraded and st.quality.reason != MIRRORED_REASON):
            continue  # (a step not judged for the mirror is still the camera's rotation)
        yaw_a, yaw_b = yaw_at(a.time_s), yaw_at(b.time_s)
        vo = gps = None
        if a.gps is not None and b.gps is not None and a.agl_m:
            e, n = LocalTangentPlane(a.gps.lat_deg, a.gps.lon_deg).to_en(b.gps.lat_deg, b.gps.lon_deg)
            gps = complex(float(e), float(n))
            bearing = math.radians(yaw_a) + math.atan2(st.translation.real, st.translation.imag)
            length = abs(st.translation) * a.agl_m
            vo = complex(length * math.sin(bearing), length * math.cos(bearing))
        out.append(StepGeometry(wrap_deg(yaw_b - yaw_a), math.degrees(st.rotation_rad), vo, gps))
    return out


def rotation_lines(r: Report, steps: Sequence[StepGeometry], yaw_span_deg: float) -> None:
    if yaw_span_deg < YAW_TURN_DEG:
        r.add(
            "attitude.yaw",
            "warn",
            f"ATTITUDE yaw moved {yaw_span_deg:.0f} deg: turn the drone by hand by "
            "45 deg or more during the check, so that the compass and the camera are checked together",
        )
        return
    r.add("attitude.yaw", "ok", f"ATTITUDE yaw moved {yaw_span_deg:.0f} deg")
    turned = sum(st.yaw_change_deg for st in steps)
    seen = sum(st.rotation_deg for st in steps)
    sense = rotation_sense(seen, turned)  # the pipeline's own judgement (pipeline/rotation.py)
    if sense is None:
        r.add(
            "camera.rotation",
            "warn",
            "the camera saw too little of the turn (VO lost the ground?): repeat "
            "the check turning slowly over textured ground",
        )
        return
    if sense is Sense.MIRRORED:
        r.add(
            "camera.rotation",
            "fail",
            f"the image turns the wrong way ({seen:+.0f} deg for a {turned:+.0f} deg "
            "turn): it is mirrored; turn off the camera's flip/mirror setting",
        )
    elif sense is Sense.HELD:
        r.add(
            "camera.rotation",
            "fail",
            f"the image turned {seen:+.0f} deg while the drone turned {turned:+.0f} "
            "deg: the camera does not look straight down, or its gimbal holds the heading (follow the "
            "airframe's yaw)",
        )
    else:
        r.add("camera.rotation", "ok", f"the image turned {seen:+.0f} deg with the drone's {turned:+.0f} deg")


def course_offset_deg(steps: Sequence[StepGeometry]) -> tuple[float, int] | None:
    """The camera's course less the GPS's (circular mean over steps that moved), and how many steps."""
    pairs = [(st.vo_en, st.gps_en) for st in steps if st.vo_en and st.gps_en and abs(st.gps_en) >= MIN_STEP_M]
    if not pairs:
        return None
    mean = sum((g / abs(g)) / (v / abs(v)) for v, g in pairs)
    return math.degrees(math.atan2(mean.imag, mean.real)), len(pairs)


def course_line(r: Report, steps: Sequence[StepGeometry]) -> None:
    got = course_offset_deg(steps)
    if got is None:
        r.add("camera.heading", "ok", "not moved: the camera's course against the GPS's is checked in flight")
        return
    off, n = got
    if abs(off) > COURSE_OFF_DEG:
        r.add(
            "camera.heading",
            "fail",
            f"the camera's course is {off:+.0f} deg from the GPS's ({n} steps): the "
            f"image is turned about {round(off / 90) * 90:+d} deg on its mount; mount the camera with the "
            "top of its image toward the nose",
        )
    else:
        r.add("camera.heading", "ok", f"the camera's course is {off:+.1f} deg from the GPS's ({n} steps)")


def residual(steps: Sequence[StepGeometry]) -> float | None:
    """How far the camera's displacements are from the GPS's after the best rotation and scale (0 exact)."""
    pairs = [(st.vo_en, st.gps_en) for st in steps if st.vo_en and st.gps_en and abs(st.gps_en) >= MIN_STEP_M]
    if len(pairs) < 3:
        return None
    z = sum(g * v.conjugate() for v, g in pairs) / sum(abs(v) ** 2 for v, _ in pairs)
    return math.sqrt(sum(abs(g - z * v) ** 2 for v, g in pairs) / sum(abs(g) ** 2 for _, g in pairs))


def stabilized_line(r: Report, stabilized: bool, configured: float | None, other: float | None) -> None:
    if configured is None or other is None:
        r.add(
            "camera.stabilized", "ok", f"{str(stabilized).lower()} (checked in flight: too little movement)"
        )
        return
    if other < STABILIZED_BETTER * configured:
        if stabilized:
            fix = (
                "camera.stabilized is true, but the image moves with the airframe's roll and pitch: "
                "set camera.stabilized: false"
            )
        else:
            fix = (
                "camera.stabilized is false, but the image does not move with the airframe's roll and "
                "pitch (a gimbal holds it): set camera.stabilized: true"
            )
        r.add(
            "camera.stabilized",
            "fail",
            f"{fix} (GPS fit {configured:.2f} as configured, {other:.2f} the other way)",
        )
    else:
        r.add(
            "camera.stabilized",
            "ok",
            f"{str(stabilized).lower()} fits the GPS ({configured:.2f}, the other way {other:.2f})",
        )


def disk_line(r: Report, record_dir: str, min_free_mb: float) -> None:
    if not record_dir:
        r.add("disk", "warn", "record.enabled is false: nothing is recorded, so a flight cannot be replayed")
        return
    path = Path(record_dir)
    while not path.exists() and path != path.parent:
        path = path.parent
    free_mb = shutil.disk_usage(path).free / 1e6
    if free_mb < min_free_mb:
        r.add(
            "disk",
            "fail",
            f"{free_mb:.0f} MB free for {record_dir}, below record.min_free_mb ({min_free_mb:g}): "
            "delete old recordings or point record.dir at a larger disk",
        )
    else:
        r.add("disk", "ok", f"{free_mb:.0f} MB free for {record_dir}")


def failsafe_line(r: Report, s: Settings, link: LinkRecord) -> None:
    f = s.failsafe
    if f.action == "none":
        r.add("failsafe", "ok", "none: the daemon reports and commands nothing")
        return
    if f.action == "camera_nav":
        camera_nav_line(r, s, link)
        return
    if f.action != "mode":
        r.add("failsafe", "ok", f"{f.action} (source set {f.source_set})")
        return
    if link.heartbeat is None:
        r.add("failsafe", "warn", f"mode {f.mode}: not checked without the autopilot's HEARTBEAT")
        return
    modes = mavutil.mode_mapping_byname(link.heartbeat.mav_type) or {}
    if f.mode in modes:
        r.add("failsafe", "ok", f"mode {f.mode} ({modes[f.mode]}) exists on this vehicle")
    else:
        r.add(
            "failsafe",
            "fail",
            f"mode {f.mode} does not exist on this vehicle (MAV_TYPE "
            f"{link.heartbeat.mav_type}): set failsafe.mode to one of "
            f"{', '.join(sorted(modes)) or 'its modes'}",
        )


def camera_nav_line(r: Report, s: Settings, link: LinkRecord) -> None:
    """camera_nav's parameters as the autopilot answered them: a failsafe that cannot work is known
    before take-off (the daemon says the same at connection)."""
    f = s.failsafe
    if link.heartbeat is None:
        r.add("failsafe", "warn", "camera_nav: not checked without the autopilot's HEARTBEAT")
        return
    ready = nav_readiness(link.heartbeat.autopilot, f.source_set, link.params)
    if ready.ok:
        r.add(
            "failsafe", "ok", f"camera_nav, source set {f.source_set} then {f.camera_nav_mode}: {ready.text}"
        )
    else:
        r.add("failsafe", "fail", f"camera_nav refused: {ready.text} (sitl/README.md has the parameters)")
