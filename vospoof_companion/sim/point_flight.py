"""Turn a point scenario into the keyframes the detector eats: VO steps from the true track (with VO
noise), GPS fixes from the spoofed track (with GPS noise), times from the data."""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.detection.types import GpsFix, Keyframe, VoStep
from vospoof_companion.geometry.geodesy import LocalTangentPlane
from vospoof_companion.sim.gps_noise import gauss_markov_noise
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
