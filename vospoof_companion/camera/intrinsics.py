"""Pinhole intrinsics (and optional distortion) of the camera, in pixels of a given image size."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = field(default_factory=tuple)  # OpenCV order k1, k2, p1, p2[, k3]

    @classmethod
    def nominal(cls, width: int = 640, height: int = 480, hfov_deg: float = 65.0) -> Intrinsics:
        """A distortion-free camera with the given horizontal field of view, centred."""
        f = (width / 2.0) / float(np.tan(np.radians(hfov_deg) / 2.0))
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> Intrinsics:
        """From the config's camera section; fx/fy/cx/cy of 0 mean a nominal 65 degree lens."""
        w, h = int(m["width"]), int(m["height"])
        nom = cls.nominal(w, h)
        dist: Sequence[float] = m.get("distortion") or ()
        return cls(
            w,
            h,
            float(m.get("fx") or nom.fx),
            float(m.get("fy") or nom.fy),
            float(m.get("cx") or nom.cx),
            float(m.get("cy") or nom.cy),
            tuple(float(d) for d in dist),
        )

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera at `factor` times the resolution (pixel centres stay consistent)."""
        return Intrinsics(
            int(round(self.width * factor)),
            int(round(self.height * factor)),
            self.fx * factor,
            self.fy * factor,
            (self.cx + 0.5) * factor - 0.5,
            (self.cy + 0.5) * factor - 0.5,
            self.dist,
        )

    def matrix(self) -> NDArray[np.float64]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
