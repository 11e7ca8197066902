"""Carrying out the failsafe on the link: the policy's command, sent and confirmed.

`failsafe.FailsafePolicy` decides (pure); this sends the command to the vehicle's autopilot component
with `commands.command_long` (COMMAND_ACK, retries), then, for a mode change, waits for the HEARTBEAT
that shows the new mode. Every step is told to the ground station, so the operator knows what the
companion did to the drone and why.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from vospoof_companion.daemon.failsafe import Command, FailsafePolicy, Vehicle
from vospoof_companion.daemon.ground_station import GroundStation
from vospoof_companion.mavlink.commands import AckWaiter, CommandResult, command_long
from vospoof_companion.mavlink.messages import MAV_SEVERITY_CRITICAL

log = logging.getLogger(__name__)

CONFIRM_S = 3.0  # a mode change must show in a HEARTBEAT within this long


class FailsafeAction:
    def __init__(
        self,
        policy: FailsafePolicy,
        gcs: GroundStation,
        acks: AckWaiter,
        send: Callable[[Any], None],
        vehicle: Callable[[], Vehicle],
    ) -> None:
        self.policy, self.gcs, self.acks, self.send, self.vehicle = policy, gcs, acks, send, vehicle
        self.mav: Any = None  # set when the link is open
        self.results: list[CommandResult] = []

    def declared(self) -> None:
        """Spoofing was declared: decide, and start the command if there is one."""
        decision = self.policy.decide(self.vehicle())
        log.warning("failsafe: %s", decision.reason)
        if decision.command is not None:
            asyncio.get_running_loop().create_task(self.run(decision.command))
        elif self.policy.config.action != "none":
            self.gcs.say(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe not sent: {decision.reason}")

    def cleared(self) -> None:
        self.policy.on_cleared()

    async def run(self, cmd: Command) -> None:
        self.gcs.say(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe: {cmd.why}")
        v = self.vehicle()
        result = await command_long(
            self.send, self.mav, self.acks, v.system_id, v.component_id, cmd.command, cmd.params
        )
        self.results.append(result)
        log.warning("command %d: %s after %d attempt(s)", cmd.command, result.result, result.attempts)
        if not result.ok:
            self.gcs.say(MAV_SEVERITY_CRITICAL, f"VOSPOOF failsafe command {result.result}")
            return
        if cmd.expect_custom_mode is not None:
            confirmed = await self._mode_shown(cmd.expect_custom_mode)
            self.gcs.say(
                MAV_SEVERITY_CRITICAL,
                "VOSPOOF failsafe mode " + ("confirmed" if confirmed else "NOT confirmed") + " by heartbeat",
            )

    async def _mode_shown(self, custom_mode: int) -> bool:
        for _ in range(int(CONFIRM_S / 0.1)):
            await asyncio.sleep(0.1)
            if self.vehicle().custom_mode == custom_mode:
                return True
        return False
