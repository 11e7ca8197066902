"""Each autopilot's mode vocabulary, and the failsafe's choice per autopilot: pure, no sockets."""

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav
from vospoof_companion.config.sections import FailsafeConfig, FailsafeConfigError
from vospoof_companion.daemon.failsafe import FailsafePolicy, Vehicle
from vospoof_companion.mavlink.autopilots import (
    ARDUPILOT,
    PX4,
    PX4_MODE_NAMES,
    ModeCommand,
    mode_command,
    mode_name,
    px4_custom_mode,
    vehicle_name,
)

QUAD, PLANE = mav.MAV_TYPE_QUADROTOR, mav.MAV_TYPE_FIXED_WING


def config(**kw):
    base = {
        "action": "mode",
        "mode": "ALT_HOLD",
        "px4_mode": "ALTCTL",
        "source_set": 2,
        "require_armed": True,
    }
    return FailsafeConfig.from_mapping({**base, **kw})


def mode(autopilot, mav_type, name) -> ModeCommand:
    m = mode_command(autopilot, mav_type, name)
    assert m is not None
    return m


def vehicle(autopilot, mav_type=QUAD, armed=True):
    return Vehicle(True, 1, 1, mav_type, autopilot, armed, 0)


def test_px4_altctl_is_sent_as_px4_reads_it_and_confirmed_from_bits_16_to_31():
    m = mode(PX4, QUAD, "ALTCTL")
    base, main, sub = m.params
    assert int(base) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert (main, sub) == (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0)
    assert m.reached(mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL << 16)
    assert m.reached((mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL << 16) | 0x1234)  # bits 0-15 are reserved
    assert not m.reached(2)  # ArduPilot's ALT_HOLD number is not PX4's ALTCTL


def test_px4_auto_modes_carry_their_sub_mode():
    m = mode(PX4, QUAD, "LAND")
    assert m.params[1:] == (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND)
    assert not m.reached(
        px4_custom_mode(mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL)
    )
    assert mode_name(PX4, QUAD, m.custom_mode) == "LAND"


@pytest.mark.parametrize("name", sorted(PX4_MODE_NAMES))
def test_every_px4_mode_name_round_trips_through_the_heartbeat(name):
    assert mode_name(PX4, QUAD, mode(PX4, QUAD, name).custom_mode) == name


def test_ardupilot_modes_depend_on_the_vehicle_type():
    m = mode(ARDUPILOT, QUAD, "ALT_HOLD")
    assert m.params == (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2) and m.reached(2) and not m.reached(3)
    assert mode_command(ARDUPILOT, QUAD, "FLOWHOLD") is not None
    assert mode_command(ARDUPILOT, PLANE, "FLOWHOLD") is None
    assert mode_command(ARDUPILOT, QUAD, "ALTCTL") is None and mode_command(PX4, QUAD, "ALT_HOLD") is None
    assert mode_command(mav.MAV_AUTOPILOT_GENERIC, QUAD, "ALT_HOLD") is None


def test_vehicle_names():
    assert vehicle_name(PX4, QUAD) == "PX4 QUADROTOR"
    assert vehicle_name(ARDUPILOT, PLANE) == "ArduPilot FIXED_WING"
    assert vehicle_name(mav.MAV_AUTOPILOT_GENERIC, QUAD) == "MAV_AUTOPILOT_GENERIC QUADROTOR"


@pytest.mark.parametrize(
    "kw,needle",
    [
        ({"mode": "NOPE"}, "failsafe.mode: 'NOPE' is not an ArduPilot mode name, nor a PX4 one"),
        ({"px4_mode": "ALTCLT"}, "failsafe.px4_mode: 'ALTCLT' is not an ArduPilot mode name, nor a PX4 one"),
    ],
)
def test_a_mode_name_no_autopilot_has_fails_at_start_up(kw, needle):
    with pytest.raises(FailsafeConfigError, match=needle):
        config(**kw)


def test_px4_connection_says_the_mode_and_declaration_sends_px4_do_set_mode():
    policy = FailsafePolicy(config(px4_mode="altctl"))
    r = policy.check(vehicle(PX4))
    assert r.ok and r.text == "PX4 QUADROTOR: failsafe mode ALTCTL"
    cmd = policy.decide(vehicle(PX4)).command
    assert cmd is not None and cmd.command == mav.MAV_CMD_DO_SET_MODE
    assert cmd.params[1:] == (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0)
    assert cmd.why == "spoofing declared: mode ALTCTL"
    assert policy.decide(vehicle(PX4)).command is None  # once per declaration
    policy.on_cleared()
    assert policy.decide(vehicle(PX4)).command is not None


def test_ardupilot_still_gets_failsafe_mode():
    policy = FailsafePolicy(config())
    assert policy.check(vehicle(ARDUPILOT)).text == "ArduPilot QUADROTOR: failsafe mode ALT_HOLD"
    cmd = policy.decide(vehicle(ARDUPILOT)).command
    assert cmd is not None and cmd.params == (1.0, 2.0)


@pytest.mark.parametrize(
    "kw,autopilot,mav_type,needle",
    [
        (
            {"px4_mode": "GUIDED_NOGPS"},
            PX4,
            QUAD,
            "GUIDED_NOGPS is not a mode of PX4 QUADROTOR (failsafe.px4_mode)",
        ),
        (
            {"mode": "FLOWHOLD"},
            ARDUPILOT,
            PLANE,
            "FLOWHOLD is not a mode of ArduPilot FIXED_WING (failsafe.mode)",
        ),
        (
            {"action": "ekf_source_set"},
            PX4,
            QUAD,
            "ekf_source_set is ArduPilot's; PX4 has no EKF source sets",
        ),
        ({}, mav.MAV_AUTOPILOT_GENERIC, QUAD, "no mode table for MAV_AUTOPILOT_GENERIC QUADROTOR"),
    ],
)
def test_what_the_connected_autopilot_cannot_do_is_refused_at_connection(kw, autopilot, mav_type, needle):
    policy = FailsafePolicy(config(**kw))
    r = policy.check(vehicle(autopilot, mav_type))
    assert not r.ok and needle in r.text and "failsafe refused" in r.text
    d = policy.decide(vehicle(autopilot, mav_type))
    assert d.command is None and needle in d.reason


def test_ekf_source_set_on_ardupilot_and_none_anywhere():
    r = FailsafePolicy(config(action="ekf_source_set")).check(vehicle(ARDUPILOT))
    assert r.ok and r.text.endswith("failsafe EKF source set 2")
    r = FailsafePolicy(config(action="none", px4_mode="GUIDED_NOGPS")).check(vehicle(PX4))
    assert r.ok and r.text == "PX4 QUADROTOR: failsafe none (report only)"
