"""Two MAVLink ends joined inside one process, for the tests and the bench: no network stack, no port to
bind or to race for, and the same pymavlink framing, CRCs, signing and parser as on a wire.

Each end is a pymavlink `mavfile` over one half of a `socket.socketpair()`, a byte stream as TCP or a
serial port is: the daemon's reader parses it as a stream, and the simulated autopilot `select`s on it
like its other channels. What a real UDP or TCP link adds (datagrams, reconnection, impostors on the
port) is tested over loopback sockets; the rules above the link (identity, streams, refusals at
connection, link loss) are tested here, with their timers shortened.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from collections.abc import Callable

from pymavlink import mavutil

from vospoof_companion.mavlink import DIALECT  # (MAVLINK20 before pymavlink)
from vospoof_companion.mavlink.signing import Signing, setup_signing

WRITE_WAIT_S = 1.0  # a peer that has read nothing for this long is gone: the rest of the write is dropped


class PairEnd(mavutil.mavfile):
    """One end of a `pair()`. `port` is its socket (the attribute pymavlink's own links and our reader
    look at), never blocking: a read of nothing is b"", a write waits for room at most WRITE_WAIT_S."""

    def __init__(self, sock: socket.socket, name: str, source_system: int, source_component: int) -> None:
        self.port = sock
        sock.setblocking(False)
        mavutil.set_dialect(DIALECT)  # as `mavlink_connection(dialect=...)` does: mavfile's encoder is its
        super().__init__(sock.fileno(), name, source_system=source_system, source_component=source_component)
        self.mav.robust_parsing = True

    def recv(self, n: int | None = None) -> bytes:
        try:
            return self.port.recv(n or 4096)
        except BlockingIOError:
            return b""
        except OSError as e:
            if e.errno in (errno.ECONNRESET, errno.EPIPE, errno.EBADF):
                return b""  # the other end has closed: nothing more will come
            raise

    def write(self, buf: bytes) -> None:
        view, give_up = memoryview(bytes(buf)), time.monotonic() + WRITE_WAIT_S
        while view and time.monotonic() < give_up:
            try:
                view = view[self.port.send(view) :]
            except BlockingIOError:
                select.select([], [self.port], [], WRITE_WAIT_S)
            except OSError:
                return  # the other end has closed: as pymavlink's links, a lost write is not an error

    def close(self) -> None:
        self.port.close()


def pair() -> tuple[PairEnd, PairEnd]:
    """(the companion's end, the autopilot's end): the companion's sends as (1, 191) until the daemon
    sets its ids (`pair_factory`), the autopilot's as (1, 1)."""
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    return PairEnd(a, "pair:companion", 1, 191), PairEnd(b, "pair:autopilot", 1, 1)


LinkFactory = Callable[..., PairEnd]


def pair_factory(end: PairEnd) -> LinkFactory:
    """A `Daemon` link factory that hands over `end` (already made, as the peer holds the other), set up
    for the configured signing and source ids as `open_link` would."""

    def open_end(
        device: str, baud: int, system_id: int, component_id: int, signing: Signing | None = None
    ) -> PairEnd:
        end.mav.srcSystem, end.mav.srcComponent = system_id, component_id
        if signing is not None:
            setup_signing(end, signing)
        return end

    return open_end
