"""Commands to the autopilot: COMMAND_LONG, waiting for its COMMAND_ACK, one table for MAV_RESULT.

No ACK within `ack_timeout_s`: send again with `confirmation` incremented (MAVLink's rule for
retransmissions), up to `retries` times. IN_PROGRESS: keep waiting, longer. ACCEPTED: done. DENIED,
FAILED, UNSUPPORTED, TEMPORARILY_REJECTED, CANCELLED: final, never retried (the autopilot said no).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vospoof_companion.mavlink.messages import MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS


def result_name(code: int) -> str:
    """MAV_RESULT's name without its prefix (ACCEPTED, DENIED, ...), from pymavlink's enum table."""
    entry = mavlink.enums["MAV_RESULT"].get(code)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"RESULT_{code}"


@dataclass(frozen=True)
class CommandResult:
    command: int
    ok: bool
    result: str  # a MAV_RESULT name, or "NO_ACK"
    attempts: int


class AckWaiter:
    """Routes COMMAND_ACKs (fed by the link's dispatcher) to whoever waits for that command."""

    def __init__(self) -> None:
        self._queues: dict[int, asyncio.Queue[Any]] = {}

    def feed(self, msg: Any) -> None:
        q = self._queues.get(int(msg.command))
        if q is not None:
            q.put_nowait(msg)

    def open(self, command: int) -> asyncio.Queue[Any]:
        q: asyncio.Queue[Any] = asyncio.Queue()
        self._queues[command] = q
        return q

    def close(self, command: int) -> None:
        self._queues.pop(command, None)


async def command_long(
    send: Callable[[Any], None],
    mav: Any,
    acks: AckWaiter,
    target_system: int,
    target_component: int,
    command: int,
    params: Sequence[float],
    ack_timeout_s: float = 1.0,
    retries: int = 3,
    in_progress_timeout_s: float = 5.0,
) -> CommandResult:
    p = list(params) + [0.0] * (7 - len(params))
    q = acks.open(command)
    try:
        for attempt in range(retries + 1):
            send(mav.command_long_encode(target_system, target_component, command, attempt, *p))
            timeout = ack_timeout_s
            while True:
                try:
                    ack = await asyncio.wait_for(q.get(), timeout)
                except asyncio.TimeoutError:
                    break  # resend
                code = int(ack.result)
                if code == MAV_RESULT_IN_PROGRESS:  # the autopilot is working on it
                    timeout = in_progress_timeout_s
                    continue
                return CommandResult(command, code == MAV_RESULT_ACCEPTED, result_name(code), attempt + 1)
        return CommandResult(command, False, "NO_ACK", retries + 1)
    finally:
        acks.close(command)
