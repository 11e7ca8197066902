"""The link's UDP port is the daemon's alone: pymavlink's `udpin` binds with SO_REUSEADDR, and Linux then
delivers each datagram to the newest socket on the port, so `check` beside the service (or any local
user) took every message. Two sockets on 127.0.0.1."""

import socket

import pytest
from vospoof_companion.check.checks import link_lines
from vospoof_companion.check.report import Report
from vospoof_companion.check.session import _listen
from vospoof_companion.config import load_config
from vospoof_companion.config.build import settings
from vospoof_companion.mavlink.connection import local_address, open_link


def held_port():
    link = open_link("udpin:127.0.0.1:0")
    address = local_address(link)
    assert address is not None
    return link, address[1]


@pytest.mark.parametrize("option", [socket.SO_REUSEADDR, socket.SO_REUSEPORT])
def test_no_other_socket_can_bind_the_links_port(option):
    link, port = held_port()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as thief:
            thief.setsockopt(socket.SOL_SOCKET, option, 1)
            with pytest.raises(OSError, match="in use"):
                thief.bind(("127.0.0.1", port))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:  # the messages still reach it
            sender.sendto(b"\xfd", ("127.0.0.1", port))
            assert link.port.recvfrom(16)[0] == b"\xfd"
    finally:
        link.close()


def test_a_second_link_on_the_port_is_a_clear_error():
    link, port = held_port()
    try:
        with pytest.raises(ConnectionError, match=rf"udpin:127.0.0.1:{port}: the port is held by another"):
            open_link(f"udpin:127.0.0.1:{port}")
    finally:
        link.close()


def test_the_link_does_not_join_a_port_another_process_shares():
    """A process that bound the port as pymavlink does (SO_REUSEADDR): the link refuses to share it."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        other.bind(("127.0.0.1", 0))
        port = other.getsockname()[1]
        with pytest.raises(ConnectionError, match="held by another process"):
            open_link(f"udpin:127.0.0.1:{port}")


def test_check_beside_the_service_says_the_port_is_held_instead_of_taking_it(tmp_path):
    link, port = held_port()  # the service
    try:
        s = settings(load_config(None, {"mavlink.connect": f"udpin:127.0.0.1:{port}"}), "test")
        rec = _listen(s, tmp_path / "check.tlog", deadline=0.0, clock=lambda: 0.0)
        r = Report()
        link_lines(r, s, rec, 1.0)
        line = r.line("link.heartbeat")
        assert line.status == "fail" and "held by another process" in line.text
        assert "vospoof-companion service" in line.text and str(port) in line.text
    finally:
        link.close()
