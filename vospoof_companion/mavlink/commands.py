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

from vospoof_companion.mavlink.messages import MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS, enum_name


def result_name(code: int) -> str:
    """MAV_RESULT's name without its prefix (ACCEPTED, DENIED, ...), from pymavlink's enum table."""
    return enum_name("MAV_RESULT", code)


@dataclass(frozen=True)
class CommandResult:
    command: int
    ok: bool
    result: str  # a MAV_RESULT name, or "NO_ACK"
    attempts: int


class AckWaiter:
    """Routes COMMAND_ACKs (fed by the link's dispatcher) to whoever waits for that command.

    An ACK counts only when it comes from the component the command was sent to and, where it names
    its addressee (MAVLink 2's target_system/target_component, 0 when absent), is addressed to us:
    behind a router the link carries the ACKs of every ground station's commands, and anyone on the
    link can forge one. Others are counted in `refused`."""

    def __init__(self) -> None:
        self._waiting: dict[int, tuple[asyncio.Queue[Any], tuple[int, int], tuple[int, int]]] = {}
        self.refused = 0

    def feed(self, msg: Any) -> None:
        w = self._waiting.get(int(msg.command))
        if w is None:
            return
        q, (sysid, compid), (our_sys, our_comp) = w
        to_sys, to_comp = int(getattr(msg, "target_system", 0)), int(getattr(msg, "target_component", 0))
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (sysid, compid) or (
            (to_sys or to_comp) and (to_sys, to_comp) != (our_sys, our_comp)
        ):
            self.refused += 1
            return
        q.put_nowait(msg)

    def open(self, command: int, target: tuple[int, int], us: tuple[int, int]) -> asyncio.Queue[Any]:
        """Wait for `command`'s ACK from `target` (system, component) to `us`."""
        q: asyncio.Queue[Any] = asyncio.Queue()
        self._waiting[command] = (q, target, us)
        return q

    def close(self, command: int) -> None:
        self._waiting.pop(command, None)


async def _get_within(q: asyncio.Queue[Any], timeout_s: float) -> Any:
    """The next item of `q`, or None after `timeout_s`. Not `asyncio.wait_for`: on Python 3.10 and 3.11
    it returns the item when it came in the same turn of the loop as a cancellation of the task, and
    the cancellation is lost (the daemon's stream loop then ran on past its stop, which waited for it
    for ever). An item not taken stays in the queue."""
    getter = asyncio.ensure_future(q.get())
    try:
        done, _ = await asyncio.wait({getter}, timeout=timeout_s)
    finally:
        if not getter.done():
            getter.cancel()
    return getter.result() if getter in done else None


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
    q = acks.open(command, (target_system, target_component), (int(mav.srcSystem), int(mav.srcComponent)))
    try:
        for attempt in range(retries + 1):
            send(mav.command_long_encode(target_system, target_component, command, attempt, *p))
            timeout = ack_timeout_s
            while True:
                ack = await _get_within(q, timeout)
                if ack is None:
                    break  # resend
                code = int(ack.result)
                if code == MAV_RESULT_IN_PROGRESS:  # the autopilot is working on it
                    timeout = in_progress_timeout_s
                    continue
                return CommandResult(command, code == MAV_RESULT_ACCEPTED, result_name(code), attempt + 1)
        return CommandResult(command, False, "NO_ACK", retries + 1)
    finally:
        acks.close(command)
