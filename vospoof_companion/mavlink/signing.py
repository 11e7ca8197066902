"""MAVLink 2 signing: the key, and pymavlink's signing set up on a link.

Anyone who reaches an unsigned link can send the vehicle's telemetry, forge its ACKs or command it. With
a key shared with the autopilot (ArduPilot's SETUP_SIGNING, or MAVProxy's `signing setup`), everything the
daemon sends is signed, and with `require_signed` every unsigned message is refused by the parser
(counted as bad data) before the daemon sees it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Signing:
    key: bytes  # 32 bytes
    require_signed: bool


def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's `signing setup PASSPHRASE` and Mission Planner make: SHA-256 of the text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def setup_signing(conn: Any, s: Signing) -> None:
    """Sign what `conn` sends; refuse unsigned messages when `require_signed`, else accept them."""
    accept_unsigned = None if s.require_signed else (lambda mav, msg_id: True)
    conn.setup_signing(s.key, sign_outgoing=True, allow_unsigned_callback=accept_unsigned)
