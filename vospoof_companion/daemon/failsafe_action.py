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

from pymavlink.dialects.v20 import all as mav

from vospoof_companion.daemon import ground_station as say
from vospoof_companion.daemon.failsafe import Command, FailsafePolicy, Vehicle
from vospoof_companion.daemon.ground_station import GroundStation
from vospoof_companion.mavlink.autopilots import ARDUPILOT, ModeCommand
from vospoof_companion.mavlink.commands import AckWaiter, CommandResult, command_long
from vospoof_companion.nav.follow import Follow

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
        self._fell_back = False  # camera_nav gave way to the plain mode in this declaration
        # camera_nav: waits (with `sleep`) until the EKF is on the camera's position, or says why not
        self.ekf_follows: Callable[[Callable[[float], Awaitable[None]]], Awaitable[Follow]] | None = None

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
        self._fell_back = False

    def nav_params(self, ok: bool, text: str) -> None:
        """camera_nav's parameters, read (or not answered) after connection: a refusal is said once, with
        what is wrong, long before a declaration needs them."""
        self.policy.nav_refused = None if ok else text
        (log.info if ok else log.error)("camera_nav: %s", text)
        self.gcs.send_line(say.camera_nav_ready(ok, text))

    def vo_degraded(self, reason: str, land: bool = False) -> None:
        """VO lost the ground while camera_nav steers: fall back to the plain mode (`land`: LAND), once,
        saying why."""
        if self.policy.config.action != "camera_nav" or not self.still_declared() or self._fell_back:
            return
        if self.policy.nav_refused is not None or self.vehicle().autopilot != ARDUPILOT:
            return  # the declaration commanded the plain mode already
        cmd = self.policy.fallback(self.vehicle(), f"camera navigation lost (VO {reason})", land)
        self._fell_back = True
        if cmd is None:
            self.gcs.send_line(say.failsafe_not_sent(f"VO {reason}; no fallback mode on this vehicle"))
            return
        asyncio.get_running_loop().create_task(self.run(cmd))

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
        if cmd.then is not None and self.still_declared() and not self._fell_back:
            self.gcs.send_line(say.failsafe_step_done(cmd.why.removeprefix("spoofing declared: ")))
            if cmd.command == mav.MAV_CMD_SET_EKF_SOURCE_SET and not await self._ekf_followed():
                return
            await self.run(cmd.then)

    async def _ekf_followed(self) -> bool:
        """camera_nav, the source set acknowledged: whether the EKF took the camera's position (within
        `nav.follow.FOLLOW_S`), said either way; where it did not, the plain mode instead of one that
        would steer by a position the EKF does not have."""
        if self.ekf_follows is None:
            return True
        follow = await self.ekf_follows(self.sleep)
        (log.warning if follow.ok else log.error)("camera_nav: %s", follow.text)
        self.gcs.send_line(say.camera_nav_follow(follow.ok, follow.text))
        if follow.ok or not self.still_declared() or self._fell_back:
            return follow.ok
        self._fell_back = True
        fallback = self.policy.fallback(self.vehicle(), "the EKF did not follow the camera")
        if fallback is None:
            self.gcs.send_line(say.failsafe_not_sent("the EKF did not follow the camera; no fallback mode"))
        else:
            await self.run(fallback)
        return False

    async def _mode_shown(self, mode: ModeCommand) -> bool:
        """The mode in the autopilot's own words: its HEARTBEAT's custom_mode, as that autopilot encodes
        it (PX4 acknowledges a DO_SET_MODE it cannot read, and stays where it was)."""
        for _ in range(int(CONFIRM_S / 0.1)):
            await self.sleep(0.1)
            if mode.reached(self.vehicle().custom_mode):
                return True
        return False
