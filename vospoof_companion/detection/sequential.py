"""A two-sided CUSUM: small persistent departures add up, noise around zero does not.

Page's cumulative sum: S+ <- max(0, S+ + x - allowance), S- <- max(0, S- - x - allowance). A departure
larger than the allowance grows one of the sums by its excess every sample, for as long as it lasts; a
genuine signal that wanders within the allowance keeps both sums near 0. Each sample is first clipped to
+-`clip`, so one outlier (a yaw sample from a turn, a GPS jump) adds at most `clip - allowance`: a
persistent departure still grows the sum without bound, an isolated one cannot declare alone.
Plain and fed in order.
"""

from __future__ import annotations


class Cusum:
    def __init__(self, allowance: float, clip: float = float("inf")) -> None:
        self.allowance = allowance
        self.clip = clip
        self.high = 0.0
        self.low = 0.0

    @property
    def value(self) -> float:
        """The larger of the two sums: how much evidence of a persistent departure, either sign."""
        return max(self.high, self.low)

    def update(self, x: float) -> float:
        x = min(self.clip, max(-self.clip, x))
        self.high = max(0.0, self.high + x - self.allowance)
        self.low = max(0.0, self.low - x - self.allowance)
        return self.value
