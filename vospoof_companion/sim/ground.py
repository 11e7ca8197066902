"""A procedural, aerial-looking ground: fields with crop rows, roads, buildings with shadows, trees,
fine texture everywhere, and optional textureless water. Deterministic by seed.

The map is an orthophoto in east/north metres at `res_m` per pixel, north up; a second, finer texture
tile (repeating, `detail_res_m` per pixel) adds the grain a real camera sees at low altitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vospoof_companion.cvcompat import cv2

Polygon = Sequence[tuple[float, float]]  # (east, north) metres


@dataclass(frozen=True)
class GroundMap:
    image: NDArray[np.uint8]  # BGR, north up
    detail: NDArray[np.uint8]  # fine multiplicative texture, 128 = 1.0; periodic with `detail_period_px`
    east0: float  # east of the image's left edge (pixel column -0.5)
    north0: float  # north of the image's top edge
    res_m: float
    detail_res_m: float
    detail_period_px: int

    def pixel_from_ground(self) -> NDArray[np.float64]:
        """3x3 matrix taking (east, north, 1) metres to (column, row, 1) map pixels."""
        r = self.res_m
        return np.array([[1 / r, 0, -self.east0 / r - 0.5], [0, -1 / r, self.north0 / r - 0.5], [0, 0, 1]])


def _value_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: float) -> NDArray[np.float32]:
    """Smooth noise in [-1, 1] with features about `cell_px` pixels across."""
    cv = cv2()
    small = (max(2, int(shape[1] / cell_px) + 2), max(2, int(shape[0] / cell_px) + 2))
    base = rng.uniform(-1, 1, (small[1], small[0])).astype(np.float32)
    out = cv.resize(base, (shape[1], shape[0]), interpolation=cv.INTER_CUBIC)
    return np.clip(out, -1, 1, out=out)


def make_ground(
    east_range: tuple[float, float],
    north_range: tuple[float, float],
    seed: int = 0,
    res_m: float = 0.25,
    water: Sequence[Polygon] = (),
    detail_res_m: float = 0.08,
) -> GroundMap:
    """Draw the ground over the given extent (metres, local plane)."""
    cv = cv2()
    rng = np.random.default_rng(seed)
    w = int(math.ceil((east_range[1] - east_range[0]) / res_m))
    h = int(math.ceil((north_range[1] - north_range[0]) / res_m))
    east0, north0 = east_range[0], north_range[1]

    def px(e: float, n: float) -> tuple[int, int]:
        return int(round((e - east0) / res_m)), int(round((north0 - n) / res_m))

    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = (60, 110, 95)  # grass
    _fields(img, rng, res_m)
    _roads(img, rng, res_m)
    _trees_and_buildings(img, rng, res_m)
    # fine texture everywhere (soil grain, vegetation): multi-scale noise, multiplicative
    # (in place, the same arithmetic as 1 + 0.1 a + 0.1 b: these arrays are the map's size, tens of MB)
    tex = _value_noise(rng, (h, w), 6)
    tex *= 0.10
    tex += 1.0
    fine = _value_noise(rng, (h, w), 2)
    fine *= 0.10
    tex += fine
    shaded = img.astype(np.float32)
    shaded *= tex[..., None]
    out = np.clip(shaded, 0, 255, out=shaded).astype(np.uint8)
    for poly in water:
        pts = np.array([px(e, n) for e, n in poly], dtype=np.int32)
        cv.fillPoly(out, [pts], (92, 70, 40))  # calm water: no texture at all
    period = 1024
    tile = _make_tileable(
        0.10 * _value_noise(rng, (period, period), 3) + 0.06 * _value_noise(rng, (period, period), 12)
    )
    detail = np.clip(128.0 * (1.0 + np.tile(tile, (2, 2))), 0, 255).astype(np.uint8)
    return GroundMap(out, detail, east0, north0, res_m, detail_res_m, period)


def _make_tileable(t: NDArray[np.float32]) -> NDArray[np.float32]:
    """Blend a tile with its half-shifted copy so it repeats without a seam."""
    h, w = t.shape
    y = np.abs(np.linspace(-1, 1, h, dtype=np.float32))[:, None]
    x = np.abs(np.linspace(-1, 1, w, dtype=np.float32))[None, :]
    a = np.minimum(1 - y, 1 - x)
    shifted = np.roll(np.roll(t, h // 2, 0), w // 2, 1)
    return a * t + (1 - a) * shifted


def _fields(img: NDArray[np.uint8], rng: np.random.Generator, res: float) -> None:
    """Rectangular fields on a jittered grid, each with its colour and crop rows."""
    cv = cv2()
    h, w = img.shape[:2]
    size = int(rng.uniform(70, 110) / res)
    palette = [(70, 140, 120), (50, 120, 150), (90, 150, 170), (40, 100, 70), (80, 160, 140), (60, 90, 120)]
    for y0 in range(-size // 2, h, size):
        for x0 in range(-size // 2, w, size):
            if rng.random() < 0.15:
                continue  # leave some grass
            jx, jy = rng.integers(-size // 8, size // 8, 2)
            x1, y1 = x0 + jx + 4, y0 + jy + 4
            x2, y2 = x0 + size + jx - 4, y0 + size + jy - 4
            colour = np.array(palette[rng.integers(len(palette))], dtype=np.float32)
            xs, ys = max(0, x1), max(0, y1)
            xe, ye = min(w, x2), min(h, y2)
            if xe <= xs or ye <= ys:
                continue
            yy, xx = (a.astype(np.float32) for a in np.ogrid[ys:ye, xs:xe])  # broadcast, not two full grids
            ang = rng.uniform(0, math.pi)
            period = rng.uniform(1.0, 3.5) / res
            rows = 0.5 + 0.5 * np.sin((xx * math.cos(ang) + yy * math.sin(ang)) * (2 * math.pi / period))
            depth = rng.uniform(0.1, 0.35)
            shade = colour[None, None, :] * (1 - depth + depth * rows[..., None])
            img[ys:ye, xs:xe] = np.clip(shade, 0, 255).astype(np.uint8)
            cv.rectangle(img, (x1, y1), (x2, y2), (55, 85, 80), max(1, int(0.6 / res)))


def _roads(img: NDArray[np.uint8], rng: np.random.Generator, res: float) -> None:
    cv = cv2()
    h, w = img.shape[:2]
    for _ in range(max(2, (w + h) // int(250 / res))):
        if rng.random() < 0.5:
            p1 = (int(rng.integers(0, w)), 0)
            p2 = (int(rng.integers(0, w)), h)
        else:
            p1 = (0, int(rng.integers(0, h)))
            p2 = (w, int(rng.integers(0, h)))
        width = int(rng.uniform(5, 9) / res)
        cv.line(img, p1, p2, (105, 110, 112), width)
        cv.line(img, p1, p2, (200, 205, 205), max(1, int(0.15 / res)))


def _trees_and_buildings(img: NDArray[np.uint8], rng: np.random.Generator, res: float) -> None:
    cv = cv2()
    h, w = img.shape[:2]
    area_ha = h * w * res * res / 1e4
    shadow = (int(1.5 / res), int(1.0 / res))  # sun from the north-west
    for _ in range(int(area_ha * 3)):  # buildings
        cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
        bw, bh = (int(v / res) for v in rng.uniform(6, 22, 2))
        ang = float(rng.uniform(0, 180))
        box = cv.boxPoints(((cx, cy), (bw, bh), ang)).astype(np.int32)
        cv.fillPoly(img, [box + np.array(shadow, dtype=np.int32) * 2], (30, 40, 40))
        roof = [(60, 60, 160), (120, 120, 125), (80, 90, 150), (170, 170, 175)][int(rng.integers(4))]
        cv.fillPoly(img, [box], roof)
        cv.line(img, tuple(box[0]), tuple(box[2]), tuple(int(c * 0.8) for c in roof), max(1, int(0.3 / res)))
    for _ in range(int(area_ha * 40)):  # trees
        cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
        r = int(rng.uniform(1.5, 4.5) / res)
        cv.circle(img, (cx + shadow[0], cy + shadow[1]), r, (25, 45, 35), -1)
        g = int(rng.integers(70, 110))
        cv.circle(img, (cx, cy), r, (30, g, 45), -1)
        cv.circle(img, (cx - r // 3, cy - r // 3), max(1, r // 3), (50, g + 30, 70), -1)
