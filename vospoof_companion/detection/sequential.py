"""A two-sided CUSUM: small persistent departures add up, noise around zero does not.

Page's cumulative sum: S+ <- max(0, S+ + x - allowance), S- <- max(0, S- - x - allowance). A departure
larger than the allowance grows one of the sums by its excess every sample, for as long as it lasts; a
genuine signal that wanders within the allowance keeps both sums near 0. Each sample is first clipped to
+-`clip`, so one outlier (a yaw sample from a turn, a GPS jump) adds at most `clip - allowance`: a
persistent departure still grows the sum without bound, an isolated one cannot declare alone.
Each side remembers the tag of the sample at which it last left zero: the change point, where the
departure it is accumulating began (a declaration's onset), rather than where enough had accumulated.
Plain and fed in order.
"""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T")


class Cusum(Generic[T]):
    def __init__(self, allowance: float, clip: float = float("inf")) -> None:
        self.allowance = allowance
        self.clip = clip
        self.high = 0.0
        self.low = 0.0
        self._high_from: T | None = None
        self._low_from: T | None = None

    @property
    def value(self) -> float:
        """The larger of the two sums: how much evidence of a persistent departure, either sign."""
        return max(self.high, self.low)

    @property
    def change_point(self) -> T | None:
        """The tag of the sample at which the larger sum last left zero; None while both are 0."""
        if self.value == 0.0:
            return None
        return self._high_from if self.high >= self.low else self._low_from

    def update(self, x: float, tag: T | None = None) -> float:
        x = min(self.clip, max(-self.clip, x))
        high = max(0.0, self.high + x - self.allowance)
        low = max(0.0, self.low - x - self.allowance)
        if self.high == 0.0 and high > 0.0:
            self._high_from = tag
        if self.low == 0.0 and low > 0.0:
            self._low_from = tag
        self.high, self.low = high, low
        return self.value
