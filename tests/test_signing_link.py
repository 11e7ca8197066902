"""MAVLink 2 signing under an attacker on the link who has not the key (loopback UDP only): packets
with the signed flag, a wrong signature and a timestamp far (or just) ahead of the autopilot's must not
make the daemon refuse the autopilot's genuine messages after them; they are counted and said."""

import threading
import time
from collections import Counter

import pytest
from pymavlink.dialects.v20 import all as mavlink
from vospoof_companion.daemon.ground_station import SigningRejects
from vospoof_companion.mavlink.connection import open_link
from vospoof_companion.mavlink.signing import (
    BAD_SIGNATURE,
    REPLAYED,
    Signing,
    key_from_passphrase,
    signature_check,
)
from vospoof_companion.sim.signing_attack import (
    MAX_TIMESTAMP,
    genuine_after_poison,
    poison_packets,
    send_poison,
)

from daemon_harness import run_daemon

KEY = key_from_passphrase("vospoof test key")


@pytest.mark.realtime
def test_poison_at_the_largest_timestamp_costs_no_genuine_message():
    """256 packets (every link id) at 2^48 - 2 with a random signature: before the fix the reader took
    none of the autopilot's next messages, for good."""
    r = genuine_after_poison(KEY, "max")
    assert r.lost == 0, r
    assert r.rejected == Counter({BAD_SIGNATURE: 256})


@pytest.mark.realtime
def test_wrong_key_packets_just_ahead_cost_no_genuine_message():
    """10 wrong-key packets 1 ms ahead of the autopilot's stream: before the fix ~100 genuine ones lost."""
    r = genuine_after_poison(KEY, "ahead")
    assert r.lost == 0, r
    assert r.rejected == Counter({BAD_SIGNATURE: 10})


def test_a_replayed_genuine_packet_is_still_refused():
    """The order changed, not the rule: a copy of a genuine packet (its timestamp not after its stream's)
    is refused and counted as replayed."""
    link = open_link("udpin:127.0.0.1:0", signing=Signing(KEY, require_signed=True))
    try:
        tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        tx.signing.secret_key, tx.signing.sign_outgoing = KEY, True
        tx.signing.timestamp = link.mav.signing.timestamp + 1
        packet = bytes(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(tx))
        kinds = [m.get_type() for m in link.mav.parse_buffer(packet + packet) or []]
        assert kinds == ["ATTITUDE", "BAD_DATA"]
        assert link.mav.check_signature.rejected == Counter({REPLAYED: 1})
    finally:
        link.close()


def test_refusals_are_said_at_once_then_at_most_every_minute():
    report = SigningRejects(every_s=60.0)
    assert report.line(0.0, Counter()) is None
    first = report.line(1.0, Counter({BAD_SIGNATURE: 256}))
    assert first is not None and "256 signed packets refused" in first.text and BAD_SIGNATURE in first.text
    assert report.line(2.0, Counter({BAD_SIGNATURE: 256})) is None  # nothing new
    assert report.line(30.0, Counter({BAD_SIGNATURE: 300})) is None  # new, but within the minute
    later = report.line(61.5, Counter({BAD_SIGNATURE: 300, REPLAYED: 2}))
    assert later is not None and "46 signed packets refused" in later.text, later


@pytest.mark.realtime
def test_a_require_signed_daemon_keeps_its_autopilot_through_the_poison(short_clean, tmp_path):
    """The daemon with `require_signed`, the SimAutopilot signing, and an intruder poisoning every link id
    of 1/1 at 2^48 - 2 a few seconds in: the daemon keeps taking the autopilot's telemetry, judges, and
    the ground station is told how many signed packets were refused."""

    def intruder(port: int, stop: threading.Event) -> None:
        if not stop.wait(2.5):
            send_poison(port, poison_packets(MAX_TIMESTAMP, list(range(256))))

    t0 = time.time()
    run = run_daemon(
        short_clean,
        tmp_path,
        cfg={"mavlink.signing_passphrase": "vospoof test key", "mavlink.require_signed": True},
        peer_kw={"signing_key": KEY},
        intruder=intruder,
    )
    texts = [t for _, t in run.seen_statustexts]
    said = [t for t in texts if "signed packets refused on the link" in t]
    assert len(said) == 1, texts  # once (the burst may straddle a check: the count is of those seen)
    check = signature_check(run.daemon._link)
    assert check is not None and check.rejected == Counter({BAD_SIGNATURE: 256})
    assert not any("link lost" in t for t in texts)
    assert run.stats.windows > 0 and run.stats.declared == 0
    # the autopilot's HEARTBEATs (1 Hz at 4x: 4 a second) kept coming after the poison
    assert run.stats.received["HEARTBEAT"] >= 4 * (short_clean.duration_s / 4 - 1), run.stats.received
    assert time.time() - t0 < 60
