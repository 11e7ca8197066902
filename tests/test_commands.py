"""COMMAND_LONG and its ACK: a command being waited for stops when its task is cancelled (the daemon's
stop), even when its ACK comes in the same turn of the loop as the cancellation."""

import asyncio

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.mavlink.commands import AckWaiter, command_long
from vospoof_companion.mavlink.messages import MAV_CMD_SET_MESSAGE_INTERVAL


def test_a_command_cancelled_as_its_ack_comes_is_cancelled_not_answered():
    """Python 3.10-3.11's `asyncio.wait_for` returns the inner result when it is done as the outer task
    is cancelled, and the cancellation is lost: the daemon's stream loop then ran on, and the daemon's
    stop waited for it for ever (a quota run hung to pytest's timeout after its camera had finished)."""
    autopilot = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    us = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    acks = AckWaiter()

    async def main() -> None:
        sent: list[object] = []
        task = asyncio.create_task(
            command_long(sent.append, us, acks, 1, 1, MAV_CMD_SET_MESSAGE_INTERVAL, (33, 1e5), 5.0, 0)
        )
        await asyncio.sleep(0.01)  # sent; waiting for its ACK
        assert sent
        ack = autopilot.command_ack_encode(MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, 0, 1, 191)
        ack.pack(autopilot)
        acks.feed(mavlink.MAVLink(None).decode(bytearray(ack.get_msgbuf())))
        task.cancel()  # the same turn of the loop: the ACK is in, the daemon stops
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(main())
