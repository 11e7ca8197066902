"""Reading and writing telemetry logs (.tlog): each record is an 8-byte big-endian microsecond Unix
timestamp (at reception) followed by one raw MAVLink packet, as MAVProxy and ground stations write them."""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mavlink2

from vospoof_companion.mavlink import DIALECT  # (MAVLINK20 before pymavlink)


@dataclass
class TlogStats:
    messages: int = 0
    bad_data: int = 0  # BAD_DATA messages pymavlink reported (corrupt or unknown bytes)
    by_type: dict[str, int] = field(default_factory=dict)


def read_tlog(path: str | Path, stats: TlogStats | None = None) -> Iterator[tuple[float, Any]]:
    """Yield (reception Unix time, message) for every good message; bad bytes are counted in `stats`."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such tlog")
    stats = stats if stats is not None else TlogStats()
    conn = mavutil.mavlink_connection(str(p), dialect=DIALECT, robust_parsing=True)
    try:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                stats.bad_data += 1
                continue
            stats.messages += 1
            stats.by_type[kind] = stats.by_type.get(kind, 0) + 1
            yield float(msg._timestamp), msg
    finally:
        conn.close()


class TlogWriter:
    """Writes MAVLink 2 packets with their timestamps; it owns a MAVLink encoder with our identity."""

    def __init__(self, path: str | Path, system_id: int, component_id: int) -> None:
        self._f: BinaryIO = Path(path).open("wb")
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True

    def write(self, time_s: float, msg: Any) -> bytes:
        """Encode `msg` (a pymavlink message object) and log it at `time_s`; returns the packet."""
        buf = bytes(msg.pack(self.mav))
        self.write_raw(time_s, buf)
        return buf

    def write_raw(self, time_s: float, packet: bytes) -> None:
        self._f.write(struct.pack(">Q", int(round(time_s * 1e6)) & ~3) + packet)

    def flush(self) -> None:
        self._f.flush()

    def close(self, sync: bool = False) -> None:
        """`sync`: on the card before returning (the end of a run: a power cut then loses nothing)."""
        if self._f.closed:
            return
        self._f.flush()
        if sync:
            os.fsync(self._f.fileno())
        self._f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
