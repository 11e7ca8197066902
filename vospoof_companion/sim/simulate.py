"""`vospoof-companion simulate`: write what a real flight would leave behind.

- flight.tlog: MAVLink 2 as a ground station logs it: HEARTBEAT (an armed ArduCopter in AUTO, or with
  `autopilot: px4` a PX4 multicopter in MISSION), SYSTEM_TIME, GNSS_INTEGRITY where `gps.integrity`
  sets the receiver's spoofing state, GPS_RAW_INT at `gps.rate_hz` and GLOBAL_POSITION_INT at 10 Hz
  (both follow the spoofed track after the onset, as a receiver and its EKF would), ATTITUDE at 10 Hz
  and the barometric relative altitude (true: a GPS spoofer moves neither the compass nor the baro);
- camera.avi + camera.times.csv: the synthetic nadir camera along the TRUE track;
- truth.csv (the true track at 10 Hz) and scenario.yaml (every parameter, resolved).
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav

import vospoof_companion.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)
from vospoof_companion.camera.files import VideoWriter
from vospoof_companion.camera.intrinsics import Intrinsics
from vospoof_companion.geometry.angles import wrap_deg
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.mavlink.autopilots import px4_custom_mode
from vospoof_companion.mavlink.tlog import TlogWriter
from vospoof_companion.sim.gps_noise import gauss_markov_noise
from vospoof_companion.sim.ground import GroundMap, make_ground
from vospoof_companion.sim.motion import Leg, Motion, simulate_motion
from vospoof_companion.sim.render import SyntheticCamera
from vospoof_companion.sim.scenario import jump_offset, spoofed_track
from vospoof_companion.sim.synthetic_source import SyntheticSource

log = logging.getLogger(__name__)

BOOT_BEFORE_START_S = 120.0  # the autopilot booted two minutes before the flight starts
COPTER_AUTO = mavutil.mode_mapping_byname(mav.MAV_TYPE_QUADROTOR)["AUTO"]  # ArduCopter custom mode


@dataclass(frozen=True)
class SimulatedFlight:
    out_dir: Path
    tlog: Path
    video: Path
    truth: Path
    frames: int
    duration_s: float
    onset_unix_s: float | None


# the parts of a scenario its camera's video is made of (`true_motion` and `_write_video` read no
# other): scenarios alike in these have the same video, whatever their telemetry (GPS, spoofing,
# autopilot, baro, rangefinder, compass)
VIDEO_INPUTS = ("camera", "ground", "seed", "flight", "start_unix_s")


def video_inputs(sc: dict[str, Any]) -> dict[str, Any]:
    return {k: sc[k] for k in VIDEO_INPUTS}


def true_motion(sc: dict[str, Any]) -> Motion:
    f = sc["flight"]
    legs = [Leg(float(e), float(n), float(f["speed_mps"]), None, float(f["hover_s"])) for e, n in f["legs"]]
    return simulate_motion(
        legs,
        start=tuple(f["start"]),
        agl=float(f["agl_m"]),
        t0=float(sc["start_unix_s"]),
        yaw_rate_dps=float(f["yaw_rate_dps"]),
        sway_deg=float(f["sway_deg"]),
        seed=int(sc["seed"]),
        pass_through=bool(f["pass_through"]),
    )


def ground_for_motion(motion: Motion, seed: int = 1, water: Any = (), margin_m: float = 150.0) -> GroundMap:
    """Ground under the whole flight, with room for the camera's footprint around it."""
    return make_ground(
        (float(motion.east.min()) - margin_m, float(motion.east.max()) + margin_m),
        (float(motion.north.min()) - margin_m, float(motion.north.max()) + margin_m),
        seed=seed,
        water=[[tuple(p) for p in poly] for poly in water],
    )


def simulate(
    sc: dict[str, Any],
    out_dir: str | Path,
    progress: Callable[[float], None] | None = None,
    video: bool = True,
) -> SimulatedFlight:
    """The scenario's flight as files. `video=False` writes everything but the camera's video (then no
    `camera.avi`, and `frames` is 0): for a camera rendered live from SIMSTATE, as `bench-sitl`'s, where
    rendering and encoding the video would be nine tenths of the time spent for nothing."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    motion = true_motion(sc)
    t0, t1 = float(motion.time_s[0]), float(motion.time_s[-1])
    plane = LocalTangentPlane(float(sc["home"][0]), float(sc["home"][1]), float(sc["home_alt_m"]))
    gps_e, gps_n = spoofed_track(motion.time_s, motion.east, motion.north, sc["spoof"], t0)
    (out / "scenario.yaml").write_text(yaml.safe_dump(sc, sort_keys=False))
    (out / "replay.yaml").write_text(replay_config(sc))
    _write_truth(out / "truth.csv", motion, plane)
    _write_tlog(out / "flight.tlog", sc, motion, plane, gps_e, gps_n)
    frames = _write_video(out / "camera.avi", sc, motion, progress) if video else 0
    onset = sc["spoof"]["onset_s"]
    return SimulatedFlight(
        out,
        out / "flight.tlog",
        out / "camera.avi",
        out / "truth.csv",
        frames,
        t1 - t0,
        None if onset is None else t0 + float(onset),
    )


def replay_config(sc: dict[str, Any]) -> str:
    """A config fragment with the simulated camera, for `replay --config` (the daemon's schema)."""
    c = sc["camera"]
    intr = Intrinsics.nominal(int(c["width"]), int(c["height"]), float(c["hfov_deg"]))
    camera = {
        "width": intr.width,
        "height": intr.height,
        "fps": float(c["fps"]),
        "fx": round(intr.fx, 4),
        "fy": round(intr.fy, 4),
        "cx": intr.cx,
        "cy": intr.cy,
        "stabilized": bool(c["stabilized"]),
    }
    config: dict[str, Any] = {"camera": camera}
    if sc["gps"]["latency_configured"]:  # the receiver's latency, as a user who measured it gives it
        config["gps"] = {"latency_s": float(sc["gps"]["latency_s"]), "estimate_latency": {"enabled": False}}
    return (
        f"# The camera of simulated scenario {sc['name']!r}, for: vospoof-companion replay --config FILE\n"
        + yaml.safe_dump(config, sort_keys=False)
    )


def _write_truth(path: Path, motion: Motion, plane: LocalTangentPlane) -> None:
    times = np.arange(motion.time_s[0], motion.time_s[-1], 0.1)
    s = motion.at(times)
    lat, lon, _ = plane.to_geodetic(s["east"], s["north"])
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time_unix_s", "lat", "lon", "agl_m", "yaw_deg", "roll_deg", "pitch_deg"])
        for j, t in enumerate(times):
            w.writerow(
                [
                    f"{t:.3f}",
                    f"{lat[j]:.9f}",
                    f"{lon[j]:.9f}",
                    f"{s['agl'][j]:.3f}",
                    f"{s['yaw_deg'][j] % 360:.3f}",
                    f"{s['roll_deg'][j]:.3f}",
                    f"{s['pitch_deg'][j]:.3f}",
                ]
            )


def _rangefinder(
    sc: dict[str, Any], motion: Motion, boot_ms: Callable[[float], int], link: Callable[[], float], rng: Any
) -> list[tuple[float, Any]]:
    """DISTANCE_SENSOR from a downward rangefinder: the slant range along the airframe's down axis,
    out of range (max + 1 cm, as ArduPilot reports it) beyond `max_m`."""
    r = sc["rangefinder"]
    if not r["rate_hz"]:
        return []
    t = np.arange(float(motion.time_s[0]), float(motion.time_s[-1]), 1.0 / float(r["rate_hz"]))
    s = motion.at(t)
    tilt = np.cos(np.radians(s["roll_deg"])) * np.cos(np.radians(s["pitch_deg"]))
    slant = s["agl"] / tilt + rng.normal(0.0, float(r["sigma_m"]), len(t))
    max_cm = int(round(float(r["max_m"]) * 100))
    out = []
    for j, tj in enumerate(t):
        cm = int(round(slant[j] * 100))
        msg = mav.MAVLink_distance_sensor_message(
            boot_ms(tj),
            20,
            max_cm,
            min(cm, max_cm + 1),
            mav.MAV_DISTANCE_SENSOR_LASER,
            0,
            mav.MAV_SENSOR_ROTATION_PITCH_270,
            0,
        )
        out.append((tj + link(), msg))
    return out


def _write_video(
    path: Path, sc: dict[str, Any], motion: Motion, progress: Callable[[float], None] | None
) -> int:
    c = sc["camera"]
    intr = Intrinsics.nominal(int(c["width"]), int(c["height"]), float(c["hfov_deg"]))
    cam = SyntheticCamera(
        ground_for_motion(motion, int(sc["ground"]["seed"]), sc["ground"]["water"]),
        intr,
        stabilized=bool(c["stabilized"]),
        noise_sigma=float(c["noise_sigma"]),
        blur_sigma_px=float(c["blur_sigma_px"]),
        brightness_drift=float(c["brightness_drift"]),
        seed=int(sc["seed"]),
    )
    src = SyntheticSource(cam, motion, fps=float(c["fps"]))
    writer = VideoWriter(path, intr.width, intr.height, float(c["fps"]))
    times = src.times()
    stamp_offset = float(c["clock_offset_s"])  # a camera clock off the autopilot's, as a companion's
    for f in src.frames():
        writer.write(f.image, f.time_s + stamp_offset)
        if progress and f.index % 20 == 0:
            progress(f.index / len(times))
    writer.close()
    return len(writer.times)


def _heartbeat(autopilot: str) -> Any:
    armed = mav.MAV_MODE_FLAG_SAFETY_ARMED
    if autopilot == "px4":
        base, main, sub = mavutil.px4_map["MISSION"]
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR,
            mav.MAV_AUTOPILOT_PX4,
            base | armed,
            px4_custom_mode(main, sub),
            mav.MAV_STATE_ACTIVE,
            3,
        )
    base_mode = (
        mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | armed
        | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        | mav.MAV_MODE_FLAG_GUIDED_ENABLED
    )
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_QUADROTOR,
        mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode,
        COPTER_AUTO,
        mav.MAV_STATE_ACTIVE,
        3,
    )


def _gnss_integrity(spoofing: str) -> Any:
    """GNSS_INTEGRITY of receiver 0: only the spoofing state is simulated; the rest says "unknown"."""
    return mav.MAVLink_gnss_integrity_message(
        id=0,
        system_errors=0,
        authentication_state=mav.GPS_AUTHENTICATION_STATE_UNKNOWN,
        jamming_state=mav.GPS_JAMMING_STATE_NOT_JAMMED,
        spoofing_state=getattr(mav, f"GPS_SPOOFING_STATE_{spoofing}"),
        raim_state=mav.GPS_RAIM_STATE_UNKNOWN,
        raim_hfom=65535,
        raim_vfom=65535,
        corrections_quality=255,
        system_status_summary=255,
        gnss_signal_quality=255,
        post_processing_quality=255,
    )


def _write_tlog(
    path: Path,
    sc: dict[str, Any],
    motion: Motion,
    plane: LocalTangentPlane,
    gps_e: np.ndarray,
    gps_n: np.ndarray,
) -> None:
    rng = np.random.default_rng(int(sc["seed"]) + 101)
    g = sc["gps"]
    t0, t1 = float(motion.time_s[0]), float(motion.time_s[-1])
    home_alt = float(sc["home_alt_m"])

    def boot_ms(t: float) -> int:
        return int(round((t - t0 + BOOT_BEFORE_START_S) * 1e3))

    def link() -> float:
        return float(rng.uniform(0.005, 0.03))

    records: list[tuple[float, Any]] = []
    # GPS_RAW_INT: the receiver's fix of the moment t_m, stamped latency later
    t_gps = np.arange(t0, t1, 1.0 / float(g["rate_hz"]))
    err = gauss_markov_noise(
        t_gps, float(g["sigma_m"]), float(g["tau_s"]), float(g["white_m"]), int(sc["seed"])
    )
    e_fix = np.interp(t_gps, motion.time_s, gps_e) + err.real
    n_fix = np.interp(t_gps, motion.time_s, gps_n) + err.imag
    agl_fix = np.interp(t_gps, motion.time_s, motion.agl)
    lat, lon, _ = plane.to_geodetic(e_fix, n_fix)
    for j, t in enumerate(t_gps):
        stamp = t + float(g["latency_s"])
        msg = mav.MAVLink_gps_raw_int_message(
            time_usec=boot_ms(stamp) * 1000,
            fix_type=3,
            lat=int(round(lat[j] * 1e7)),
            lon=int(round(lon[j] * 1e7)),
            alt=int(round((home_alt + agl_fix[j]) * 1e3)),
            eph=70,
            epv=120,
            vel=int(sc["flight"]["speed_mps"] * 100),
            cog=0,
            satellites_visible=14,
        )
        records.append((stamp + link(), msg))
    # 10 Hz: ATTITUDE (true), GLOBAL_POSITION_INT (the EKF: follows the GPS, height from the baro)
    t10 = np.arange(t0, t1, 0.1)
    s = motion.at(t10)
    cs = sc["compass"]
    if cs["step_at_s"] is not None:  # the compass's yaw, not the vehicle's: the camera sees no turn
        s = {
            **s,
            "yaw_deg": s["yaw_deg"]
            + np.where(t10 - t0 >= float(cs["step_at_s"]), float(cs["step_deg"]), 0.0),
        }
    err10 = gauss_markov_noise(t10, float(g["sigma_m"]), float(g["tau_s"]), 0.0, int(sc["seed"]))
    e_ekf = np.interp(t10, motion.time_s, gps_e) + err10.real
    n_ekf = np.interp(t10, motion.time_s, gps_n) + err10.imag
    lat10, lon10, _ = plane.to_geodetic(e_ekf, n_ekf)
    # the EKF's velocity: its position's rate without the jump's step, to which it resets its position
    # (a 100 m step over one 0.1 s sample is 1000 m/s, beyond GLOBAL_POSITION_INT's int16 cm/s)
    jump = jump_offset(t10, sc["spoof"], t0)
    ve, vn = np.gradient(e_ekf - jump.real, t10), np.gradient(n_ekf - jump.imag, t10)
    for j, t in enumerate(t10):
        records.append(
            (
                t + link(),
                mav.MAVLink_attitude_message(
                    boot_ms(t),
                    math.radians(s["roll_deg"][j]),
                    math.radians(s["pitch_deg"][j]),
                    math.radians(wrap_deg(s["yaw_deg"][j])),
                    0.0,
                    0.0,
                    0.0,
                ),
            )
        )
        records.append(
            (
                t + link(),
                mav.MAVLink_global_position_int_message(
                    boot_ms(t),
                    int(round(lat10[j] * 1e7)),
                    int(round(lon10[j] * 1e7)),
                    int(round((home_alt + s["agl"][j]) * 1e3)),
                    int(round((s["agl"][j] + float(sc["baro"]["bias_m"])) * 1e3)),
                    int(round(vn[j] * 100)),
                    int(round(ve[j] * 100)),
                    0,
                    int(round(s["yaw_deg"][j] % 360 * 100)),
                ),
            )
        )
    records += _rangefinder(sc, motion, boot_ms, link, rng)
    # 1 Hz: HEARTBEAT (an armed ArduCopter in AUTO, or PX4 multicopter in MISSION), SYSTEM_TIME and,
    # if the scenario has them, the receiver's GNSS_INTEGRITY
    heartbeat = _heartbeat(str(sc["autopilot"]))
    integrity = sorted((float(t), str(state)) for t, state in g["integrity"])
    for t in np.arange(t0, t1, 1.0):
        records.append((t + link(), heartbeat))
        records.append((t + link(), mav.MAVLink_system_time_message(int(round(t * 1e6)), boot_ms(t))))
        state = [s for at, s in integrity if t - t0 >= at]
        if state:
            records.append((t + link(), _gnss_integrity(state[-1])))
    records.sort(key=lambda r: r[0])
    with TlogWriter(path, system_id=1, component_id=1) as w:
        for t, msg in records:
            w.write(float(t), msg)
