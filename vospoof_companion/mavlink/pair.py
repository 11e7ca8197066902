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
    """One end of a `pair()`, never blocking: a read of nothing is b"", a write waits for room at most
    WRITE_WAIT_S. `port` is its socket (the attribute pymavlink's own links and our reader select on)
    until the other end has gone; then None, and `fd` -1: a closed peer's socket is always readable, and
    selecting on it would spin the reader and the simulated autopilot at a full core."""

    def __init__(self, sock: socket.socket, name: str, source_system: int, source_component: int) -> None:
        self._sock = sock
        self.port: socket.socket | None = sock
        sock.setblocking(False)
        mavutil.set_dialect(DIALECT)  # as `mavlink_connection(dialect=...)` does: mavfile's encoder is its
        super().__init__(sock.fileno(), name, source_system=source_system, source_component=source_component)
        self.mav.robust_parsing = True

    def recv(self, n: int | None = None) -> bytes:
        if self.port is None:
            return b""
        try:
            data = self._sock.recv(n or 4096)
        except BlockingIOError:
            return b""
        except OSError as e:
            if e.errno not in (errno.ECONNRESET, errno.EPIPE, errno.EBADF):
                raise
            data = b""
        if not data:  # end of the stream: the other end has closed, nothing more will come
            self._gone()
        return data

    def write(self, buf: bytes) -> None:
        """All of `buf`, or, where the peer has read nothing for WRITE_WAIT_S, none of what is left and
        no more: the stream is ended (the peer sees its end), so that a frame cut short is the last one
        and never eats the next."""
        view, give_up = memoryview(bytes(buf)), time.monotonic() + WRITE_WAIT_S
        while view and self.port is not None:
            try:
                view = view[self._sock.send(view) :]
                continue
            except BlockingIOError:
                pass
            except OSError:
                self._gone()  # the other end has closed: as pymavlink's links, a lost write is not an error
                return
            left = give_up - time.monotonic()
            try:
                if left <= 0 or not select.select([], [self._sock], [], left)[1]:
                    self._sock.shutdown(socket.SHUT_WR)
                    self._gone()
            except (OSError, ValueError):  # closed under us
                self._gone()

    def _gone(self) -> None:
        self.port, self.fd = None, -1

    def close(self) -> None:
        self._gone()
        self._sock.close()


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
