"""Carrying out the failsafe on the link: the policy's command, sent and confirmed.

`failsafe.FailsafePolicy` decides (pure); this sends the command to the vehicle's autopilot component
with `commands.command_long` (COMMAND_ACK, retries), then, for a mode change, waits for the HEARTBEAT
that shows the new mode. Every step is told to the ground station, so the operator knows what the
companion did to the drone and why.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable
from typing import Any

from vospoof_companion.daemon import ground_station as say
from vospoof_companion.daemon.failsafe import Command, FailsafePolicy, Vehicle
from vospoof_companion.daemon.ground_station import GroundStation
from vospoof_companion.mavlink.autopilots import ModeCommand
from vospoof_companion.mavlink.commands import AckWaiter, CommandResult, command_long

log = logging.getLogger(__name__)

CONFIRM_S = 3.0  # a mode change must show in a HEARTBEAT within this long
RETRY_FIRST_S, RETRY_MAX_S = 2.0, 30.0  # between rounds of a command that got no ACK


class FailsafeAction:
    def __init__(
        self,
        policy: FailsafePolicy,
        gcs: GroundStation,
        acks: AckWaiter,
        send: Callable[[Any], None],
        vehicle: Callable[[], Vehicle],
        still_declared: Callable[[], bool] = lambda: True,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
        ack_timeout_s: float = 1.0,
    ) -> None:
        self.policy, self.gcs, self.acks, self.send, self.vehicle = policy, gcs, acks, send, vehicle
        self.still_declared = still_declared
        self.sleep = sleep  # the waits between rounds and for the mode: a test's fake clock advances
        self.ack_timeout_s = ack_timeout_s
        self.mav: Any = None  # set when the link is open
        self.results: list[CommandResult] = []

    def connected(self) -> None:
        """The autopilot's first HEARTBEAT: say what a declaration would command on it, or that nothing
        can be (a mode it does not have, ekf_source_set on PX4), now rather than when spoofing is declared."""
        ready = self.policy.check(self.vehicle())
        (log.info if ready.ok else log.error)("failsafe: %s", ready.text)
        self.gcs.send_line(say.failsafe_ready(ready.ok, ready.text))

    def declared(self) -> None:
        """Spoofing was declared: decide, and start the command if there is one."""
        decision = self.policy.decide(self.vehicle())
        log.warning("failsafe: %s", decision.reason)
        if decision.command is not None:
            asyncio.get_running_loop().create_task(self.run(decision.command))
        elif self.policy.config.action != "none":
            self.gcs.send_line(say.failsafe_not_sent(decision.reason))

    def cleared(self) -> None:
        self.policy.on_cleared()

    async def run(self, cmd: Command) -> None:
        """Send until acknowledged or refused, while spoofing stays declared: after a round of retries
        with no ACK, wait (2 s, doubling to 30 s) and try again. Each outcome is reported once."""
        self.gcs.send_line(say.failsafe_sending(cmd.why))
        wait, reported = RETRY_FIRST_S, ""
        while True:
            v = self.vehicle()
            result = await command_long(
                self.send,
                self.mav,
                self.acks,
                v.system_id,
                v.component_id,
                cmd.command,
                cmd.params,
                ack_timeout_s=self.ack_timeout_s,
            )
            self.results.append(result)
            log.warning("command %d: %s after %d attempt(s)", cmd.command, result.result, result.attempts)
            if result.ok:
                break
            if result.result != reported:
                reported = result.result
                self.gcs.send_line(say.failsafe_failed(result.result, RETRY_MAX_S))
            if result.result != "NO_ACK" or not self.still_declared():
                return  # the autopilot said no (final), or spoofing is over
            await self.sleep(wait)
            wait = min(2 * wait, RETRY_MAX_S)
            if not self.still_declared():
                return
        if cmd.mode is not None:
            confirmed = await self._mode_shown(cmd.mode)
            self.gcs.send_line(say.failsafe_mode_shown(confirmed))

    async def _mode_shown(self, mode: ModeCommand) -> bool:
        """The mode in the autopilot's own words: its HEARTBEAT's custom_mode, as that autopilot encodes
        it (PX4 acknowledges a DO_SET_MODE it cannot read, and stays where it was)."""
        for _ in range(int(CONFIRM_S / 0.1)):
            await self.sleep(0.1)
            if mode.reached(self.vehicle().custom_mode):
                return True
        return False
