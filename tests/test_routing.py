"""The simulated autopilot forwards between its channels as ArduPilot's MAVLink_routing.cpp does."""

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.sim.routing import Router

GCS, COMPANION = 0, 1  # channels


def packed(msg, system, component):
    msg.pack(mavlink.MAVLink(None, srcSystem=system, srcComponent=component))
    return msg


def heartbeat(system, component):
    return packed(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), system, component)


def statustext(system, component):
    return packed(mavlink.MAVLink_statustext_message(2, b"VOSPOOF spoofing", 0, 0), system, component)


def command(system, component, target_system, target_component):
    msg = mavlink.MAVLink_command_long_message(target_system, target_component, 176, 0, 1, 2, 0, 0, 0, 0, 0)
    return packed(msg, system, component)


def test_a_companions_broadcasts_reach_the_ground_station_channel_once_it_is_known():
    r = Router(channels=2)
    # before the ground station has said anything, a broadcast has nowhere to go
    assert r.route(COMPANION, statustext(1, 191)).forward_to == ()
    r.route(GCS, heartbeat(255, 190))
    assert r.route(COMPANION, statustext(1, 191)).forward_to == (GCS,)
    assert r.route(COMPANION, statustext(1, 191)).local  # the autopilot reads it too


def test_heartbeats_go_everywhere_but_where_their_sender_is():
    r = Router(channels=3)
    assert r.route(COMPANION, heartbeat(1, 191)).forward_to == (0, 2)


def test_nothing_goes_back_on_the_channel_it_came_from():
    r = Router(channels=2)
    r.route(GCS, heartbeat(255, 190))
    # a client sharing the ground station's channel (a MAVProxy --out) is never heard by the GCS
    assert r.route(GCS, statustext(1, 191)).forward_to == ()


def test_addressed_messages_go_only_where_the_target_was_seen():
    r = Router(channels=2)
    r.route(GCS, heartbeat(255, 190))
    r.route(COMPANION, heartbeat(1, 191))
    to_autopilot = r.route(COMPANION, command(1, 191, 1, 1))
    assert to_autopilot.forward_to == () and to_autopilot.local
    to_gcs = r.route(COMPANION, command(1, 191, 255, 190))
    assert to_gcs.forward_to == (GCS,) and not to_gcs.local
    to_companion = r.route(GCS, command(255, 190, 1, 191))
    assert to_companion.forward_to == (COMPANION,) and not to_companion.local
    to_unknown = r.route(GCS, command(255, 190, 1, 154))  # a gimbal nobody has seen: ours to handle
    assert to_unknown.forward_to == () and to_unknown.local


def test_our_own_looped_back_messages_and_radio_status_are_not_forwarded():
    r = Router(channels=2)
    r.route(GCS, heartbeat(255, 190))
    assert r.route(COMPANION, statustext(1, 1)).forward_to == ()
    radio = packed(mavlink.MAVLink_radio_status_message(200, 190, 100, 80, 70, 0, 0), 51, 68)
    assert r.route(COMPANION, radio).forward_to == ()
