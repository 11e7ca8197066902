"""A strapdown camera's clock against the telemetry's, from the airframe's sway.

A camera fixed to the airframe tilts with it: a roll or pitch of a degree moves the whole image by
about a hundredth of the focal length, whatever the height, on top of the ground's motion. The roll
and pitch come in ATTITUDE (gyros: a GPS spoofer does not set them), so the camera's clock is the
offset at which the image's shifts follow the attitude's. Unlike the heading (`pipeline/clock.py`),
which needs turns and cannot tell an orbit's constant turn rate at one offset from another, a
copter's wobble is a broad, never-repeating signal, there on every flight: on a swaying flight the
heading's estimate was 0.32 s off (a corridor) or refused (an orbit), and the tilt compensation,
taking each frame's roll and pitch at the wrong time, left metres of error in VO (docs/beyond.md).

The ground's own motion is smooth (an acceleration of 2.5 m/s^2 moves the image by 1e-4 heights
between frames at 5 fps and 100 m) where the sway's changes from frame to frame are 10 to 100 times
larger, so both tracks are compared by their second differences, frame to frame: the camera's
apparent position (VO without tilt compensation, each frame's motion from its keyframe chained into
the chain's first frame) against the shift the attitude at each candidate offset would make. Pure:
fed samples with their times.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.detection.types import VoStep
from vospoof_companion.pipeline.clock import ClockOffset, ClockOffsetEstimator, alias_minima
from vospoof_companion.pipeline.timing import valley_half_width
from vospoof_companion.vo.attitude import R_BODY_CAMERA

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class SwayParams:
    max_offset_s: float = 30.0  # as ClockParams: offsets searched -max .. +max
    coarse_step_s: float = 0.02
    fine_step_s: float = 0.002
    min_frames: int = 100  # frames, and triples of them compared, at least
    # the sway must explain this share of the image's second differences at the best offset, and the
    # median offset must explain at most a quarter of what the best does (a sharp valley)
    min_explained: float = 0.3
    min_contrast: float = 4.0
    # another offset in a valley of its own that explains this share of what the best does: a sway
    # that repeats (one steady wobble), whose periods fit alike
    max_rival: float = 0.95
    enough_s: float = 60.0  # frames over this long are enough to tell (a minute of sway)
    spacing_s: float = 0.2  # the second differences are taken over frames this far apart


def tilt_shift(roll_deg: FloatArray, pitch_deg: FloatArray) -> ComplexArray:
    """Where the ground point below the camera appears in the tilted camera's image (normalised, y up),
    as VO's translation sees it: the apparent camera displacement the tilt alone makes, in heights."""
    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    # the nadir ray (0, 0, 1) of the level camera, in the tilted camera's frame:
    # R_bc^T (Ry(p) Rx(r))^T R_bc (0, 0, 1); camera z is body z, so this is R_bc^T of the body's
    # down axis seen from the tilted body
    down_body = np.stack([-np.sin(p), np.sin(r) * np.cos(p), np.cos(r) * np.cos(p)], axis=-1)
    ray = down_body @ R_BODY_CAMERA  # body -> camera: R_bc^T v, as rows
    x, y = ray[..., 0] / ray[..., 2], ray[..., 1] / ray[..., 2]  # y down
    return -(x - 1j * y)  # the image moved by (x, -y) in y-up coordinates: VO reads a move of minus it


class SwayClockEstimator:
    """Collect the frames' apparent positions (VO without tilt compensation) and the attitude."""

    def __init__(self, params: SwayParams | None = None) -> None:
        self.p = params or SwayParams()
        self._frames: list[tuple[float, complex, complex, int]] = []  # t, position, frame factor, chain
        self._att: list[tuple[float, float, float]] = []
        self._chain = -1
        self._kf_pos, self._kf_frame = 0j, 1 + 0j

    def add_attitude(self, time_s: float, roll_deg: float, pitch_deg: float) -> None:
        self._att.append((time_s, roll_deg, pitch_deg))

    def add_frame(
        self,
        time_s: float,
        chain: int,
        keyframe_step: VoStep | None,
        since_keyframe: VoStep | None,
        new_kf: bool,
    ) -> None:
        """A tracked frame: a new keyframe (its step from the last, None where the chain restarts) or a
        frame's motion since its keyframe (None on a bad frame)."""
        if chain != self._chain:
            self._chain, self._kf_pos, self._kf_frame = chain, 0j, 1 + 0j
        if new_kf:
            if keyframe_step is not None and not keyframe_step.quality.degraded:
                self._kf_pos += self._kf_frame * keyframe_step.translation
                self._kf_frame *= keyframe_step.scale * complex(
                    math.cos(keyframe_step.rotation_rad), math.sin(keyframe_step.rotation_rad)
                )
            self._frames.append((time_s, self._kf_pos, self._kf_frame, chain))
        elif (
            since_keyframe is not None
            and not since_keyframe.quality.degraded
            and cmath.isfinite(since_keyframe.translation)
        ):
            s = since_keyframe
            frame = self._kf_frame * s.scale * complex(math.cos(s.rotation_rad), math.sin(s.rotation_rad))
            self._frames.append((time_s, self._kf_pos + self._kf_frame * s.translation, frame, chain))

    @property
    def span_s(self) -> float:
        return self._frames[-1][0] - self._frames[0][0] if self._frames else 0.0

    def estimate(self, heading: ClockOffsetEstimator | None = None) -> ClockOffset:
        """The offset; `heading`'s cost (the camera's rotation against the yaw) chooses between offsets
        the sway fits alike, where it tells them apart (a flight's sway may repeat: the simulator's
        does every 29.97 s, within the 30 s searched)."""
        p = self.p
        att = np.array(sorted(a for a in self._att if all(map(math.isfinite, a))))
        if len(att) < 10 or len(self._frames) < p.min_frames:
            return _refused(len(self._frames), "too few frames or ATTITUDE")
        t_att, shift = att[:, 0], tilt_shift(att[:, 1], att[:, 2])
        fr = np.array(self._frames)
        t, pos, frame = fr[:, 0].real, fr[:, 1], fr[:, 2]
        triples = _triples(t, fr[:, 3].real, p)
        if triples is None:
            return _refused(len(t), "too few evenly spaced frames")
        idx, m = triples
        a = pos[idx] - 2 * pos[idx + m] + pos[idx + 2 * m]
        coarse = np.arange(-p.max_offset_s, p.max_offset_s + 1e-9, p.coarse_step_s)
        costs = _costs(coarse, t, frame, triples, a, t_att, shift)
        if not np.isfinite(costs).any():
            return _refused(len(t), "ATTITUDE does not cover the frames at any offset searched")
        i_best = int(np.nanargmin(costs))
        best = float(coarse[i_best])

        def finely(centre: float) -> tuple[FloatArray, FloatArray, int]:
            """The valley about `centre` searched on the fine grid: its offsets, costs and best."""
            half = 2 * p.coarse_step_s
            grid = np.arange(centre - half, centre + half + 1e-12, p.fine_step_s)
            grid_costs = _costs(grid, t, frame, triples, a, t_att, shift)
            return grid, grid_costs, int(np.nanargmin(grid_costs))

        fine, fine_costs, i = finely(best)
        offset, cost = float(fine[i]), float(fine_costs[i])
        median = float(np.nanmedian(costs))
        residual = math.degrees(math.sqrt(max(cost, 0.0) * float(np.mean(np.abs(a) ** 2))))
        if 1.0 - cost < p.min_explained or (1.0 - median) * p.min_contrast > 1.0 - cost:
            why = (
                f"the sway explains {1 - cost:.0%} of the image's jitter at best, {1 - median:.0%} typically"
            )
            return _refused(len(t), why, residual)
        if i_best in (0, len(coarse) - 1):
            why = f"the best offset is at the edge of the +-{p.max_offset_s:g} s searched"
            return _refused(len(t), why, residual)
        alike = [r for r in alias_minima(coarse, costs, best) if 1 - costs[r] >= p.max_rival * (1 - cost)]
        chosen = _told_apart(coarse[[i_best, *alike]], heading, p.min_contrast) if alike else best
        if chosen is None:
            others = ", ".join(f"{coarse[r]:+.2f} s" for r in alike)
            return _refused(
                len(t), f"the sway repeats: offsets {best:+.2f} s and {others} fit alike", residual
            )
        if chosen != best:  # the heading's choice among the sway's aliases: its valley searched finely
            i_best = int(np.argmin(np.abs(coarse - chosen)))
            fine, fine_costs, i = finely(chosen)
            offset = float(fine[i])
        spread = valley_half_width(fine, fine_costs, i)
        if math.isinf(spread):
            spread = valley_half_width(coarse, costs, i_best)
        return ClockOffset(offset, True, 0.0, residual, len(t), uncertainty_s=spread, method="sway")


def _told_apart(offsets: FloatArray, heading: ClockOffsetEstimator | None, contrast: float) -> float | None:
    """The one of `offsets` whose heading cost is `contrast` times lower than every other's; None when
    none is (or there is no heading)."""
    if heading is None:
        return None
    h = heading.costs_at(offsets)
    order = np.argsort(h)
    if not np.isfinite(h[order[0]]) or h[order[1]] < contrast * max(float(h[order[0]]), 1e-12):
        return None
    return float(offsets[order[0]])


def _refused(frames: int, why: str, residual: float = math.nan) -> ClockOffset:
    return ClockOffset(0.0, False, 0.0, residual, frames, why, method="sway")


def _triples(t: FloatArray, chain: FloatArray, p: SwayParams) -> tuple[NDArray[np.intp], int] | None:
    """The first frames of the triples compared, and their spacing `m` in frames (about `spacing_s`: at
    a high frame rate the sway's change from one frame to the next drowns in tracking noise): frames
    `m` apart in one chain, evenly spaced (a skipped frame breaks a second difference)."""
    m = max(1, round(p.spacing_s / float(np.median(np.diff(t))))) if len(t) > 1 else 1
    if len(t) <= 2 * m:
        return None
    dt1, dt2 = t[m:-m] - t[: -2 * m], t[2 * m :] - t[m:-m]
    even = np.abs(dt1 - dt2) < 0.1 * np.maximum(dt1, dt2)
    idx = np.flatnonzero((chain[: -2 * m] == chain[2 * m :]) & even & (dt1 > 0))
    return (idx, m) if len(idx) >= p.min_frames else None


def _costs(
    offsets: FloatArray,
    t: FloatArray,
    frame: ComplexArray,
    triples: tuple[NDArray[np.intp], int],
    a: ComplexArray,
    t_att: FloatArray,
    shift: ComplexArray,
) -> FloatArray:
    """At each offset, the share of the image's second differences `a` the attitude's shift leaves
    unexplained (1 - R^2, a real gain fitted); nan where the attitude covers under half the frames.
    `triples`: the first frames of the triples, and their spacing in frames."""
    idx, m = triples
    out = np.full(len(offsets), np.nan)
    for j, d in enumerate(offsets):
        tt = t + d
        covered = (tt[idx] >= t_att[0]) & (tt[idx + 2 * m] <= t_att[-1])
        if covered.sum() < max(10, len(idx) // 2):
            continue
        s = frame * (np.interp(tt, t_att, shift.real) + 1j * np.interp(tt, t_att, shift.imag))
        b = (s[idx] - 2 * s[idx + m] + s[idx + 2 * m])[covered]
        aa = a[covered]
        bb = float(np.sum(np.abs(b) ** 2))
        gain = float(np.sum((b.conjugate() * aa).real)) / bb if bb > 0 else 0.0
        gain = max(gain, 0.0)  # the attitude's shift, not its opposite
        r = aa - gain * b
        out[j] = float(np.sum(np.abs(r) ** 2)) / max(float(np.sum(np.abs(aa) ** 2)), 1e-300)
    return out
