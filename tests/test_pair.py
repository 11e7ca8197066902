"""The in-process MAVLink pair (`mavlink/pair.py`): what one end sends the other parses, signed as a real
link is, and a closed peer is the end of the data, not an error."""

import select

from pymavlink.dialects.v20 import all as mav
from vospoof_companion.mavlink import pair as pair_module
from vospoof_companion.mavlink.connection import local_address
from vospoof_companion.mavlink.pair import pair, pair_factory
from vospoof_companion.mavlink.signing import Signing


def received(end, wait_s=1.0):
    """Every message `end` has by `wait_s` after the first byte (bounded)."""
    out: list = []
    while select.select([end.port], [], [], wait_s)[0]:
        data = end.recv()
        if not data:
            break
        out += end.mav.parse_buffer(data) or []
        wait_s = 0.05
    return out


def test_each_end_parses_what_the_other_sends_as_its_ids():
    companion, autopilot = pair()
    try:
        factory = pair_factory(companion)
        link = factory("pair", 0, 7, 191)
        assert link is companion and local_address(link) is None
        link.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        autopilot.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        (hb,) = received(autopilot)
        assert (hb.get_type(), hb.get_srcSystem(), hb.get_srcComponent()) == ("HEARTBEAT", 7, 191)
        (back,) = received(companion)
        assert (back.type, back.get_srcSystem(), back.get_srcComponent()) == (mav.MAV_TYPE_QUADROTOR, 1, 1)
    finally:
        companion.close()
        autopilot.close()


def test_the_companion_end_is_signed_as_configured():
    key = bytes(range(32))
    companion, autopilot = pair()
    try:
        link = pair_factory(companion)("pair", 0, 1, 191, signing=Signing(key, require_signed=True))
        autopilot.mav.statustext_send(mav.MAV_SEVERITY_INFO, b"unsigned")  # refused by the companion
        assert [m.get_type() for m in received(companion)] == ["BAD_DATA"]
        autopilot.setup_signing(key, sign_outgoing=True)  # a locked-down autopilot: checks what it gets
        link.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        (hb,) = received(autopilot)
        assert hb.get_type() == "HEARTBEAT" and hb.get_signed()
    finally:
        companion.close()
        autopilot.close()


def test_a_closed_peer_ends_the_data_and_a_write_to_it_is_dropped():
    """...and the end is no longer selected on: a closed peer's socket is always readable, which spun
    the daemon's reader and the simulated autopilot at a full core."""
    companion, autopilot = pair()
    autopilot.close()
    companion.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert companion.recv() == b""
    assert companion.port is None and companion.fd == -1 and local_address(companion) is None
    companion.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    companion.close()


def test_a_peer_that_reads_nothing_ends_the_stream_instead_of_tearing_a_frame(monkeypatch):
    monkeypatch.setattr(pair_module, "WRITE_WAIT_S", 0.05)
    companion, autopilot = pair()
    try:
        text = b"x" * 50
        for _ in range(100_000):  # bounded: the buffer fills within a few thousand
            autopilot.mav.statustext_send(mav.MAV_SEVERITY_INFO, text)
            if autopilot.port is None:
                break
        assert autopilot.port is None  # gave up on a full buffer, and said so by ending the stream
        messages: list = []
        while data := companion.recv():
            messages += companion.mav.parse_buffer(data) or []
        assert messages and all(m.get_type() == "STATUSTEXT" for m in messages)  # whole frames only
        assert companion.port is None  # the end of the stream reached
    finally:
        companion.close()
        autopilot.close()
