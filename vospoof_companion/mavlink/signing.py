"""MAVLink 2 signing: the key, and pymavlink's signing set up on a link.

Anyone who reaches an unsigned link can send the vehicle's telemetry, forge its ACKs or command it. With
a key shared with the autopilot (ArduPilot's SETUP_SIGNING, or MAVProxy's `signing setup`), everything the
daemon sends is signed, and with `require_signed` every unsigned message is refused by the parser
(counted as bad data) before the daemon sees it.

pymavlink (2.4.50) stores a stream's timestamp before it checks the signature, so anyone on the link,
without the key, could move a stream's timestamp to 2^48 - 2 and have every genuine message after it
refused as a replay, for good (256 packets cover every link id). `CheckedSignature` replaces its check:
the signature first, and only a message that carries it advances its stream's timestamp (per link id,
system, component); every refusal is counted by why.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

NEW_STREAM_BEHIND = 6000 * 1000  # 60 s in 10 us units: how far behind ours a new stream may start
BAD_SIGNATURE = "bad signature"
REPLAYED = "timestamp not after its stream's (replayed)"
STALE_STREAM = "new stream more than 60 s behind"


@dataclass(frozen=True)
class Signing:
    key: bytes  # 32 bytes
    require_signed: bool


def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's `signing setup PASSPHRASE` and Mission Planner make: SHA-256 of the text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


@dataclass
class CheckedSignature:
    """pymavlink's `MAVLink.check_signature`, in the safe order: a stream's timestamp moves only on a
    message signed with our key. Installed on a parser as `mav.check_signature` (`setup_signing`)."""

    mav: Any  # the parser whose `signing` state (key, stream timestamps, our timestamp) this reads
    rejected: Counter[str] = field(default_factory=Counter)

    @property
    def total(self) -> int:
        return sum(self.rejected.values())

    def __call__(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        signing = self.mav.signing
        link_id = msgbuf[-13]
        tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            self.rejected[BAD_SIGNATURE] += 1
            return False
        stream = (link_id, src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            self.rejected[REPLAYED] += 1
            return False
        if last is None and timestamp + NEW_STREAM_BEHIND < signing.timestamp:
            self.rejected[STALE_STREAM] += 1
            return False
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)  # what we next sign with, as pymavlink
        return True


def setup_signing(conn: Any, s: Signing) -> CheckedSignature:
    """Sign what `conn` sends; refuse unsigned messages when `require_signed`, else accept them. Signed
    messages are checked by `CheckedSignature` (returned: its counts of what it refused)."""
    accept_unsigned = None if s.require_signed else (lambda mav, msg_id: True)
    conn.setup_signing(s.key, sign_outgoing=True, allow_unsigned_callback=accept_unsigned)
    check = CheckedSignature(conn.mav)
    conn.mav.check_signature = check
    return check


def signature_check(link: Any) -> CheckedSignature | None:
    """The signature check installed on `link`'s parser, or None (no signing)."""
    check = getattr(getattr(link, "mav", None), "check_signature", None)
    return check if isinstance(check, CheckedSignature) else None
