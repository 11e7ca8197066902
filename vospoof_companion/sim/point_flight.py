"""Turn a point scenario into the keyframes the detector eats: VO steps from the true track (with VO
noise), GPS fixes from the spoofed track (with GPS noise), times from the data."""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.detection.types import GpsFix, Keyframe, VoStep
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.gps_noise import gauss_markov_noise
from vospoof_companion.sim.scenario import spoofed_track
from vospoof_companion.sim.simulate import true_motion
from vospoof_companion.sim.trajectories import PointScenario

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

# ArduPilot SITL's default home (Canberra): any origin works, this one is familiar to users.
HOME_LAT, HOME_LON = -35.363262, 149.165237


@dataclass(frozen=True)
class NoiseModel:
    gps_sigma_m: float = 0.75
    gps_tau_s: float = 60.0
    gps_white_m: float = 0.2
    vo_heading_deg: float = 0.3  # per keyframe step, RMS
    vo_length_pct: float = 1.0  # per keyframe step, RMS

    @classmethod
    def none(cls) -> NoiseModel:
        return cls(0.0, 60.0, 0.0, 0.0, 0.0)


def keyframes_from_scenario(
    sc: PointScenario,
    noise: NoiseModel | None = None,
    seed: int = 0,
    interval_s: float = 2.5,
    agl_m: float = 60.0,
    t0_s: float = 1.8e9,
) -> list[Keyframe]:
    """Keyframes at a fixed interval; the camera's nose points along the true track."""
    noise = noise or NoiseModel()
    times: FloatArray = t0_s + interval_s * np.arange(sc.n, dtype=np.float64)
    truth = sc.true_track()
    error = gauss_markov_noise(times, noise.gps_sigma_m, noise.gps_tau_s, noise.gps_white_m, seed)
    gps: ComplexArray = np.add(sc.gps_track(), error)
    plane = LocalTangentPlane(HOME_LAT, HOME_LON)
    lat, lon, _ = plane.to_geodetic(gps.real, gps.imag)
    rng = np.random.default_rng(seed + 7919)
    heading = np.radians(sc.true_heading_deg)
    heading[0] = heading[1]
    kfs = []
    for j in range(sc.n):
        step = None
        if j > 0:
            d = complex(truth[j] - truth[j - 1])  # east + i north, metres
            # camera frame of keyframe j-1: y towards the nose (heading), x to the right
            cam = d * cmath.exp(1j * heading[j - 1])
            err_len = 1.0 + rng.normal(0.0, noise.vo_length_pct / 100.0)
            err_dir = cmath.exp(1j * math.radians(rng.normal(0.0, noise.vo_heading_deg)))
            step = VoStep(
                translation=cam / agl_m * err_len * err_dir,
                rotation_rad=-(heading[j] - heading[j - 1]),
                scale=1.0,
            )
        kfs.append(
            Keyframe(
                index=j,
                time_s=float(times[j]),
                step=step,
                gps=GpsFix(float(lat[j]), float(lon[j]), 584.0, 3),
                agl_m=agl_m,
                yaw_deg=math.degrees(heading[j]) % 360.0,  # the compass: true, whatever the GPS says
            )
        )
    return kfs


def keyframes_from_motion(
    sc: dict[str, Any],
    noise: NoiseModel | None = None,
    seed: int = 0,
    overlap: float = 0.8,
    gps_lag_s: float = 0.0,
) -> list[Keyframe]:
    """A scenario file's flight (`sim/scenarios/`) as keyframes, without images: the true motion
    (stops, turns on the spot, passes through waypoints), a keyframe wherever the camera's footprint
    has moved by 1 - `overlap` of its height since the last one, or turned by as many quarter turns,
    as VO picks them; VO steps
    from the true track with VO noise, GPS from the spoofed track with GPS noise, the compass and the
    height true. Seconds where rendering and VO would take minutes: for tests of the detector.
    `gps_lag_s`: each keyframe's GPS fix is the one of that long before it (a receiver latency the
    detector was not told, which the pipeline would otherwise have taken out)."""
    noise = noise or NoiseModel()
    motion = true_motion(sc)
    c = sc["camera"]
    t0 = float(motion.time_s[0])
    gps_e, gps_n = spoofed_track(motion.time_s, motion.east, motion.north, sc["spoof"], t0)
    # the footprint's height (the image's short side, along the nose) over the ground, per metre of height
    aspect = float(c["height"]) / float(c["width"])
    along = 2.0 * math.tan(math.radians(float(c["hfov_deg"])) / 2.0) * aspect
    frames = np.arange(t0, float(motion.time_s[-1]), 1.0 / float(c["fps"]))
    at = motion.at(frames)
    pos = at["east"] + 1j * at["north"]
    picked = [0]
    for j in range(1, len(frames)):
        i = picked[-1]
        moved = abs(complex(pos[j] - pos[i])) / (along * float(at["agl"][i]))
        turned = abs(float(at["yaw_deg"][j] - at["yaw_deg"][i])) / 90.0
        if moved + turned >= 1.0 - overlap:
            picked.append(j)
    idx = np.array(picked)
    times = frames[idx]
    lagged = times - gps_lag_s
    gps = np.interp(lagged, motion.time_s, gps_e) + 1j * np.interp(lagged, motion.time_s, gps_n)
    gps = gps + gauss_markov_noise(times, noise.gps_sigma_m, noise.gps_tau_s, noise.gps_white_m, seed)
    plane = LocalTangentPlane(float(sc["home"][0]), float(sc["home"][1]))
    lat, lon, _ = plane.to_geodetic(gps.real, gps.imag)
    rng = np.random.default_rng(seed + 7919)
    yaw, agl, truth = at["yaw_deg"][idx], at["agl"][idx], pos[idx]
    kfs = []
    for j in range(len(idx)):
        step = None
        if j > 0:
            cam = complex(truth[j] - truth[j - 1]) * cmath.exp(1j * math.radians(float(yaw[j - 1])))
            err = (1.0 + rng.normal(0.0, noise.vo_length_pct / 100.0)) * cmath.exp(
                1j * math.radians(rng.normal(0.0, noise.vo_heading_deg))
            )
            step = VoStep(
                translation=cam / float(agl[j - 1]) * err,
                rotation_rad=-math.radians(float(yaw[j] - yaw[j - 1])),
                scale=float(agl[j] / agl[j - 1]),
            )
        kfs.append(
            Keyframe(
                index=j,
                time_s=float(times[j]),
                step=step,
                gps=GpsFix(float(lat[j]), float(lon[j]), float(sc["home_alt_m"]), 3),
                agl_m=float(agl[j]),
                yaw_deg=float(yaw[j]) % 360.0,
            )
        )
    return kfs
