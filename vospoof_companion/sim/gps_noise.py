"""GPS error model: a first-order Gauss-Markov process per axis plus white noise.

Real receivers' errors are strongly correlated over tens of seconds (atmosphere, multipath, orbit and
clock errors change slowly), with a small white part on top. Deterministic by seed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def gauss_markov_noise(
    times_s: NDArray[np.float64],
    sigma_m: float,
    tau_s: float,
    white_sigma_m: float,
    seed: int,
) -> NDArray[np.complex128]:
    """East + i*north error in metres at each time (stationary: starts from the steady state)."""
    rng = np.random.default_rng(seed)
    n = len(times_s)
    out = np.zeros(n, dtype=np.complex128)
    state = complex(*(rng.normal(0.0, sigma_m, 2))) if sigma_m > 0 else 0j
    for j in range(n):
        if j > 0:
            dt = float(times_s[j] - times_s[j - 1])
            phi = math.exp(-dt / tau_s)
            q = sigma_m * math.sqrt(max(0.0, 1.0 - phi * phi))
            state = phi * state + complex(*(rng.normal(0.0, q, 2)))
        out[j] = state
    if white_sigma_m > 0:
        out += rng.normal(0.0, white_sigma_m, n) + 1j * rng.normal(0.0, white_sigma_m, n)
    return out
