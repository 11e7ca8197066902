"""STATUSTEXT as ArduPilot sends it: ASCII, at most 50 characters a chunk; a longer text is cut into
chunks that share an `id` and count up `chunk_seq` (MAVLink 2 extension fields), the last one shorter
than 50 (or empty when the text is a multiple of 50). A token bucket limits the rate."""

from __future__ import annotations

from collections.abc import Iterator

CHUNK = 50


def ascii_text(text: str) -> str:
    return text.encode("ascii", "replace").decode("ascii")


def chunks(text: str) -> list[str]:
    t = ascii_text(text)
    if len(t) <= CHUNK:
        return [t]
    parts = [t[i : i + CHUNK] for i in range(0, len(t), CHUNK)]
    if len(parts[-1]) == CHUNK:
        parts.append("")
    return parts


class RateLimiter:
    """A token bucket in data time: `allow(now)` is True at most `burst` at once, `rate` per second after."""

    def __init__(self, rate: float = 2.0, burst: int = 5) -> None:
        self.rate = rate
        self.burst = burst
        self._tokens = float(burst)
        self._last: float | None = None
        self.dropped = 0

    def allow(self, now: float) -> bool:
        if self._last is not None:
            self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
        self._last = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        self.dropped += 1
        return False


def statustext_fields(text: str, text_id: int) -> Iterator[tuple[bytes, int, int]]:
    """(text bytes, id, chunk_seq) for each STATUSTEXT to send; id 0 for a single chunk, as ArduPilot."""
    parts = chunks(text)
    for seq, part in enumerate(parts):
        yield part.encode("ascii"), (0 if len(parts) == 1 else text_id), seq
