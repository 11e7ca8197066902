"""The link reader over real UDP sockets on 127.0.0.1: junk between datagrams, frames of unknown ids,
and a flood that must not starve the loop or lose the autopilot's HEARTBEATs and ACKs."""

import asyncio
import itertools
import os
import socket
import struct
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.mavlink.connection import (
    Reader,
    UdpServer,
    local_address,
    open_link,
    single_frame_id,
)
from vospoof_companion.mavlink.signing import Signing


def gps(mav, i: int) -> bytes:
    m = mavlink.MAVLink_gps_raw_int_message(
        i * 200_000, 3, -353_632_620, 1_491_652_370, 584_000, 70, 120, 0, 0, 14
    )
    return bytes(m.pack(mav))


def unknown_frame(msgid: int, seq: int) -> bytes:
    """A MAVLink 2 frame of an id no dialect has: pymavlink cannot check its CRC."""
    payload = os.urandom(8)
    header = struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, seq & 255, 1, 1) + msgid.to_bytes(3, "little")
    return header + payload + b"\x00\x00"


def collect(send, seconds: float, tick=None, keep=None, signing=None, decoded=None):
    """Run a Reader on udpin:127.0.0.1 (port 0: a free port) while `send(port)` runs on a thread;
    returns (reader, messages). `decoded`, a list, gets the type of every frame pymavlink decodes."""
    got: list = []

    async def main() -> Reader:
        link = open_link("udpin:127.0.0.1:0", system_id=1, component_id=191, signing=signing)
        if decoded is not None:
            decode = link.mav.decode
            link.mav.decode = lambda buf: decoded.append(m := decode(buf)) or m
        address = local_address(link)
        assert address is not None
        reader = Reader(link, asyncio.get_running_loop(), lambda rx, m: got.append(m), keep=keep)
        reader.start()
        t = threading.Thread(target=send, args=(address[1],), daemon=True)
        t.start()
        ticker = asyncio.create_task(tick()) if tick else None
        await asyncio.sleep(seconds)
        t.join(timeout=5)
        await asyncio.sleep(0.5)
        if ticker:
            ticker.cancel()
        reader.stop()
        link.close()
        return reader

    return asyncio.run(main()), got


@pytest.mark.realtime
def test_junk_between_datagrams_never_eats_a_frame():
    """Each datagram is parsed on its own: 2000 GPS frames, each after a datagram of random bytes and
    one after a truncated half frame, all arrive."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def send(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(2000):
                s.sendto(os.urandom(37), ("127.0.0.1", port))
                s.sendto(gps(mav, i)[:20] if i % 2 else os.urandom(5), ("127.0.0.1", port))
                s.sendto(gps(mav, i), ("127.0.0.1", port))
                if i % 20 == 0:
                    time.sleep(0.005)  # a radio's pace: what is measured is the parser, not the kernel

    reader, got = collect(send, 3.0)
    fixes = [m for m in got if m.get_type() == "GPS_RAW_INT"]
    assert len(fixes) >= 0.99 * 2000, len(fixes)
    assert reader.stats.bad_data > 2000


@pytest.mark.realtime
def test_unknown_ids_are_counted_in_one_bucket_and_grow_nothing():

    def send(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(20_000):
                s.sendto(unknown_frame(100_000 + i, i), ("127.0.0.1", port))
                if i % 100 == 0:
                    time.sleep(0.002)

    reader, got = collect(send, 3.0)
    assert got == [] and reader.stats.unknown > 10_000
    assert len(reader._queues) == 0  # per-type state only for known types
    assert len(reader.link.sysid_state) <= 1  # pymavlink's per-system, per-type dictionaries untouched


@pytest.mark.realtime
def test_a_flood_sheds_its_own_oldest_and_keeps_the_loop_and_the_autopilot():
    """12 000 ATTITUDE in about 6 s, twice what the loop can take at 1 ms each, with the autopilot's
    HEARTBEATs and a COMMAND_ACK among them: the loop keeps ticking, every HEARTBEAT and the ACK arrive,
    the shed ATTITUDEs are counted. The flood is well within what the reader thread drains from the
    socket, even on a core shared with the rest of the suite: what is shed is the reader's own choice,
    never the kernel's (a full socket buffer drops whatever comes, HEARTBEATs too)."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    attitude = bytes(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(mav))
    heartbeat = bytes(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mav))
    ack = bytes(mavlink.MAVLink_command_ack_message(176, 0, 0, 0, 1, 191).pack(mav))
    ticks: list[float] = []

    def send(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            for i in range(12_000):  # ~2000 a second, 20 times the vehicle's ATTITUDE rate
                s.sendto(attitude, ("127.0.0.1", port))
                if i % 300 == 0:
                    s.sendto(heartbeat, ("127.0.0.1", port))
                if i == 6_000:
                    s.sendto(ack, ("127.0.0.1", port))
                if i % 2 == 0:
                    time.sleep(0.001)

    async def tick() -> None:
        while True:
            ticks.append(time.monotonic())
            await asyncio.sleep(0.05)

    # a slow consumer: every message costs the loop 1 ms, as pipeline work would
    def slow(*_: object) -> None:
        time.sleep(0.001)

    got_kinds: list[str] = []

    async def main() -> Reader:
        link = open_link("udpin:127.0.0.1:0", system_id=1, component_id=191)
        address = local_address(link)
        assert address is not None
        loop = asyncio.get_running_loop()

        def deliver(rx: float, m) -> None:
            got_kinds.append(m.get_type())
            slow()

        reader = Reader(link, loop, deliver)
        reader.start()
        t = threading.Thread(target=send, args=(address[1],), daemon=True)
        t.start()
        ticker = asyncio.create_task(tick())
        await asyncio.to_thread(t.join, 30.0)  # the whole flood sent (about 6 s)
        await asyncio.sleep(1.0)  # what the reader kept, delivered
        ticker.cancel()
        reader.stop()
        link.close()
        return reader

    reader = asyncio.run(main())
    gaps = [b - a for a, b in itertools.pairwise(ticks)]
    assert max(gaps) < 0.5, max(gaps)
    assert got_kinds.count("HEARTBEAT") == 40 and got_kinds.count("COMMAND_ACK") == 1
    assert reader.stats.shed["HEARTBEAT"] == 0 and reader.stats.shed["COMMAND_ACK"] == 0
    received = got_kinds.count("ATTITUDE")
    assert reader.stats.shed["ATTITUDE"] > 0 and received + reader.stats.shed["ATTITUDE"] <= 12_000


def test_a_send_while_the_reader_hears_a_new_peer_goes_out_whole():
    """pymavlink's `udpin` sends to every peer it has heard, looping over the set that its `recv` adds
    to from the reader thread: a new peer's first packet arriving mid-send raised "Set changed size
    during iteration" and lost the message (a STATUSTEXT, on a loaded CPU). Here a thread adds peers
    as fast as it can while sends go to all of them."""
    link = open_link("udpin:127.0.0.1:0", system_id=1, component_id=191)
    assert isinstance(link, UdpServer)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:  # every peer is this one socket's port
        sink.bind(("127.0.0.1", 0))
        port = sink.getsockname()[1]
        stop = threading.Event()

        def hear_peers() -> None:
            for i in range(3000):  # each a distinct (host, port) on loopback, nobody listening there
                if stop.is_set():
                    return
                link.clients.add((f"127.0.0.{2 + i % 250}", 20000 + i // 250))
                time.sleep(0)  # let a send run between two peers

        t = threading.Thread(target=hear_peers, daemon=True)
        link.clients.add(("127.0.0.1", port))
        t.start()
        try:
            while t.is_alive():
                link.write(b"\xfd" * 20)  # raised RuntimeError with pymavlink's own write
        finally:
            stop.set()
            t.join(10.0)
            link.close()
        sink.settimeout(1.0)
        assert sink.recv(100) == b"\xfd" * 20  # the first peer had every send


def test_single_frame_id_is_read_from_a_whole_frame_only():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v2 = gps(mav, 1)
    assert single_frame_id(v2) == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
    v1 = bytes(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mav, force_mavlink1=True))
    assert v1[0] == 0xFE and single_frame_id(v1) == mavlink.MAVLINK_MSG_ID_HEARTBEAT
    signed = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    signed.signing.secret_key, signed.signing.sign_outgoing = b"k" * 32, True
    assert single_frame_id(bytes(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(signed))) == 30
    # two frames, a torn one, junk: not one whole frame
    assert single_frame_id(v2 + v2) is None and single_frame_id(v2[:-1]) is None
    assert single_frame_id(b"\x00" * 40) is None and single_frame_id(b"") is None


@pytest.mark.realtime
def test_ids_nobody_reads_are_counted_and_go_no_further():
    """The reader told which ids the loop reads (`keep`): a datagram that is one frame of another id
    is not even decoded, one among other frames is decoded but not delivered; both are counted."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    attitude = bytes(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(mav))
    local = bytes(mavlink.MAVLink_local_position_ned_message(1, 0, 0, 0, 0, 0, 0).pack(mav))
    decoded: list = []

    def send(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(50):
                s.sendto(local, ("127.0.0.1", port))
                s.sendto(attitude, ("127.0.0.1", port))
                time.sleep(0.002)
            s.sendto(attitude + local, ("127.0.0.1", port))

    keep = {mavlink.MAVLINK_MSG_ID_ATTITUDE}
    reader, got = collect(send, 0.5, keep=keep, decoded=decoded)
    assert [m.get_type() for m in got] == ["ATTITUDE"] * 51
    assert reader.stats.ignored == 51 and reader.stats.received == 51
    assert sorted(m.get_type() for m in decoded) == ["ATTITUDE"] * 51 + ["LOCAL_POSITION_NED"]


@pytest.mark.realtime
def test_on_a_signed_link_every_frame_is_checked():
    """Signed: a frame of an id nobody reads is still decoded, so that an unsigned or forged one is
    refused and counted like any other (`Daemon._check_signing` says how many)."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    local = bytes(mavlink.MAVLink_local_position_ned_message(1, 0, 0, 0, 0, 0, 0).pack(mav))

    def send(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(20):
                s.sendto(local, ("127.0.0.1", port))
                time.sleep(0.002)

    signing = Signing(b"k" * 32, require_signed=True)
    reader, got = collect(send, 0.5, keep={mavlink.MAVLINK_MSG_ID_ATTITUDE}, signing=signing)
    assert got == [] and reader.stats.bad_data == 20 and reader.stats.ignored == 0
