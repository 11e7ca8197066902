"""The seam around pymavlink: a small `Link` protocol, the real connection factory, and one reader
thread that owns the link and hands every message to asyncio (no `recv_match(type=...)` waits, which
silently drop every other message).

Connection strings are pymavlink's: `udpin:HOST:PORT` and `udp:HOST:PORT` listen (and reply to whoever
sent last), `udpout:HOST:PORT` sends, `tcp:HOST:PORT` connects, `tcpin:HOST:PORT` listens, and a serial
device is `/dev/ttyAMA0,921600` (or `/dev/ttyAMA0` with `--baud`).
"""

from __future__ import annotations

import asyncio
import errno
import logging
import select
import socket
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any, Protocol

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mavlink

from vospoof_companion.mavlink import DIALECT  # (MAVLINK20 before pymavlink)
from vospoof_companion.mavlink.signing import Signing, setup_signing

log = logging.getLogger(__name__)


UDP_RECEIVE_BUFFER = 4 << 20


class Link(Protocol):
    """What the daemon needs of a MAVLink connection."""

    mav: Any  # the encoder (srcSystem/srcComponent, *_encode, send) and the parser (parse_buffer)

    def recv(self, n: int | None = ...) -> Any: ...

    def close(self) -> None: ...


def open_link(
    device: str,
    baud: int = 921600,
    system_id: int = 1,
    component_id: int = 191,
    signing: Signing | None = None,
) -> Link:
    """Open a pymavlink connection; OSError/ValueError become a ConnectionError naming the device."""
    if not device:
        raise ConnectionError("no connection string: give --connect or mavlink.connect")
    try:
        conn = mavutil.mavlink_connection(
            device,
            baud=baud,
            source_system=system_id,
            source_component=component_id,
            dialect=DIALECT,
            autoreconnect=True,
            robust_parsing=True,
        )
    except OSError as e:
        raise ConnectionError(_port_error(device, e)) from e
    except ValueError as e:
        raise ConnectionError(f"{device}: {e}") from e
    if isinstance(conn, mavutil.mavudp) and conn.udp_server:
        _bind_exclusively(conn, device)
        conn.__class__ = UdpServer
    conn.mav.robust_parsing = True
    if signing is not None:
        setup_signing(conn, signing)
    if isinstance(conn, mavutil.mavudp):  # room for a burst while the reader is busy (capped by rmem_max)
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER)
    return conn


class UdpServer(mavutil.mavudp):
    """pymavlink's `udpin` link, whose `write` loops over the set of peers while the reader thread's
    `recv` adds each new sender to it: on a loaded CPU a send raised "Set changed size during iteration"
    and the STATUSTEXT it carried was lost (an impostor's first packet arrived mid-send). The same rule
    (every peer heard within `timeout`, always at least one), over a copy of the set."""

    def write(self, buf: bytes) -> None:
        now = time.time()
        peers = list(self.clients)  # one copy under the GIL, safe against the reader's add()
        stale: set[Any] = set()
        try:
            for address in peers:
                alive = self.clients_last_alive.get(address, now)  # added, its time not yet stored
                if len(peers) == 1 or self.timeout <= 0 or alive + self.timeout > now:
                    self.port.sendto(buf, address)
                elif len(stale) < len(peers) - 1:
                    stale.add(address)
                    self.clients_last_alive.pop(address, None)
        except OSError:
            pass  # as pymavlink: a datagram that cannot go is not an error of the link
        self.clients -= stale


def _bind_exclusively(conn: Any, device: str) -> None:
    """pymavlink's `udpin` binds with SO_REUSEADDR, and Linux then delivers each datagram to the newest
    socket on the port: another process (`check` beside the service, any local user) binding it too
    would take every message. The socket is bound again without it, so that a second bind fails."""
    address = conn.port.getsockname()
    conn.port.close()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(address)
    except OSError as e:
        sock.close()
        raise ConnectionError(_port_error(device, e)) from e
    sock.setblocking(False)
    conn.port, conn.fd = sock, sock.fileno()


def _port_error(device: str, e: OSError) -> str:
    if e.errno != errno.EADDRINUSE:
        return f"{device}: {e}"
    return (
        f"{device}: the port is held by another process, the vospoof-companion service if it runs "
        "(`systemctl stop vospoof-companion` first): it is bound exclusively, so that nothing else on "
        f"this computer takes its messages ({e.strerror})"
    )


def local_address(link: Any) -> tuple[str, int] | None:
    """The address a socket link is bound to (`udpin:127.0.0.1:0` or `tcpin:...:0` bind a free port:
    this is the port they got); None for a serial port, or a link not yet connected."""
    sock = getattr(link, "listen", None)  # tcpin's listening socket (`port` is the accepted one)
    if not isinstance(sock, socket.socket):
        sock = getattr(link, "port", None)
    if not isinstance(sock, socket.socket) or sock.family not in (socket.AF_INET, socket.AF_INET6):
        return None  # a serial port, an in-process pair (`pair.py`)
    try:
        host, port = sock.getsockname()[:2]
    except OSError:
        return None
    return str(host), int(port)


@dataclass
class LinkStats:
    """What the reader saw; counters are per known message type only (never per unknown id)."""

    bad_data: int = 0  # BAD_DATA: corrupt bytes, bad CRCs
    unknown: int = 0  # frames of message ids this dialect does not know (their CRC cannot be checked)
    received: int = 0
    # frames of ids nobody reads (`Reader.keep`): not delivered, where possible not decoded (a datagram
    # skipped by its header is counted here even if its CRC is bad or its id unknown: it is not checked)
    ignored: int = 0
    shed: Counter[str] = field(default_factory=Counter)  # telemetry dropped, oldest first, under a flood


class Reader:
    """One thread reads the link and hands every known message to the asyncio loop as
    `deliver(rx_time, msg)`, `rx_time` being the wall clock at reception.

    - Each UDP datagram is parsed on its own (the parser is reset at every datagram), so junk in one
      datagram never eats a valid frame in the next; TCP and serial are parsed as the streams they are.
    - Messages go through pymavlink's parser only, never its `recv_msg`/`post_message`, whose per-system
      and per-type dictionaries grow with every new (forged) message id and source.
    - Between the thread and the loop each message type has a bounded queue: a flood sheds the oldest
      messages of the flooding type (counted in `stats.shed`), HEARTBEAT and COMMAND_ACK have room for
      thousands; the loop takes them in arrival order in slices of `slice_s`, so its own tasks (the
      1 Hz HEARTBEAT) run whatever comes in.
    - `keep`, when given, are the message ids the loop reads; the others are counted (`stats.ignored`)
      and go no further. An autopilot streams telemetry nobody here reads (ArduPilot's EKF_STATUS_REPORT
      and LOCAL_POSITION_NED beside each GLOBAL_POSITION_INT: 20 of the 48 messages a second of the
      simulated flight), and each one decoded and handed to the loop cost both threads their Python. A
      datagram that is one such frame is not even decoded (its id read from the header), unless the link
      is signed: then its signature is checked, and a forged one counted, as for any other.
    """

    PRIORITY = frozenset({"HEARTBEAT", "COMMAND_ACK"})

    def __init__(
        self,
        link: Link,
        loop: asyncio.AbstractEventLoop,
        deliver: Callable[[float, Any], None],
        clock: Callable[[], float] = time.time,
        per_type: int = 256,
        slice_s: float = 0.02,
        keep: Collection[int] | None = None,
    ) -> None:
        self.link = link
        self.keep = None if keep is None else frozenset(keep)
        self.loop = loop
        self.deliver = deliver
        self.clock = clock
        self.stats = LinkStats()
        self.per_type, self.slice_s = per_type, slice_s
        self.datagrams = isinstance(link, (mavutil.mavudp, mavutil.mavmcast))
        self._queues: dict[str, deque[tuple[int, float, Any]]] = {}
        self._lock = threading.Lock()
        self._seq = 0
        self._scheduled = False
        self._pending: deque[tuple[int, float, Any]] = deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-reader", daemon=True)

    @property
    def bad_data(self) -> int:
        return self.stats.bad_data

    def start(self) -> None:
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    # -- the reader thread ----------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._read()
            except (OSError, ValueError) as e:  # a serial device unplugged, a socket error
                log.warning("MAVLink link read failed: %s; retrying", e)
                self._stop.wait(1.0)
                continue
            if not data:
                continue
            rx = self.clock()
            if self._skippable(data):
                self.stats.ignored += 1
                continue
            for msg in self._parse(data):
                self._offer(rx, msg)

    def _read(self) -> bytes:
        fd = _fileno(self.link)
        if fd is not None:
            ready, _, _ = select.select([fd], [], [], 0.2)
            if not ready:
                return b""
        else:
            self._stop.wait(0.01)
        data = self.link.recv() if self.datagrams else self.link.recv(4096)
        if self.datagrams:
            _bound_clients(self.link)
        return bytes(data) if data else b""

    def _parse(self, data: bytes) -> list[Any]:
        mav = self.link.mav
        if self.datagrams:  # a datagram is a unit: nothing carries over from the previous one
            mav.buf, mav.buf_index = bytearray(), 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
            mav.have_prefix_error = False
        try:
            return mav.parse_buffer(data) or []
        except mavlink.MAVError:
            self.stats.bad_data += 1
            return []

    def _skippable(self, data: bytes) -> bool:
        """A datagram that is exactly one frame of an id nobody reads, on an unsigned link: not decoded."""
        if self.keep is None or not self.datagrams or getattr(self.link.mav.signing, "secret_key", None):
            return False
        msg_id = single_frame_id(data)
        return msg_id is not None and msg_id not in self.keep

    def _offer(self, rx: float, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.stats.bad_data += 1
            return
        msg_id = msg.get_msgId()
        if msg_id < 0 or kind.startswith("UNKNOWN"):
            self.stats.unknown += 1
            return
        if self.keep is not None and msg_id not in self.keep:
            self.stats.ignored += 1
            return
        self.stats.received += 1
        with self._lock:
            q = self._queues.get(kind)
            if q is None:
                q = self._queues[kind] = deque(maxlen=self.per_type * (16 if kind in self.PRIORITY else 1))
            if len(q) == q.maxlen:
                self.stats.shed[kind] += 1
            self._seq += 1
            q.append((self._seq, rx, msg))
            if self._scheduled:
                return
            self._scheduled = True
        try:
            self.loop.call_soon_threadsafe(self._drain)
        except RuntimeError:  # the loop has closed: we are shutting down
            self._stop.set()

    # -- on the loop --------------------------------------------------------------------------------

    def _drain(self) -> None:
        """Deliver in arrival order for at most `slice_s`, then let the loop's other tasks run."""
        if not self._pending:
            with self._lock:
                items = [i for q in self._queues.values() for i in q]
                for q in self._queues.values():
                    q.clear()
                self._scheduled = False
            items.sort(key=lambda i: i[0])
            self._pending.extend(items)
        end = time.monotonic() + self.slice_s
        while self._pending and time.monotonic() < end:
            _, rx, msg = self._pending.popleft()
            self.deliver(rx, msg)
        if self._pending:
            self.loop.call_soon(self._drain)
        else:
            with self._lock:
                more = any(self._queues.values()) and not self._scheduled
                if more:
                    self._scheduled = True
            if more:
                self.loop.call_soon(self._drain)


def single_frame_id(data: bytes) -> int | None:
    """The message id of a datagram that is exactly one MAVLink 1 or 2 frame by its header's length
    (its CRC unchecked); None for anything else (several frames, junk, a torn frame)."""
    if len(data) < 8:
        return None
    if data[0] == mavlink.PROTOCOL_MARKER_V2 and len(data) >= 12:
        signed = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if data[2] & mavlink.MAVLINK_IFLAG_SIGNED else 0
        whole = len(data) == mavlink.HEADER_LEN_V2 + data[1] + 2 + signed
        return data[7] | data[8] << 8 | data[9] << 16 if whole else None
    if data[0] == mavlink.PROTOCOL_MARKER_V1:
        return data[5] if len(data) == mavlink.HEADER_LEN_V1 + data[1] + 2 else None
    return None


MAX_UDP_CLIENTS = 4  # pymavlink's udpin replies to every address it ever heard; we keep the newest few


def _bound_clients(link: Any) -> None:
    clients = getattr(link, "clients", None)
    if clients is None or len(clients) <= MAX_UDP_CLIENTS:
        return
    alive = getattr(link, "clients_last_alive", {})
    newest = sorted(clients, key=lambda a: alive.get(a, 0.0), reverse=True)[:MAX_UDP_CLIENTS]
    for a in set(clients) - set(newest):
        clients.discard(a)
        alive.pop(a, None)


def _fileno(link: Any) -> int | None:
    port = getattr(link, "port", None)
    try:
        return int(port.fileno()) if port is not None and hasattr(port, "fileno") else None
    except (OSError, ValueError):  # a closed socket, a TCP link between reconnects
        return None
