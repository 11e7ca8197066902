"""True motion of a multicopter along waypoints: speed ramps, stops at waypoints, rate-limited yaw
that follows the course (so it turns on the spot at a corner), climbs, hovers, and attitude sway.

A simple kinematic model integrated at a fixed step, deterministic by seed; it is the ground truth
the synthetic camera sees and the GPS is generated from.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.geometry.angles import wrap_deg

FloatArray = NDArray[np.float64]
G = 9.80665


@dataclass(frozen=True)
class TruthSample:
    """Where the vehicle really was (SIMSTATE, truth.csv) or, failing those, what its GPS said: what a
    synthetic camera renders along (replay, the SITL bench)."""

    time_s: float
    lat_deg: float
    lon_deg: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float


@dataclass(frozen=True)
class Leg:
    """Fly to (east, north) at `speed`, climbing or descending to `agl` on the way, then hover."""

    east: float
    north: float
    speed: float = 10.0
    agl: float | None = None
    hover_s: float = 0.0


@dataclass(frozen=True)
class Motion:
    """Samples of the true state; `at(t)` interpolates."""

    time_s: FloatArray
    east: FloatArray
    north: FloatArray
    agl: FloatArray
    yaw_deg: FloatArray  # nose heading, clockwise from north, unwrapped
    roll_deg: FloatArray
    pitch_deg: FloatArray

    def at(self, t: float | FloatArray) -> dict[str, FloatArray]:
        tt = np.asarray(t, dtype=np.float64)
        out = {
            f: np.interp(tt, self.time_s, getattr(self, f))
            for f in ("east", "north", "agl", "yaw_deg", "roll_deg", "pitch_deg")
        }
        return out

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])


def simulate_motion(
    legs: Sequence[Leg],
    start: tuple[float, float] = (0.0, 0.0),
    agl: float = 60.0,
    t0: float = 0.0,
    dt: float = 0.02,
    accel: float = 2.5,
    climb_rate: float = 2.0,
    yaw_rate_dps: float = 45.0,
    sway_deg: float = 0.0,
    sway_period_s: float = 3.0,
    seed: int = 0,
    initial_yaw_deg: float | None = None,
    pass_through: bool = False,
    accept_m: float = 5.0,
) -> Motion:
    """Fly `legs` in order. Each waypoint is a stop (copter waypoints without splines), or, with
    `pass_through`, every waypoint but the last is flown through at cruise speed once within
    `accept_m`, the velocity turning towards the next at the acceleration limit (a plane, or a copter
    on splines): orbits and corridors with bends that never stop."""
    rng = np.random.default_rng(seed)
    e, n, h = float(start[0]), float(start[1]), float(agl)
    v_e = v_n = 0.0
    first = legs[0] if legs else Leg(e, n)
    yaw = (
        initial_yaw_deg
        if initial_yaw_deg is not None
        else math.degrees(math.atan2(first.east - e, first.north - n))
    )
    t = t0
    rows: list[tuple[float, ...]] = []
    prev_v = (0.0, 0.0)

    def record() -> None:
        a_e, a_n = (v_e - prev_v[0]) / dt, (v_n - prev_v[1]) / dt
        psi = math.radians(yaw)
        a_fwd = a_e * math.sin(psi) + a_n * math.cos(psi)
        a_right = a_e * math.cos(psi) - a_n * math.sin(psi)
        rows.append(
            (t, e, n, h, yaw, math.degrees(math.atan2(a_right, G)), -math.degrees(math.atan2(a_fwd, G)))
        )

    for i, leg in enumerate(legs):
        target_h = h if leg.agl is None else float(leg.agl)
        through = pass_through and i < len(legs) - 1
        while True:
            de, dn = leg.east - e, leg.north - n
            dist = math.hypot(de, dn)
            speed = math.hypot(v_e, v_n)
            if through and dist < accept_m:
                break
            if dist < 0.05 and speed < 0.05 and abs(target_h - h) < 0.05:
                break
            # speed along the leg: accelerate to cruise, brake to stop at the waypoint
            brake = math.sqrt(max(0.0, 2 * accel * max(0.0, dist - 0.02)))
            want = leg.speed if through else min(leg.speed, brake)
            want_e, want_n = (de / dist * want, dn / dist * want) if dist > 1e-9 else (0.0, 0.0)
            dv_e, dv_n = want_e - v_e, want_n - v_n
            dv = math.hypot(dv_e, dv_n)
            step = min(dv, accel * dt)
            prev_v = (v_e, v_n)
            if dv > 1e-12:
                v_e += dv_e / dv * step
                v_n += dv_n / dv * step
            e += v_e * dt
            n += v_n * dt
            h += max(-climb_rate * dt, min(climb_rate * dt, target_h - h))
            if math.hypot(v_e, v_n) > 1.0:  # the nose follows the course
                course = math.degrees(math.atan2(v_e, v_n))
                diff = wrap_deg(course - yaw)
                yaw += max(-yaw_rate_dps * dt, min(yaw_rate_dps * dt, diff))
            t += dt
            record()
        if through:
            continue
        v_e = v_n = 0.0
        prev_v = (0.0, 0.0)
        for _ in range(int(round(leg.hover_s / dt))):
            t += dt
            record()
    if not rows:
        rows.append((t, e, n, h, yaw, 0.0, 0.0))
    arr = np.array(rows, dtype=np.float64)
    # an airframe tilts to accelerate, but not instantly: a first-order lag of 0.3 s
    roll, pitch = _lag(arr[:, 5], dt, 0.3), _lag(arr[:, 6], dt, 0.3)
    if sway_deg > 0:
        # two incommensurate sinusoids per axis with random phases: a hovering/flying copter's wobble
        tt = arr[:, 0]
        for axis in (roll, pitch):
            ph = rng.uniform(0, 2 * math.pi, 2)
            axis += sway_deg * (
                0.7 * np.sin(2 * math.pi * tt / sway_period_s + ph[0])
                + 0.3 * np.sin(2 * math.pi * tt / (sway_period_s * 0.37) + ph[1])
            )
    return Motion(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], roll, pitch)


def _lag(x: FloatArray, dt: float, tau: float) -> FloatArray:
    out = np.empty_like(x)
    alpha = dt / (tau + dt)
    acc = 0.0
    for i, v in enumerate(x):
        acc += alpha * (v - acc)
        out[i] = acc
    return out
