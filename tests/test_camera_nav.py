"""failsafe.action camera_nav: the camera as the vehicle's navigation source.

The messages' encoding (frames, units, covariance), the estimate carried forward from the last trusted
fix against a simulated flight's truth, the parameter checks, the failsafe's steps with a fake autopilot
(milliseconds), and the daemon against the simulated autopilot over loopback (realtime)."""

from __future__ import annotations

import asyncio
import bisect
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import all as mavlink
from vospoof_companion.camera.files import VideoFileSource
from vospoof_companion.config.build import failsafe_config, settings
from vospoof_companion.config.loader import ConfigError, load_config
from vospoof_companion.config.sections import FailsafeConfigError
from vospoof_companion.daemon import camera_nav
from vospoof_companion.daemon.camera_nav import CameraNavLink, trusted_until
from vospoof_companion.daemon.failsafe import Vehicle
from vospoof_companion.detection.detector import Detector
from vospoof_companion.detection.types import GpsFix, Keyframe, StepQuality, VoStep
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.mavlink.commands import AckWaiter
from vospoof_companion.nav.autopilot_params import nav_param_names, nav_readiness
from vospoof_companion.nav.estimator import (
    BRIDGE_ACCEL_MPS2,
    BRIDGE_S,
    DEGRADED_VAR,
    CameraNav,
    NavEstimate,
    Origin,
    north_east,
)
from vospoof_companion.nav.follow import FOLLOW_S, CameraFix, EkfReport, Follow, judge
from vospoof_companion.nav.messages import (
    MonotonicStamps,
    odometry,
    pose_covariance,
    quaternion,
    vision_position,
    vision_speed,
)
from vospoof_companion.pipeline.events import ReferencesLearned, SpoofingDeclared
from vospoof_companion.pipeline.pipeline import Pipeline
from vospoof_companion.pipeline.timing import OffsetKnown
from vospoof_companion.replay.log_data import load_log
from vospoof_companion.replay.replay import merged_inputs
from vospoof_companion.replay.truth import read_truth_csv
from vospoof_companion.sim.render import body_to_ned
from vospoof_companion.vo.odometry import KeyframeStep, TrackResult

from daemon_harness import run_daemon, said
from test_supervision import ARDUCOPTER, action, texts

AP, PX4 = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4
READY = {"EK3_SRC2_POSXY": 6.0, "EK3_SRC2_VELXY": 6.0, "EK3_SRC2_YAW": 1.0, "VISO_TYPE": 1.0}
LOITER = 5  # ArduCopter's custom_mode

# -- the messages ----------------------------------------------------------------------------------


def estimate(**kw) -> NavEstimate:
    base = dict(
        time_s=0.0, north_m=12.5, east_m=-3.25, down_m=-40.0, vn_mps=9.5, ve_mps=-0.5, vd_mps=0.1,
        position_var_m2=2.25, velocity_var=0.04, carried=False, flown_m=0.0, resets=0,
    )  # fmt: skip
    return NavEstimate(**{**base, **kw})


def decoded(msg, mav):
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(mav)))


def test_vision_position_is_ned_metres_with_the_pose_covariance():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    e = estimate(resets=257)
    m = decoded(vision_position(mav, e, 123_456_789, (0.01, -0.02, math.radians(90.0))), mav)
    assert m.get_type() == "VISION_POSITION_ESTIMATE" and m.usec == 123_456_789
    assert (m.x, m.y, m.z) == pytest.approx((12.5, -3.25, -40.0))  # north, east, down
    assert m.yaw == pytest.approx(math.pi / 2) and m.roll == pytest.approx(0.01)
    cov = list(m.covariance)
    assert len(cov) == 21 and cov[15] == cov[18] == cov[20] > 0  # x, y, z at 0, 6, 11; roll, pitch, yaw
    assert sum(cov) == pytest.approx(cov[0] + cov[6] + cov[11] + cov[15] + cov[18] + cov[20])
    # ArduPilot's reading (GCS_Common.cpp): one position error, cbrt(c0^2 + c6^2 + c11^2), taken as the
    # standard deviation: the estimate's, 1.5 m (true variances, 2.25 m^2 each, would read as 4.5 m)
    assert (cov[0] ** 2 + cov[6] ** 2 + cov[11] ** 2) ** (1 / 3) == pytest.approx(1.5, rel=1e-6)
    assert (cov[15] ** 2 + cov[18] ** 2 + cov[20] ** 2) ** (1 / 3) == pytest.approx(math.radians(2), rel=0.01)
    assert m.reset_counter == 1  # 257 mod 256
    assert pose_covariance(e)[1] == 0.0  # no correlation claimed


def test_vision_speed_is_ned_metres_per_second():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    m = decoded(vision_speed(mav, estimate(), 5), mav)
    assert m.get_type() == "VISION_SPEED_ESTIMATE"
    assert (m.x, m.y, m.z) == pytest.approx((9.5, -0.5, 0.1))
    cov = list(m.covariance)
    assert len(cov) == 9 and cov[0] == cov[4] == pytest.approx(0.04) and cov[8] > cov[0]


def test_px4_odometry_is_pose_and_velocity_in_local_ned_with_true_variances():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    e = estimate(resets=3)
    m = decoded(odometry(mav, e, 42, (0.0, 0.0, math.radians(90.0))), mav)
    assert m.get_type() == "ODOMETRY" and m.time_usec == 42
    assert m.frame_id == m.child_frame_id == mavlink.MAV_FRAME_LOCAL_NED
    assert m.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_VIO and m.reset_counter == 3
    assert (m.x, m.y, m.z) == pytest.approx((12.5, -3.25, -40.0))
    assert (m.vx, m.vy, m.vz) == pytest.approx((9.5, -0.5, 0.1))  # NED, not the body frame
    assert list(m.q) == pytest.approx([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    pose, twist = list(m.pose_covariance), list(m.velocity_covariance)
    assert pose[0] == pose[6] == pytest.approx(2.25) and pose[11] > pose[0]  # variances, as EKF2 reads them
    assert twist[0] == twist[6] == pytest.approx(0.04)
    assert all(math.isnan(v) for v in (m.rollspeed, m.pitchspeed, m.yawspeed))  # the camera has none
    blind = decoded(odometry(mav, e, 43, (0.0, 0.0, 0.0), velocity=False), mav)
    assert (
        math.isnan(blind.vx) and math.isnan(blind.velocity_covariance[0]) and blind.x == pytest.approx(12.5)
    )


def test_the_quaternion_is_the_body_to_ned_rotation_of_the_attitude():
    roll, pitch, yaw = 0.1, -0.2, 2.5
    w, x, y, z = quaternion(roll, pitch, yaw)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    assert r == pytest.approx(body_to_ned(math.degrees(yaw), math.degrees(pitch), math.degrees(roll)))


def test_stamps_never_go_backwards():
    s = MonotonicStamps()
    assert [s.stamp(t) for t in (1.0, 1.0, 0.5, 2.0)] == [1_000_000, 1_000_001, 1_000_002, 2_000_000]


def test_camera_displacements_turn_north_by_the_compass():
    # the top edge (y) points at the yaw: north at 0, east at 90; x is the right-hand edge
    assert north_east(1j, 10.0, 0.0, 1.0) == pytest.approx((10.0, 0.0))
    assert north_east(1j, 10.0, 90.0, 1.0) == pytest.approx((0.0, 10.0), abs=1e-9)
    assert north_east(1 + 0j, 10.0, 0.0, 1.0) == pytest.approx((0.0, 10.0))
    assert north_east(1 + 0j, 10.0, 90.0, 2.0) == pytest.approx((-20.0, 0.0), abs=1e-9)


# -- the estimate, carried forward --------------------------------------------------------------------

T0 = 1.8e9
GOOD = StepQuality(inliers=120, inlier_ratio=0.95, residual_px=0.3)
ORIGIN = Origin(-35.36, 149.16, 600.0)


def flown_north(keyframes: int = 3) -> CameraNav:
    """An estimator with its EKF origin, fed `north_flight(keyframes)` as the daemon feeds it."""
    nav = CameraNav()
    nav.origin(ORIGIN)
    for i, kf in enumerate(north_flight(keyframes)):
        fed(nav, kf, i)
    return nav


def fed(nav: CameraNav, kf: Keyframe, frame: int) -> None:
    """A keyframe as the daemon feeds it: the frames since the last one at 10 Hz (each its motion since
    that keyframe), the camera's new keyframe, then the pipeline's keyframe (with its fix, height and
    yaw) a little later."""
    if kf.step is not None:
        for j in range(1, 20):
            since = VoStep(kf.step.translation * j / 20, quality=kf.step.quality)
            nav.track(TrackResult(frame, kf.time_s - 2.0 + j / 10, 100, 0.9, "", since_keyframe=since))
    nav.track(TrackResult(frame, kf.time_s, 100, 0.7, "", KeyframeStep(frame, kf.time_s, kf.step)))
    nav.keyframe(kf)


def north_flight(n: int, spoof_from: int | None = None):
    """Keyframes 2 s apart flying north at 10 m/s, 50 m up (VO steps of 20 m, 0.4 heights); from
    `spoof_from` on the GPS is dragged east by 5 m per keyframe."""
    plane = LocalTangentPlane(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    good = GOOD
    out = []
    for i in range(n):
        drag = 0.0 if spoof_from is None or i < spoof_from else 5.0 * (i - spoof_from + 1)
        lat, lon, _ = plane.to_geodetic(drag, 20.0 * i, 50.0)
        step = None if i == 0 else VoStep(0.4j, quality=good)
        fix = GpsFix(float(lat), float(lon), 650.0)
        out.append(Keyframe(i, T0 + 2.0 * i, step, fix, agl_m=50.0, yaw_deg=0.0))
    return out


def test_before_a_declaration_the_position_is_the_gps_one():
    nav = CameraNav()
    nav.origin(ORIGIN)
    for i, kf in enumerate(north_flight(5, spoof_from=3)):
        fed(nav, kf, i)
    e = nav.at(T0 + 8.0)  # the newest frame: keyframe 3's fix moved by the camera's step since
    assert e is not None and not e.carried
    assert (e.north_m, e.east_m, e.down_m) == pytest.approx((80.0, 5.0, -50.0), abs=0.01)
    assert (e.vn_mps, e.ve_mps) == pytest.approx((10.0, 0.0), abs=1e-6)  # the camera's: no drag in it


def test_a_declaration_carries_the_last_trusted_fix_forward_by_the_camera():
    nav = CameraNav()
    nav.origin(ORIGIN)
    kfs = north_flight(10, spoof_from=5)
    for i, kf in enumerate(kfs[:8]):
        fed(nav, kf, i)
    assert nav.declared(onset_s=T0 + 9.0)  # keyframe 4 (8 s) is the last trusted fix
    for i, kf in enumerate(kfs[8:], start=8):
        fed(nav, kf, i)
    e = nav.at(T0 + 18.0)
    assert e is not None and e.carried and e.resets == 1
    assert (e.north_m, e.east_m) == pytest.approx((180.0, 0.0), abs=0.01)  # the GPS says 30 m east
    assert e.flown_m == pytest.approx(100.0)
    assert math.sqrt(e.position_var_m2) > 1.5 + 0.01 * 100  # grows with the distance flown
    nav.cleared()
    e = nav.at(T0 + 18.0)
    assert e is not None and not e.carried and e.resets == 2
    assert e.east_m == pytest.approx(25.0, abs=0.01)  # the GPS's again


def test_a_carried_track_turns_by_what_the_camera_saw_not_by_the_autopilots_yaw():
    """After the onset the compass (the EKF's yaw, fed the spoofed GPS) swings 20 degrees while the
    camera sees no turn: the track goes on north, by the trusted heading and VO's rotation."""
    nav = CameraNav()
    nav.origin(ORIGIN)
    kfs = north_flight(10, spoof_from=5)
    kfs = [kf if i < 5 else dataclasses.replace(kf, yaw_deg=20.0) for i, kf in enumerate(kfs)]
    for i, kf in enumerate(kfs[:8]):
        fed(nav, kf, i)
    assert nav.declared(onset_s=T0 + 9.0)
    for i, kf in enumerate(kfs[8:], start=8):
        fed(nav, kf, i)
    e = nav.at(T0 + 18.0)
    assert e is not None and (e.north_m, e.east_m) == pytest.approx((180.0, 0.0), abs=0.01)
    assert (e.vn_mps, e.ve_mps) == pytest.approx((10.0, 0.0), abs=0.01)


def test_after_a_gps_jump_the_declaration_rebases_on_the_last_fix_before_it():
    """The detector's onset, through `trusted_until` as the daemon passes it: a 30 m jump east between
    keyframes 29 and 30 is carried forward from keyframe 29 (flown: the 20 m steps since), not from a
    fix after the jump (30 m off) nor from long before it."""
    plane = LocalTangentPlane(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    kfs = []
    for kf in north_flight(60):
        assert kf.gps is not None
        lat, lon, _ = plane.to_geodetic(30.0 if kf.index >= 30 else 0.0, 20.0 * kf.index, 50.0)
        kfs.append(dataclasses.replace(kf, gps=GpsFix(float(lat), float(lon), 650.0)))
    nav, det = CameraNav(), Detector()
    nav.origin(ORIGIN)
    for i, kf in enumerate(kfs):
        fed(nav, kf, i)
        change = det.update(kf).change
        if change is not None:
            assert change.kind == "spoofing_declared"
            assert change.onset_time_s is not None and T0 + 58.0 < change.onset_time_s <= T0 + 60.0
            assert nav.declared(trusted_until(change))
            e = nav.at(kf.time_s)
            assert e is not None and e.carried and e.flown_m == pytest.approx(20.0 * (i - 29))
            assert e.east_m == pytest.approx(0.0, abs=0.01)
            break
    else:
        pytest.fail("the jump was not declared")


def test_no_estimate_without_an_origin_a_height_or_a_fresh_frame():
    nav = CameraNav()
    for i, kf in enumerate(north_flight(3)):
        fed(nav, kf, i)
    assert nav.at(T0 + 4.0) is None  # no GPS_GLOBAL_ORIGIN yet
    nav = CameraNav()
    nav.origin(ORIGIN)
    for i, kf in enumerate(north_flight(3)):
        fed(nav, Keyframe(kf.index, kf.time_s, kf.step, kf.gps, agl_m=None, yaw_deg=0.0), i)
    assert nav.at(T0 + 4.0) is None  # no height to scale the camera's track
    nav = flown_north()
    assert nav.at(T0 + 4.0) is not None and nav.at(T0 + 6.0) is None  # the camera stalled


def test_no_rebase_without_a_trusted_fix_before_the_onset():
    nav = flown_north()
    assert not nav.declared(onset_s=T0 - 1.0)
    e = nav.at(T0 + 4.0)
    assert e is not None and not e.carried


def blind_then_restart(nav: CameraNav, kf: Keyframe, frame: int, blind_s: float, interval_s: float) -> None:
    """Keyframe `kf`, `interval_s` after the last, reached across a VO gap: the frames (10 Hz) good
    until `blind_s` before it, then blind (no track), then VO restarts on `kf` with the step across
    unknown."""
    assert kf.step is not None
    frames = round(interval_s * 10)
    for j in range(1, frames):
        t = kf.time_s - interval_s + j / 10
        if j < frames - round(blind_s * 10):
            since = VoStep(kf.step.translation * j / 20, quality=kf.step.quality)
            nav.track(TrackResult(frame, t, 100, 0.9, "", since_keyframe=since))
        else:
            nav.track(TrackResult(frame, t, 0, 0.0, "too_dark"))
            assert nav.at(t) is None  # a frame VO could not place: no estimate, not the last one again
    unknown = VoStep(0j, quality=StepQuality(inlier_ratio=0.0).degrade("too_dark"))
    nav.track(TrackResult(frame, kf.time_s, 100, 1.0, "", KeyframeStep(frame, kf.time_s, unknown)))
    nav.keyframe(Keyframe(kf.index, kf.time_s, unknown, kf.gps, kf.agl_m, kf.yaw_deg))


def carried_across_a_gap(blind_s: float) -> tuple[NavEstimate, NavEstimate]:
    """North at 10 m/s, declared at keyframe 5, VO blind for `blind_s` before keyframe 7 (2 s after
    keyframe 6, or later where the gap is longer): the estimates at keyframe 6 and just after 7."""
    nav = CameraNav()
    nav.origin(ORIGIN)
    kfs = north_flight(9, spoof_from=5)
    for i, kf in enumerate(kfs[:6]):
        fed(nav, kf, i)
    assert nav.declared(onset_s=T0 + 9.0)
    fed(nav, kfs[6], 6)
    before = nav.at(kfs[6].time_s)
    interval = max(2.0, blind_s + 1.0)
    late = dataclasses.replace(kfs[7], time_s=kfs[6].time_s + interval)
    blind_then_restart(nav, late, 7, blind_s, interval)
    t = late.time_s + 0.1  # the next frame, on the new chain: 1 m on
    nav.track(TrackResult(8, t, 100, 0.9, "", since_keyframe=VoStep(0.02j, quality=GOOD)))
    after = nav.at(t)
    assert before is not None and after is not None
    return before, after


def test_a_short_vo_gap_is_bridged_by_the_velocity_before_it():
    before, after = carried_across_a_gap(blind_s=1.0)
    # 141 m north: the camera's track to the last frame before the gap (9 m), then 10 m/s over 1.1 s,
    # then 1 m on the new chain; held where VO lost the ground, it would lag by 11 m
    assert (after.north_m, after.east_m) == pytest.approx((141.0, 0.0), abs=0.01)
    grown = math.sqrt(after.position_var_m2) - math.sqrt(before.position_var_m2)
    assert 0.5 * BRIDGE_ACCEL_MPS2 * 1.1**2 < grown < 3.0  # it says what it could not see
    assert after.flown_m == pytest.approx(before.flown_m + 20.0)
    assert (after.vn_mps, after.ve_mps) == pytest.approx((10.0, 0.0))  # the new chain's


def test_gaps_in_a_row_are_bridged_by_the_newest_velocity_measured():
    nav = CameraNav()
    nav.origin(ORIGIN)
    kfs = north_flight(9, spoof_from=5)
    for i, kf in enumerate(kfs[:7]):
        fed(nav, kf, i)
    assert nav.declared(onset_s=T0 + 9.0)
    blind_then_restart(nav, kfs[7], 7, 1.0, 2.0)  # 0.9 s seen, then blind: 140 m at 14 s
    # VO restarts on the next keyframe 0.5 s later, the chain since having one frame (no velocity)
    again = dataclasses.replace(kfs[8], time_s=kfs[7].time_s + 0.5)
    blind_then_restart(nav, again, 8, 0.4, 0.5)
    t = again.time_s + 0.1
    nav.track(TrackResult(9, t, 100, 0.9, "", since_keyframe=VoStep(0.02j, quality=GOOD)))
    e = nav.at(t)
    assert e is not None and e.position_var_m2 < DEGRADED_VAR
    assert e.north_m == pytest.approx(140.0 + 5.0 + 1.0, abs=0.01)  # 10 m/s over the second gap too


def test_a_long_gap_is_bridged_by_the_ekf_on_the_camera():
    """VO blind 5 s (longer than a velocity bridge) while the EKF, on the camera since the switch,
    dead-reckons: its positions say where the vehicle went, braking to a stop 10 m on."""
    nav = CameraNav()
    nav.origin(ORIGIN)
    kfs = north_flight(9, spoof_from=5)
    for i, kf in enumerate(kfs[:7]):
        fed(nav, kf, i)
    assert nav.declared(onset_s=T0 + 9.0)
    t6 = kfs[6].time_s
    for j in range(0, 70):  # 5 Hz, from 1 s before the gap: 10 m/s north, then stopped 1 s into it
        t = t6 - 1.0 + j * 0.2
        nav.inertial(t, 1000.0 + 10.0 * min(t - t6, 2.0), 500.0)  # its own origin: displacements count
    late = dataclasses.replace(kfs[7], time_s=t6 + 6.0)
    blind_then_restart(nav, late, 7, 5.0, 6.0)
    t = late.time_s + 0.1
    nav.track(TrackResult(8, t, 100, 0.9, "", since_keyframe=VoStep(0.0j, quality=GOOD)))
    e = nav.at(t)
    assert e is not None and e.position_var_m2 < DEGRADED_VAR
    # 120 m at keyframe 6, 10 m on the camera before the gap, then the EKF's 10 m more: 140, not 190
    assert (e.north_m, e.east_m) == pytest.approx((140.0, 0.0), abs=0.01)


def test_a_gap_longer_than_a_bridge_loses_the_position():
    _, after = carried_across_a_gap(blind_s=BRIDGE_S + 0.5)
    assert after.position_var_m2 >= DEGRADED_VAR


class FallbackSpy:
    """The failsafe as the camera_nav link sees it: what it was told VO lost."""

    def __init__(self) -> None:
        self.lost: list[str] = []
        self.land: list[bool] = []

    def vo_degraded(self, reason: str, land: bool = False) -> None:
        self.lost.append(reason)
        self.land.append(land)


def nav_link(nav: CameraNav, wall_s: float, monotonic_s: float, mode: str = "LOITER", autopilot: int = AP):
    """The camera_nav link on an estimator already fed, its clocks fixed; what it sends, collected."""
    sent: list = []
    vehicle = Vehicle(seen=True, system_id=1, autopilot=autopilot)
    spy = FallbackSpy()
    link = CameraNavLink(
        failsafe_config(
            load_config(overrides={"failsafe": {"action": "camera_nav", "camera_nav_mode": mode}})
        ),
        sent.append,
        AckWaiter(),
        spy,  # type: ignore[arg-type]
        lambda: vehicle,
        monotonic=lambda: monotonic_s,
        clock=lambda: wall_s,
    )
    link.nav, link.mav = nav, mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    link.message(mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    return link, sent, spy


def test_an_estimate_is_stamped_when_its_frame_was_taken():
    nav = flown_north()
    # the frame at T0 + 4 s is sent 0.4 s late (a pipeline behind a busy CPU): its time is 0.4 s ago
    link, sent, _ = nav_link(nav, wall_s=T0 + 4.4, monotonic_s=1000.0)
    link._send_estimate(T0 + 4.0)
    assert [m.get_type() for m in sent] == ["VISION_POSITION_ESTIMATE", "VISION_SPEED_ESTIMATE"]
    assert sent[0].usec == sent[1].usec == pytest.approx(999_600_000, abs=1)  # one frame, one time


def test_px4_gets_one_odometry_per_frame_instead_of_the_two_vision_messages():
    nav = flown_north()
    link, sent, _ = nav_link(nav, wall_s=T0 + 4.0, monotonic_s=1000.0, autopilot=PX4)
    link._send_estimate(T0 + 4.0)
    assert [m.get_type() for m in sent] == ["ODOMETRY"]
    assert (sent[0].x, sent[0].vx) == pytest.approx((40.0, 10.0), abs=0.01)  # 40 m north, 10 m/s


def lost_after_a_declaration(agl_m: float, mode: str) -> FallbackSpy:
    """North at 10 m/s `agl_m` up, declared, VO then blind for longer than a bridge: what the link told
    the failsafe (and that it sent nothing)."""
    nav = CameraNav()
    nav.origin(ORIGIN)
    kfs = [dataclasses.replace(kf, agl_m=agl_m) for kf in north_flight(9, spoof_from=5)]
    for i, kf in enumerate(kfs[:7]):
        fed(nav, kf, i)
    assert nav.declared(onset_s=T0 + 9.0)
    late = dataclasses.replace(kfs[7], time_s=kfs[6].time_s + BRIDGE_S + 1.5)
    blind_then_restart(nav, late, 7, BRIDGE_S + 0.5, BRIDGE_S + 1.5)
    t = late.time_s + 0.1
    nav.track(TrackResult(8, t, 100, 0.9, "", since_keyframe=VoStep(0.02j, quality=GOOD)))
    link, sent, spy = nav_link(nav, wall_s=t, monotonic_s=1000.0, mode=mode)
    link._send_estimate(t)
    assert sent == [] and len(spy.lost) == 1 and "no position" in spy.lost[0]
    return spy


def test_a_lost_position_is_not_sent_and_hands_the_failsafe_back():
    assert lost_after_a_declaration(50.0, "RTL").land == [False]  # failsafe.mode
    assert lost_after_a_declaration(3.0, "LOITER").land == [False]
    spy = lost_after_a_declaration(3.0, "RTL")  # landing on the camera, near the ground: LAND
    assert spy.land == [True] and "lost the ground 3 m up" in spy.lost[0]


def test_a_landing_that_loses_the_camera_near_the_ground_lands():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED] * 4, nav_mode="RTL")
    settle(a.declared)
    settle(lambda: a.vo_degraded("lost the ground 3 m up, longer than a bridge: no position", land=True))
    assert ap.commands[-1] == mavlink.MAV_CMD_DO_SET_MODE and ap.vehicle.custom_mode == 9  # LAND
    assert any("no position): mode LAND" in t for t in texts(a))


def replayed(flight: Path):
    """The simulated flight through the pipeline, the estimator fed as the daemon feeds it; each
    frame's estimate beside the truth (north, east errors in metres), and the declaration's time."""
    s = settings(load_config(flight / "replay.yaml"), "test", link=False)
    data = load_log(flight / "flight.tlog")
    pipeline = Pipeline(s.intrinsics, s.detector, s.vo, s.pipeline)
    pipeline.camera_clock(OffsetKnown(0.0, "synthetic"))
    first = data.fixes_3d[0]
    nav = CameraNav()
    nav.origin(Origin(first.lat_deg, first.lon_deg, first.alt_m))
    plane = LocalTangentPlane(first.lat_deg, first.lon_deg, first.alt_m)
    truth, _ = read_truth_csv(flight / "truth.csv")
    times = [x.time_s for x in truth]
    rows, declared = [], None
    for arrival, item in merged_inputs(data, VideoFileSource(flight / "camera.avi", None).frames()):
        out = pipeline.add(item, arrival)
        for kf in out.keyframes:
            nav.keyframe(kf)
        for ev in out.events:
            if isinstance(ev.payload, ReferencesLearned):
                nav.references(ev.payload.references)
            elif isinstance(ev.payload, SpoofingDeclared):
                c = ev.payload.change
                assert nav.declared(trusted_until(c))
                declared = ev.time_s
        for r in out.tracks:
            nav.track(r)
            e = nav.at(r.time_s)
            if e is None:
                continue
            j = min(bisect.bisect_left(times, r.time_s), len(times) - 1)
            east, north, _ = plane.to_enu(truth[j].lat_deg, truth[j].lon_deg, first.alt_m)
            rows.append((r.time_s, e.north_m - north, e.east_m - east, e))
    return rows, declared


@pytest.mark.realtime  # a rendered video flight through the pipeline
def test_the_estimate_follows_the_truth_after_the_onset(attack):
    """The attack flight (north at 10 m/s, redirected 20 deg from 18 s): the estimate stays on the
    truth before the onset, departs with the spoofed GPS until the declaration, and is back on the
    truth (within a few metres, from the last trusted fix) once carried by the camera."""
    rows, declared = replayed(attack.out_dir)
    assert declared is not None
    onset = attack.onset_unix_s
    before = [math.hypot(n, e) for t, n, e, _ in rows if t < onset]
    carried = [(math.hypot(n, e), est) for t, n, e, est in rows if est.carried]
    assert len(before) > 100 and max(before) < 2.5
    assert carried and all(est.time_s > declared for _, est in carried)
    assert max(err for err, _ in carried) < 3.0  # the spoofed GPS is >10 m off by then
    spoofed = [math.hypot(n, e) for t, n, e, est in rows if onset + 4 < t < declared and not est.carried]
    assert spoofed and max(spoofed) > 10.0
    flown = [est.flown_m for _, est in carried]
    assert flown == sorted(flown) and flown[-1] > 100.0
    rate = len(rows) / (rows[-1][0] - rows[0][0])
    assert rate >= 4.0  # an estimate at the camera's frame rate
    speed = [math.hypot(est.vn_mps, est.ve_mps) for t, _, _, est in rows if 5 < t - rows[0][0] < 30]
    assert speed and max(abs(v - 10.0) for v in speed) < 0.5


# -- the parameter checks ------------------------------------------------------------------------------


def test_the_parameters_read_for_the_configured_set():
    assert nav_param_names(AP, 2) == ("EK3_SRC2_POSXY", "EK3_SRC2_VELXY", "EK3_SRC2_YAW", "VISO_TYPE")
    assert nav_param_names(PX4, 2) == ("EKF2_EV_CTRL",)


@pytest.mark.parametrize(
    ("changes", "why"),
    [
        ({"EK3_SRC2_POSXY": 3.0}, "EK3_SRC2_POSXY 3 is GPS"),
        ({"EK3_SRC2_VELXY": 3.0}, "EK3_SRC2_VELXY 3 is GPS"),
        ({"EK3_SRC2_POSXY": 0.0}, "EK3_SRC2_POSXY 0 is not ExternalNav"),
        ({"EK3_SRC2_VELXY": 5.0}, "EK3_SRC2_VELXY 5 is not ExternalNav"),
        ({"EK3_SRC2_YAW": 2.0}, "EK3_SRC2_YAW 2 is GPS"),
        ({"EK3_SRC2_YAW": 8.0}, "EK3_SRC2_YAW 8 is GSF"),
        ({"VISO_TYPE": 0.0}, "VISO_TYPE 0 ignores external navigation"),
    ],
)
def test_a_set_that_cannot_work_is_refused(changes, why):
    r = nav_readiness(AP, 2, {**READY, **changes})
    assert not r.ok and why in r.text


def test_a_set_on_the_camera_is_ready_and_an_unanswered_one_is_not():
    assert nav_readiness(AP, 2, READY).ok
    assert nav_readiness(AP, 2, {**READY, "EK3_SRC2_YAW": 6.0}).ok  # yaw from ExternalNav too
    r = nav_readiness(AP, 2, {k: v for k, v in READY.items() if k != "VISO_TYPE"})
    assert not r.ok and "VISO_TYPE not answered" in r.text
    assert not nav_readiness(AP, 3, READY).ok  # the set configured, not another


def test_px4_must_fuse_external_vision_position_and_velocity():
    assert nav_readiness(PX4, 2, {"EKF2_EV_CTRL": 15.0}).ok
    r = nav_readiness(PX4, 2, {"EKF2_EV_CTRL": 1.0})
    assert not r.ok and "EKF2_EV_CTRL 1" in r.text


def test_camera_nav_config_is_checked():
    cfg = load_config(overrides={"failsafe": {"action": "camera_nav", "camera_nav_mode": "rtl"}})
    assert failsafe_config(cfg).camera_nav_mode == "RTL"
    for bad in ({"camera_nav_mode": "RTLL"}, {"source_set": 4}):
        with pytest.raises(ConfigError, match=r"camera_nav_mode|source_set"):
            failsafe_config(load_config(overrides={"failsafe": {"action": "camera_nav", **bad}}))
    assert issubclass(FailsafeConfigError, ValueError)


# -- the failsafe's steps -------------------------------------------------------------------------------


def nav_action(results, nav_mode="LOITER", declared=lambda: True):
    a, ap, _ = action(results, declared=declared, action="camera_nav", camera_nav_mode=nav_mode)
    return a, ap


def settle(step) -> None:
    async def main() -> None:
        step()
        while tasks := asyncio.all_tasks() - {asyncio.current_task()}:
            await asyncio.gather(*tasks)

    asyncio.run(main())


def test_the_source_set_then_the_mode_each_said():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_ACCEPTED])
    settle(a.declared)
    assert ap.commands == [mavlink.MAV_CMD_SET_EKF_SOURCE_SET, mavlink.MAV_CMD_DO_SET_MODE]
    assert ap.vehicle.custom_mode == LOITER
    assert texts(a) == [
        "VOSPOOF failsafe: spoofing declared: EKF source set 2 (camera), then mode LOITER",
        "VOSPOOF failsafe EKF source set 2 (camera) acknowledged",
        "VOSPOOF failsafe: mode LOITER on the camera",
        "VOSPOOF failsafe mode confirmed by heartbeat",
    ]


def test_no_mode_when_the_source_set_is_refused():
    a, ap = nav_action([mavlink.MAV_RESULT_DENIED])
    settle(a.declared)
    assert ap.commands == [mavlink.MAV_CMD_SET_EKF_SOURCE_SET]
    assert "VOSPOOF failsafe command DENIED" in texts(a)


def test_refused_parameters_are_said_once_and_a_declaration_commands_the_plain_mode():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED])
    ready = nav_readiness(AP, 2, {**READY, "EK3_SRC2_POSXY": 3.0})
    a.nav_params(ready.ok, ready.text)
    assert texts(a) == ["VOSPOOF camera_nav refused: EK3_SRC2_POSXY 3 is GPS"]
    settle(a.declared)
    assert ap.commands == [mavlink.MAV_CMD_DO_SET_MODE]
    assert ap.vehicle.custom_mode == 2  # ALT_HOLD, failsafe.mode
    assert "camera_nav refused (EK3_SRC2_POSXY 3 is GPS); mode ALT_HOLD" in texts(a)[1]


def test_vo_degrading_falls_back_to_the_plain_mode_once():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED] * 4)
    settle(a.declared)
    settle(lambda: a.vo_degraded("textureless"))
    settle(lambda: a.vo_degraded("dark"))  # once per declaration
    assert ap.commands[2:] == [mavlink.MAV_CMD_DO_SET_MODE]
    assert ap.vehicle.custom_mode == 2
    assert any("camera navigation lost (VO textureless): mode ALT_HOLD" in t for t in texts(a))


def test_vo_degrading_after_a_refusal_commands_nothing_more():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED] * 2)
    a.nav_params(False, "VISO_TYPE 0 ignores external navigation (set 1 and reboot)")
    settle(a.declared)
    settle(lambda: a.vo_degraded("dark"))
    assert ap.commands == [mavlink.MAV_CMD_DO_SET_MODE]  # the plain mode, once


def test_vo_degrading_without_a_declaration_commands_nothing():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED], declared=lambda: False)
    settle(lambda: a.vo_degraded("dark"))
    assert ap.commands == []


def test_camera_nav_on_px4_is_the_plain_mode():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED])
    ap.vehicle = type(ARDUCOPTER)(**{**ARDUCOPTER.__dict__, "autopilot": PX4})
    a.connected()
    assert "camera_nav is ArduPilot's (PX4)" in texts(a)[0] and "mode ALTCTL" in texts(a)[0]


# -- does the EKF follow? ----------------------------------------------------------------------------------

ON_CAMERA = mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_ABS


def test_the_ekf_follows_when_it_reports_a_position_on_the_camera():
    cam = CameraFix(100.0, 20.0, 10.0, 0.0, 1.5, time_s=50.0)
    # reported 0.3 s after the camera's frame: the camera's position moved on by its velocity (3 m)
    assert judge(EkfReport(ON_CAMERA, 50.3, 103.5, 20.5, 50.3), cam).ok
    far = judge(EkfReport(ON_CAMERA, 50.3, 103.0, 26.0, 50.3), cam)  # 6 m off: still on the GPS
    assert not far.ok and "6.0 m from the camera's position (over 4.5 m)" in far.text
    blind = judge(EkfReport(mavlink.EKF_ATTITUDE, 50.3, 103.0, 20.0, 50.3), cam)
    assert not blind.ok and "no horizontal position" in blind.text
    lost = judge(EkfReport(ON_CAMERA | mavlink.EKF_UNINITIALIZED, 50.3, 103.0, 20.0, 50.3), cam)
    assert not lost.ok
    assert not judge(None, cam).ok and not judge(EkfReport(ON_CAMERA, 50.3, 103.0, 20.0, 50.3), None).ok


def ekf_reports(link: CameraNavLink, north: float, east: float, flags: int = ON_CAMERA) -> None:
    link.message(mavlink.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.0))
    link.message(mavlink.MAVLink_local_position_ned_message(0, north, east, -50.0, 0.0, 0.0, 0.0))


def test_the_link_takes_only_the_ekf_reports_since_the_switch():
    nav = flown_north()
    link, _, _ = nav_link(nav, wall_s=T0 + 4.0, monotonic_s=1000.0)
    link._send_estimate(T0 + 4.0)  # the camera at 40 m north, 10 m/s
    ekf_reports(link, 40.0, 0.0)  # before the switch: not evidence of it
    polls: list[float] = []

    async def sleep(s: float) -> None:
        polls.append(s)
        if len(polls) == 3:
            ekf_reports(link, 40.5, 0.5)

    assert not nav._inertial  # not the EKF's position yet: it is on the GPS
    follow = asyncio.run(link.ekf_follows(sleep))
    assert follow.ok and len(polls) == 3
    ekf_reports(link, 41.0, 0.5)
    assert nav._inertial[-1][1:] == (41.0, 0.5)  # on the camera: its positions bridge VO's gaps
    polls.clear()
    ekf_reports(link, 40.0, 0.0)

    async def gps(s: float) -> None:
        polls.append(s)
        ekf_reports(link, 40.0, 12.0)  # the EKF stays on the spoofed GPS, 12 m east

    follow = asyncio.run(link.ekf_follows(gps))
    assert not follow.ok and "12.0 m from the camera's position" in follow.text
    assert sum(polls) == pytest.approx(FOLLOW_S)  # a bounded wait


def follow_stub(ok: bool, text: str):
    async def follows(sleep) -> Follow:
        await sleep(0.1)
        return Follow(ok, text)

    return follows


def test_the_mode_is_commanded_once_the_ekf_follows():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED] * 2)
    a.ekf_follows = follow_stub(True, "EKF on the camera's position (0.8 m)")
    settle(a.declared)
    assert ap.commands == [mavlink.MAV_CMD_SET_EKF_SOURCE_SET, mavlink.MAV_CMD_DO_SET_MODE]
    assert ap.vehicle.custom_mode == LOITER
    assert texts(a)[2] == "VOSPOOF camera_nav: EKF on the camera's position (0.8 m)"


def test_an_ekf_that_does_not_follow_gets_the_plain_mode_saying_why():
    a, ap = nav_action([mavlink.MAV_RESULT_ACCEPTED] * 2)
    a.ekf_follows = follow_stub(False, "EKF 12.0 m from the camera's position (over 4.5 m)")
    settle(a.declared)
    assert ap.commands == [mavlink.MAV_CMD_SET_EKF_SOURCE_SET, mavlink.MAV_CMD_DO_SET_MODE]
    assert ap.vehicle.custom_mode == 2  # ALT_HOLD, failsafe.mode: not LOITER on a position it lacks
    said_ = texts(a)
    assert "VOSPOOF camera_nav FAILED: EKF 12.0 m from the camera's position (over 4.5 m)" in said_
    assert any("the EKF did not follow the camera: mode ALT_HOLD" in t for t in said_)
    settle(lambda: a.vo_degraded("dark"))  # fallen back already: nothing more
    assert len(ap.commands) == 2


# -- the daemon over loopback -----------------------------------------------------------------------------

NAV_CFG = {"failsafe.action": "camera_nav", "failsafe.camera_nav_mode": "LOITER"}


@pytest.mark.realtime
def test_the_daemon_flies_the_failsafe_on_the_camera(attack, tmp_path):
    run = run_daemon(
        attack,
        tmp_path,
        cfg=NAV_CFG,
        peer_kw={"params": READY, "armed": True},
        until=said("confirmed by heartbeat"),
    )
    peer = run.peers[0]
    assert set(peer.seen.param_reads) >= set(READY)
    assert peer.seen.source_sets == [2]
    modes = [c for c in run.seen_commands if c.command == mavlink.MAV_CMD_DO_SET_MODE]
    assert len(modes) == 1 and modes[0].param2 == LOITER and peer.custom_mode == LOITER
    said_ = [t for _, t in run.seen_statustexts]
    assert any(t.startswith("VOSPOOF camera_nav ready") for t in said_)
    order = [i for i, t in enumerate(said_) if "source set 2" in t or "LOITER" in t or "confirmed" in t]
    assert len(order) >= 4 and order == sorted(order)
    vision = peer.seen.vision
    positions = [m for m in vision if m.get_type() == "VISION_POSITION_ESTIMATE"]
    speeds = [m for m in vision if m.get_type() == "VISION_SPEED_ESTIMATE"]
    # the first frame has no velocity yet: no VISION_SPEED_ESTIMATE for it (ArduPilot reads none's
    # covariance, so an unknown velocity sent as 0 would be taken as a confident stop)
    assert len(positions) - 1 == len(speeds) > 50
    stamps = [m.usec for m in positions]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    # the flight's time runs 4x faster than the wall's: >= 4 Hz of flight is >= 16 Hz of wall
    span_s = (stamps[-1] - stamps[0]) / 1e6
    assert len(positions) / span_s >= 16.0
    assert max(abs(m.x) for m in positions) > 100.0  # metres north of the origin, flying north
    assert positions[-1].reset_counter == 1  # rebased at the declaration
    assert any(t.startswith("VOSPOOF camera_nav: EKF on the camera's position") for t in said_)


@pytest.mark.realtime
def test_the_daemon_falls_back_when_the_ekf_does_not_follow(attack, tmp_path, monkeypatch):
    monkeypatch.setattr(camera_nav, "FOLLOW_S", 1.5)  # the flight, 4x real time, ends before 5 s
    run = run_daemon(
        attack,
        tmp_path,
        cfg=NAV_CFG,
        peer_kw={"params": READY, "armed": True, "ekf_follows": False},
        until=said("confirmed by heartbeat"),
    )
    peer = run.peers[0]
    assert peer.seen.source_sets == [2]
    modes = [c for c in run.seen_commands if c.command == mavlink.MAV_CMD_DO_SET_MODE]
    assert [m.param2 for m in modes] == [2] and peer.custom_mode == 2  # ALT_HOLD, never LOITER
    said_ = [t for _, t in run.seen_statustexts]
    # (a ground station joins the chunks; the first is enough here)
    assert any(t.startswith("VOSPOOF camera_nav FAILED: EKF") for t in said_)
    assert any(t.startswith("VOSPOOF failsafe: the EKF did not follow the came") for t in said_)


@pytest.mark.realtime
def test_the_daemon_refuses_camera_nav_on_a_gps_set_and_commands_the_plain_mode(attack, tmp_path):
    run = run_daemon(attack, tmp_path, cfg=NAV_CFG, until=said("confirmed by heartbeat"))
    said_ = [t for _, t in run.seen_statustexts]
    refusals = [t for t in said_ if "camera_nav refused" in t]
    assert refusals and refusals[0].startswith("VOSPOOF camera_nav refused: EK3_SRC2_POSXY 0")
    assert len([t for t in said_ if t.startswith("VOSPOOF camera_nav refused")]) == 1  # said once
    assert run.peers[0].seen.source_sets == []
    assert run.peers[0].custom_mode == 2  # ALT_HOLD


@pytest.mark.realtime
def test_on_px4_the_daemon_sends_the_camera_as_odometry(px4_attack, tmp_path):
    """PX4's EKF2 reads external vision from ODOMETRY: the simulated PX4 gets one a frame (none of
    ArduPilot's two), north-referenced, from its own EKF origin."""
    run = run_daemon(
        px4_attack,
        tmp_path,
        cfg=NAV_CFG,
        peer_kw={"params": {"EKF2_EV_CTRL": 15.0}},
        until=lambda stats: stats.windows >= 3,
    )
    vision = run.peers[0].seen.vision
    assert vision and {m.get_type() for m in vision} == {"ODOMETRY"}
    assert all(m.frame_id == m.child_frame_id == mavlink.MAV_FRAME_LOCAL_NED for m in vision)
    stamps = [m.time_usec for m in vision]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    # flying north: metres north of the origin, on the line until the spoofer bends GPS at 180 m
    assert max(m.x for m in vision) > 150.0
    assert max(abs(m.y) for m in vision if m.x < 150.0) < 2.0
