"""The seam around pymavlink: a small `Link` protocol, the real connection factory, and one reader
thread that owns the link and hands every message to asyncio (no `recv_match(type=...)` waits, which
silently drop every other message).

Connection strings are pymavlink's: `udpin:HOST:PORT` and `udp:HOST:PORT` listen (and reply to whoever
sent last), `udpout:HOST:PORT` sends, `tcp:HOST:PORT` connects, `tcpin:HOST:PORT` listens, and a serial
device is `/dev/ttyAMA0,921600` (or `/dev/ttyAMA0` with `--baud`).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink import mavutil

import vospoof_companion.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)

log = logging.getLogger(__name__)


class Link(Protocol):
    """What the daemon needs of a MAVLink connection."""

    mav: Any  # the encoder (srcSystem/srcComponent, *_encode, send)

    def recv_match(self, blocking: bool = ..., timeout: float | None = ...) -> Any: ...

    def close(self) -> None: ...


def open_link(device: str, baud: int = 921600, system_id: int = 1, component_id: int = 191) -> Link:
    """Open a pymavlink connection; OSError/ValueError become a ConnectionError naming the device."""
    if not device:
        raise ConnectionError("no connection string: give --connect or mavlink.connect")
    try:
        conn = mavutil.mavlink_connection(
            device,
            baud=baud,
            source_system=system_id,
            source_component=component_id,
            dialect="ardupilotmega",
            autoreconnect=True,
            robust_parsing=True,
        )
    except (OSError, ValueError) as e:
        raise ConnectionError(f"{device}: {e}") from e
    conn.mav.robust_parsing = True
    return conn


class Reader:
    """One thread reads the link and calls `deliver(rx_time, msg)` on the asyncio loop, for every
    message; bad bytes are counted, not delivered. `rx_time` is the wall clock at reception."""

    def __init__(
        self,
        link: Link,
        loop: asyncio.AbstractEventLoop,
        deliver: Callable[[float, Any], None],
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.link = link
        self.loop = loop
        self.deliver = deliver
        self.clock = clock
        self.bad_data = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-reader", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.link.recv_match(blocking=True, timeout=0.2)
            except (OSError, ValueError) as e:  # a serial device unplugged, a socket error
                log.warning("MAVLink link read failed: %s; retrying", e)
                self._stop.wait(1.0)
                continue
            if msg is None:
                continue
            if msg.get_type() == "BAD_DATA":
                self.bad_data += 1
                continue
            try:
                self.loop.call_soon_threadsafe(self.deliver, self.clock(), msg)
            except RuntimeError:  # the loop has closed: we are shutting down
                return
