"""An attacker on a signed link without the key (what `tests/test_signing_link.py` and
`benchmarks/robustness.py` measure): packets with the signed flag, a random signature (a random key's)
and a chosen timestamp, and the count of a signing autopilot's genuine messages a `require_signed`
reader takes after them, over real UDP on 127.0.0.1.

- "max": 256 packets from 1/1, one per link id, stamped 2^48 - 2 (pymavlink 2.4.50 as it is stores that
  timestamp before checking the signature: every later genuine message is refused as a replay);
- "ahead": 10 packets on the autopilot's own link id, 1 ms (100 ticks of 10 us) ahead of its stream.
"""

from __future__ import annotations

import asyncio
import os
import socket
from collections import Counter
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mavlink

from vospoof_companion.mavlink import DIALECT  # (MAVLINK20 before pymavlink)
from vospoof_companion.mavlink.connection import Reader, local_address, open_link
from vospoof_companion.mavlink.signing import Signing, signature_check

MAX_TIMESTAMP = 2**48 - 2
AHEAD_TICKS = 100  # 1 ms
BEFORE = 20  # genuine messages before the poison


def poison_packets(timestamp: int, link_ids: list[int], system: int = 1, component: int = 1) -> list[bytes]:
    """A HEARTBEAT from `system`/`component` per link id, signed with a random key, stamped `timestamp`."""
    packets = []
    for link_id in link_ids:
        mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        mav.signing.secret_key, mav.signing.sign_outgoing = os.urandom(32), True
        mav.signing.link_id, mav.signing.timestamp = link_id, timestamp
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )
        packets.append(bytes(hb.pack(mav)))
    return packets


def send_poison(port: int, packets: list[bytes]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for p in packets:
            s.sendto(p, ("127.0.0.1", port))


@dataclass(frozen=True)
class PoisonResult:
    sent: int  # genuine messages after the poison
    taken: int  # of those, how many the reader delivered
    rejected: Counter[str] = field(default_factory=Counter)  # the signature check's refusals

    @property
    def lost(self) -> int:
        return self.sent - self.taken


def genuine_after_poison(key: bytes, attack: str, n: int = 200) -> PoisonResult:
    """A signing pymavlink autopilot sends BEFORE ATTITUDE, the attacker its packets (`attack`: "max" or
    "ahead"), the autopilot `n` more, paced so that nothing is shed: what a `require_signed` reader took."""

    async def main() -> PoisonResult:
        link = open_link("udpin:127.0.0.1:0", signing=Signing(key, require_signed=True))
        address = local_address(link)
        assert address is not None
        port = address[1]
        got: list[int] = []
        reader = Reader(link, asyncio.get_running_loop(), lambda rx, m: got.append(m.time_boot_ms))
        reader.start()
        ap = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect=DIALECT
        )
        ap.setup_signing(key, sign_outgoing=True)

        async def send(first: int, count: int) -> None:
            for i in range(first, first + count):
                ap.mav.send(mavlink.MAVLink_attitude_message(i, 0, 0, 0, 0, 0, 0))
                if i % 20 == 0:
                    await asyncio.sleep(0.005)
            await asyncio.sleep(0.3)

        try:
            await send(0, BEFORE)
            if attack == "max":
                send_poison(port, poison_packets(MAX_TIMESTAMP, list(range(256))))
            else:
                s = ap.mav.signing
                send_poison(port, poison_packets(s.timestamp + AHEAD_TICKS, [s.link_id] * 10))
            await asyncio.sleep(0.2)
            await send(BEFORE, n)
        finally:
            reader.stop()
            link.close()
            ap.close()
        check = signature_check(link)
        rejected = Counter() if check is None else check.rejected
        return PoisonResult(n, sum(t >= BEFORE for t in got), rejected)

    return asyncio.run(main())
