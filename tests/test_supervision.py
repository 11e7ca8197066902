"""The daemon's parts on their own, in milliseconds: the supervision rules, the vehicle tracker and the
failsafe's action (a fake send that answers as an autopilot would, and a fake clock)."""

from __future__ import annotations

import asyncio

from pymavlink.dialects.v20 import all as mavlink
from vospoof_companion.config.build import failsafe_config
from vospoof_companion.config.loader import defaults, load_config
from vospoof_companion.daemon import ground_station as say
from vospoof_companion.daemon.failsafe import FailsafePolicy, Vehicle
from vospoof_companion.daemon.failsafe_action import FailsafeAction
from vospoof_companion.daemon.ground_station import GroundStation
from vospoof_companion.daemon.supervision import (
    RECEIVER_WAIT_S,
    STALL_S,
    CameraView,
    CameraWatch,
    DropWatch,
    Notify,
    ReceiverWatch,
    Watchdog,
    link_line,
)
from vospoof_companion.daemon.vehicle import LinkChange, VehicleTracker
from vospoof_companion.mavlink.commands import AckWaiter

# -- the camera ------------------------------------------------------------------------------------


def test_a_stalled_camera_is_said_once_and_its_return_once():
    w = CameraWatch()
    frames = CameraView(10.0, 0, False, "")
    assert w.check(10.0 + STALL_S, frames) is None  # just within
    assert w.check(10.1 + STALL_S, CameraView(10.0, 1, False, "read failed")) == say.camera_stalled(
        "read failed"
    )
    assert w.check(20.0, frames) is None  # said once
    assert w.check(20.0, CameraView(19.9, 1, False, "")) == say.camera_back()
    assert w.check(20.5, CameraView(20.4, 1, False, "")) is None


def test_a_camera_that_never_opened_has_stalled_but_a_file_played_out_has_not():
    assert CameraWatch().check(0.0, CameraView(None, 0, False, "")) is None  # starting up
    assert CameraWatch().check(0.0, CameraView(None, 2, False, "")) == say.camera_stalled("")
    assert say.camera_stalled("").text == "VOSPOOF camera stalled: no frames"
    assert CameraWatch().check(100.0, CameraView(1.0, 0, True, "")) is None


# -- the receiver's own flag -------------------------------------------------------------------------


def test_no_receiver_flag_is_said_once_after_the_wait():
    w = ReceiverWatch()
    assert w.check(100.0, None, False) is None  # no autopilot yet: nothing to wait for
    assert w.check(10.0 + RECEIVER_WAIT_S, 10.0, False) is None
    assert w.check(10.1 + RECEIVER_WAIT_S, 10.0, False) == say.no_receiver_flag()
    assert w.check(100.0, 10.0, False) is None


def test_a_receiver_flag_that_comes_is_never_said_missing():
    w = ReceiverWatch()
    assert w.check(11.0, 10.0, True) is None
    assert w.check(100.0, 10.0, False) is None


# -- the link --------------------------------------------------------------------------------------


def test_the_link_lines():
    assert link_line(LinkChange("found"), 1) is None  # the failsafe says the autopilot's arrival
    assert link_line(LinkChange("lost", 3.04), 1) == say.link_lost(3.04)
    assert say.link_lost(3.04).text == "VOSPOOF link to autopilot lost: no HEARTBEAT for 3.0 s"
    assert link_line(LinkChange("recovered"), 1) == say.link_recovered()
    other = link_line(LinkChange("other_vehicle", system_id=2), 1)
    assert other is not None
    assert other.text == "VOSPOOF another autopilot on the link: system 2; staying on system 1"


# -- systemd ---------------------------------------------------------------------------------------


def test_ready_once_when_up_then_the_watchdog_while_alive():
    w = Watchdog(9.0)
    assert w.tick(0.0, False, True, None, "s") == Notify()  # nothing before the autopilot and a frame
    assert w.tick(0.5, True, True, 0.4, "s") == Notify(True, True, "s")
    assert w.tick(1.0, True, True, 0.9, "s") == Notify(False, True, "s")
    assert w.tick(1.5, True, False, 1.4, "s") == Notify()  # a dead thread: starved


def test_a_long_silent_autopilot_starves_the_watchdog_until_it_is_back():
    w = Watchdog(9.0)
    w.tick(0.0, True, True, 0.0, "s")
    assert w.tick(9.0, True, True, 0.0, "s").watchdog  # at the limit
    starved = w.tick(9.5, True, True, 0.0, "s")
    assert not starved.watchdog and starved.status == "autopilot silent for 10 s: watchdog not fed"
    assert w.tick(10.0, True, True, 9.9, "s") == Notify(False, True, "s")  # it is back


def test_a_watchdog_of_0_is_never_starved_for_silence():
    w = Watchdog(0.0)
    w.tick(0.0, True, True, 0.0, "s")
    assert w.tick(1000.0, True, True, 0.0, "s").watchdog


def test_the_shipped_watchdog_is_three_link_timeouts():
    m = defaults()["mavlink"]
    assert m["watchdog_silent_s"] == 3 * m["link_timeout_s"]


def test_a_watchdog_within_the_link_timeout_is_refused():
    import pytest
    from vospoof_companion.config.build import mavlink_settings
    from vospoof_companion.config.loader import ConfigError

    with pytest.raises(ConfigError, match="watchdog_silent_s"):
        mavlink_settings(load_config(overrides={"mavlink": {"watchdog_silent_s": 2.0}}))
    assert (
        mavlink_settings(load_config(overrides={"mavlink": {"watchdog_silent_s": 0.0}})).watchdog_silent_s
        == 0
    )


# -- which vehicle is ours ---------------------------------------------------------------------------


def heartbeat(system: int, component: int = 1, autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA):
    """A HEARTBEAT as received: packed by its sender, decoded by us (the header carries its ids)."""
    sender = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    msg = sender.heartbeat_encode(
        mavlink.MAV_TYPE_QUADROTOR, autopilot, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 5, 0
    )
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(sender)))


def test_the_first_autopilot_is_ours_and_stays_so():
    t = VehicleTracker(0, 3.0)
    assert t.heartbeat(0.0, heartbeat(7, autopilot=mavlink.MAV_AUTOPILOT_INVALID)) is None  # a GCS
    assert t.heartbeat(0.5, heartbeat(1, component=154)) is None  # a gimbal claiming to be us
    assert t.heartbeat(1.0, heartbeat(1)) == LinkChange("found")
    assert (t.found_at, t.vehicle.system_id, t.vehicle.armed, t.vehicle.custom_mode) == (1.0, 1, True, 5)
    assert t.heartbeat(1.5, heartbeat(2)) == LinkChange("other_vehicle", system_id=2)
    assert t.heartbeat(1.6, heartbeat(2)) is None  # said once
    assert t.vehicle.system_id == 1
    assert t.is_ours(heartbeat(1)) and not t.is_ours(heartbeat(2))


def test_a_configured_system_is_waited_for():
    t = VehicleTracker(3, 3.0)
    assert not t.is_ours(heartbeat(3))  # nothing is ours before its HEARTBEAT
    assert t.heartbeat(0.0, heartbeat(1)) == LinkChange("other_vehicle", system_id=1)
    assert t.heartbeat(0.1, heartbeat(3)) == LinkChange("found")


def test_a_silent_link_is_lost_once_and_recovered_once():
    t = VehicleTracker(0, 3.0)
    assert t.check(100.0) is None  # never seen: not lost
    t.heartbeat(0.0, heartbeat(1))
    assert t.check(3.0) is None
    assert t.check(3.5) == LinkChange("lost", 3.5)
    assert t.check(10.0) is None and t.lost
    assert t.heartbeat(11.0, heartbeat(1)) == LinkChange("recovered")
    assert t.heartbeat(12.0, heartbeat(1)) is None and not t.lost


# -- the failsafe's action ---------------------------------------------------------------------------

ARDUCOPTER = Vehicle(True, 1, 1, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, True, 0)
ALT_HOLD = 2  # ArduCopter's custom_mode


class FakeAutopilot:
    """The link's send: records what the companion sends and answers a COMMAND_LONG with `results`
    (None: no answer), switching its mode on an accepted DO_SET_MODE as ArduPilot does."""

    def __init__(self, acks: AckWaiter, results: list[int | None]) -> None:
        self.acks, self.results = acks, results
        self.ours = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self.ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.commands: list[int] = []
        self.vehicle = ARDUCOPTER

    def send(self, msg) -> None:
        if msg.get_type() == "STATUSTEXT":
            return  # what was said: the ground station's `sent` (its lines, not their chunks)
        assert msg.get_type() == "COMMAND_LONG"
        self.commands.append(msg.command)
        result = self.results.pop(0) if self.results else None
        if result is None:
            return
        if result == mavlink.MAV_RESULT_ACCEPTED and msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.vehicle = Vehicle(**{**self.vehicle.__dict__, "custom_mode": int(msg.param2)})
        ack = self.ap.command_ack_encode(msg.command, result, 0, 0, 1, 191)
        self.acks.feed(mavlink.MAVLink(None).decode(bytearray(ack.pack(self.ap))))


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    async def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def action(results: list[int | None], mode: str = "ALT_HOLD", declared=lambda: True, **failsafe):
    cfg = load_config(overrides={"failsafe": {"action": "mode", "mode": mode, **failsafe}})
    acks, clock = AckWaiter(), FakeClock()
    ap = FakeAutopilot(acks, results)
    gcs = GroundStation(ap.send, 100.0, clock, burst=100)
    gcs.mav = ap.ours
    a = FailsafeAction(
        FailsafePolicy(failsafe_config(cfg)),
        gcs,
        acks,
        ap.send,
        lambda: ap.vehicle,
        declared,
        sleep=clock.sleep,
        ack_timeout_s=0.001,
    )
    a.mav = ap.ours
    return a, ap, clock


def texts(a: FailsafeAction) -> list[str]:
    return [line.text for line in a.gcs.sent]


def run(a: FailsafeAction) -> None:
    async def main() -> None:
        a.declared()
        for t in asyncio.all_tasks() - {asyncio.current_task()}:
            await t

    asyncio.run(main())


def test_connected_says_what_a_declaration_would_command():
    a, _, _ = action([])
    a.connected()
    assert texts(a) == ["VOSPOOF ArduPilot QUADROTOR: failsafe mode ALT_HOLD"]
    a, _, _ = action([], mode="POSCTL")  # a PX4 mode
    a.connected()
    assert texts(a)[0].startswith("VOSPOOF ArduPilot QUADROTOR: failsafe refused: POSCTL is not a mode")


def test_an_accepted_mode_is_confirmed_by_the_heartbeat():
    a, ap, _ = action([mavlink.MAV_RESULT_ACCEPTED])
    run(a)
    assert ap.commands == [mavlink.MAV_CMD_DO_SET_MODE]
    assert ap.vehicle.custom_mode == ALT_HOLD
    assert texts(a) == [
        "VOSPOOF failsafe: spoofing declared: mode ALT_HOLD",
        "VOSPOOF failsafe mode confirmed by heartbeat",
    ]
    assert [(r.ok, r.result, r.attempts) for r in a.results] == [(True, "ACCEPTED", 1)]


def test_a_refusal_is_final_and_said_once():
    a, ap, clock = action([mavlink.MAV_RESULT_DENIED])
    run(a)
    assert ap.commands == [mavlink.MAV_CMD_DO_SET_MODE] and clock.slept == []
    assert texts(a)[-1] == "VOSPOOF failsafe command DENIED"


def test_no_ack_is_retried_with_a_doubling_wait_while_declared():
    """Two rounds of 4 attempts unanswered, then an ACK: the waits double from 2 s, the failure is said
    once; then the mode change is confirmed."""
    a, ap, clock = action([None] * 8 + [mavlink.MAV_RESULT_ACCEPTED])
    run(a)
    assert len(ap.commands) == 9
    assert clock.slept[:2] == [2.0, 4.0]
    assert texts(a).count("VOSPOOF failsafe command NO_ACK; trying again every 30 s at most") == 1
    assert texts(a)[-1] == "VOSPOOF failsafe mode confirmed by heartbeat"


def test_no_ack_stops_once_spoofing_is_cleared():
    rounds = iter([True, False])
    a, ap, clock = action([None] * 100, declared=lambda: next(rounds))
    run(a)
    assert len(ap.commands) == 4 and clock.slept == [2.0]  # one round, one wait, then cleared
    assert texts(a)[-1].startswith("VOSPOOF failsafe command NO_ACK")


def test_a_mode_accepted_but_not_shown_is_said_not_confirmed():
    a, ap, clock = action([mavlink.MAV_RESULT_ACCEPTED])
    ap.vehicle = ARDUCOPTER  # the change is undone at once: the HEARTBEAT never shows it
    a.vehicle = lambda: ARDUCOPTER
    run(a)
    assert texts(a)[-1] == "VOSPOOF failsafe mode NOT confirmed by heartbeat"
    assert abs(sum(clock.slept) - 3.0) < 1e-9  # CONFIRM_S, in the fake clock's time


def test_none_commands_nothing_and_a_disarmed_vehicle_is_not_commanded():
    a, ap, _ = action([])
    a.policy = FailsafePolicy(failsafe_config(defaults()))  # the shipped action: none
    run(a)
    assert ap.commands == [] and texts(a) == []
    a, ap, _ = action([])
    ap.vehicle = Vehicle(**{**ARDUCOPTER.__dict__, "armed": False})
    run(a)
    assert ap.commands == []
    assert texts(a) == ["VOSPOOF failsafe not sent: vehicle disarmed: nothing sent (failsafe.require_armed)"]


# -- the camera clock ------------------------------------------------------------------------------


def test_the_camera_clock_is_reported_once_when_the_camera_has_turned_enough():
    from vospoof_companion.daemon.supervision import CLOCK_TURN_DEG, ClockWatch

    w = ClockWatch(None)
    assert w.turn_deg == CLOCK_TURN_DEG and w.check(10.0) is None  # not turned yet
    w = ClockWatch(None, turn_deg=0.0)
    e = w.check(10.0)
    assert e is not None and e.time_s == 10.0 and e.payload.source == "estimated"
    assert w.check(11.0) is None and w.estimator is None  # once; and no more samples are kept
    w.attitude(1.0, 90.0)


def test_a_configured_camera_clock_is_said_to_be_in_use():
    from vospoof_companion.daemon.supervision import ClockWatch

    e = ClockWatch(0.05, turn_deg=0.0).check(1.0)
    assert e is not None and e.payload.why == "configured +0.050 s is in use"


def test_frames_dropped_at_the_source_are_said_once():
    """A loop too slow for the camera (a CPU short of time) is said once, with the count, not for a
    frame or two lost to a busy moment."""
    w = DropWatch()
    assert w.check(CameraView(1.0, 0, False, "", grabbed=900, dropped=25)) is None  # a busy moment
    assert w.check(CameraView(1.0, 0, False, "", grabbed=1000, dropped=90)) is None  # 9 %
    assert w.check(CameraView(1.0, 0, False, "", grabbed=903, dropped=604)) == say.frames_dropped(604, 903)
    assert (
        say.frames_dropped(604, 903).text
        == "VOSPOOF CPU short: 604 of 903 frames dropped, judging on the rest"
    )
    assert w.check(CameraView(1.0, 0, False, "", grabbed=2000, dropped=1500)) is None  # once
