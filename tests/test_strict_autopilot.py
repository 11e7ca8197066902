"""The simulated autopilot made as strict as ArduCopter (`sim/strict.py`): boot on connection with the
mode reset at its end, per-channel streams at rate 0 until asked, GNSS_INTEGRITY refused, delayed mode
changes, arming and take-off only in ArduCopter's modes, auto-disarm; and over a real TCP socket."""

import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.strict import STABILIZE, ChannelStreams, StrictArduPilot, StrictState

MODES = mavutil.mode_mapping_byname(mav.MAV_TYPE_QUADROTOR)
GUIDED, RTL = MODES["GUIDED"], MODES["RTL"]


def booted(**kw) -> StrictState:
    """Booted at 2 s, a position from 5 s."""
    st = StrictState(StrictArduPilot(**{"boot_s": 2.0, "position_s": 3.0, **kw}))
    st.contact(0.0)
    st.tick(10.0)
    return st


def test_a_mode_set_during_the_boot_is_reset_to_stabilize_at_its_end():
    st = StrictState(StrictArduPilot(boot_s=2.0, mode_delay_s=0.3))
    st.tick(100.0)
    assert not st.booted and st.booted_at is None  # nobody connected: no boot at all
    st.contact(0.0)
    assert st.system_status() == mav.MAV_STATE_BOOT
    assert st.set_mode(0.5, GUIDED) == mav.MAV_RESULT_ACCEPTED
    st.tick(0.9)
    assert st.mode == GUIDED  # accepted and shown during the boot...
    st.tick(2.0)
    assert st.mode == STABILIZE and st.system_status() == mav.MAV_STATE_STANDBY  # ...and reset by its end


def test_guided_and_arming_wait_for_the_ekf_s_position():
    st = booted(mode_delay_s=0.0)
    assert st.set_mode(4.0, GUIDED) == mav.MAV_RESULT_ACCEPTED  # disarmed: any mode
    st.tick(4.0)
    assert st.arm(4.0, True) == mav.MAV_RESULT_FAILED  # pre-arm checks: no position yet
    assert st.arm(5.0, True) == mav.MAV_RESULT_ACCEPTED


def test_a_mode_change_shows_after_its_delay():
    st = booted(mode_delay_s=0.3)
    st.set_mode(20.0, GUIDED)
    st.tick(20.1)
    assert st.mode == STABILIZE
    st.tick(20.3)
    assert st.mode == GUIDED


def test_arming_and_take_off_only_where_arducopter_does():
    st = booted(mode_delay_s=0.0)
    assert st.arm(11.0, True) == mav.MAV_RESULT_ACCEPTED  # STABILIZE arms...
    assert st.takeoff() == mav.MAV_RESULT_FAILED  # ...but has no user take-off
    st.arm(11.0, False)
    st.set_mode(11.0, RTL)
    st.tick(11.0)
    assert st.arm(11.0, True) == mav.MAV_RESULT_FAILED and not st.armed  # RTL does not arm
    st.set_mode(11.0, GUIDED)
    st.tick(11.0)
    assert st.takeoff() == mav.MAV_RESULT_FAILED  # disarmed
    assert st.arm(12.0, True) == mav.MAV_RESULT_ACCEPTED and st.takeoff() == mav.MAV_RESULT_ACCEPTED
    assert st.takeoff() == mav.MAV_RESULT_FAILED  # not twice


def test_armed_without_a_take_off_it_disarms_after_disarm_delay():
    st = booted(disarm_delay_s=10.0)
    st.arm(20.0, True)
    st.tick(29.0)
    assert st.armed
    st.tick(30.5)
    assert not st.armed


def test_streams_go_out_on_a_channel_only_as_asked():
    ch = ChannelStreams()
    att = mav.MAVLINK_MSG_ID_ATTITUDE
    assert ch.due(mav.MAVLINK_MSG_ID_HEARTBEAT, 0.0, 0.25)
    assert not ch.due(att, 0.0, 0.25)  # rate 0 by default
    ch.ask(att, 2e5)  # 5 Hz
    sent = [t / 100 for t in range(0, 1000, 5) if ch.due(att, t / 100, 0.25)]  # 20 Hz offered for 10 s
    assert len(sent) in (50, 51)  # 5 Hz, give or take the last one's early tolerance
    ch.ask(att, -1)
    assert not ch.due(att, 5.0, 0.25)


@pytest.mark.realtime
def test_over_tcp_nothing_before_the_connection_then_heartbeats_then_what_was_asked(short_clean):
    ap = SimAutopilot(short_clean.tlog, "tcpin:127.0.0.1:0", speed=4.0, strict=StrictArduPilot(boot_s=0.5))
    port = ap.start().addresses[0][1]
    try:
        time.sleep(0.5)
        assert ap.strict is not None and ap.strict.booted_at is None  # listening, not booting
        gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
        kinds: set[str] = set()
        end = time.time() + 1.5
        while time.time() < end:
            m = gcs.recv_match(blocking=True, timeout=0.1)
            if m is not None:
                kinds.add(m.get_type())
        assert kinds == {"HEARTBEAT"}
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, 1e5, 0, 0, 0, 0, 0)
        gcs.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 441, 1e6, 0, 0, 0, 0, 0)
        acks: list[int] = []
        texts: list[str] = []
        end = time.time() + 1.5
        while time.time() < end:
            m = gcs.recv_match(blocking=True, timeout=0.1)
            if m is None:
                continue
            kinds.add(m.get_type())
            if m.get_type() == "COMMAND_ACK":
                acks.append(m.result)
            elif m.get_type() == "STATUSTEXT":
                texts.append(m.text)
        gcs.close()
    finally:
        ap.stop()
    assert "ATTITUDE" in kinds and "GPS_RAW_INT" not in kinds
    assert acks == [mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED]
    assert texts == ["No ap_message for mavlink id (441)"]
