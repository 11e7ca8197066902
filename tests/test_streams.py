"""Stream requests: another client lowering the rates is reported once and not fought over; a refused
stream is not asked for again until a reconnection or a reboot."""

import pytest
from pymavlink.dialects.v20 import all as mav
from vospoof_companion.daemon.streams import StreamRequests
from vospoof_companion.mavlink.commands import CommandResult

RATES = {"GPS_RAW_INT": 5.0, "ATTITUDE": 10.0, "SYSTEM_TIME": 1.0}


def counted(streams, t, rates, counts):
    for n, hz in rates.items():
        counts[n] = counts.get(n, 0) + round(hz * streams.reassert_s)
    return streams.measure(t, counts)


def test_rates_as_asked_are_asked_for_again_every_time():
    s = StreamRequests(RATES)
    counts: dict[str, int] = {}
    assert s.measure(0.0, counts) is None
    for i in range(1, 4):
        rates = counted(s, 10.0 * i, RATES, counts)
        assert rates == RATES
        assert s.review(rates) is None
        assert [r.name for r in s.due()] == list(RATES)


def test_a_stream_the_vehicle_does_not_have_is_no_override():
    s = StreamRequests({**RATES, "DISTANCE_SENSOR": 10.0})
    counts: dict[str, int] = {}
    s.measure(0.0, counts)
    assert s.review(counted(s, 10.0, RATES, counts)) is None
    assert [r.name for r in s.due()] == [*RATES, "DISTANCE_SENSOR"]


def test_faster_than_asked_is_no_override():
    s = StreamRequests(RATES)
    counts: dict[str, int] = {}
    s.measure(0.0, counts)
    assert s.review(counted(s, 10.0, {n: 4 * hz for n, hz in RATES.items()}, counts)) is None
    assert len(s.due()) == len(RATES)


@pytest.mark.realtime
def test_a_ground_station_setting_4_hz_is_reported_once_and_not_fought():
    s = StreamRequests(RATES)
    counts: dict[str, int] = {}
    s.measure(0.0, counts)
    mavproxy = {"GPS_RAW_INT": 4.0, "ATTITUDE": 4.0, "SYSTEM_TIME": 1.0}
    slow = s.review(counted(s, 10.0, mavproxy, counts))
    assert slow is not None and slow.streams == [("ATTITUDE", 4.0, 10.0)]
    assert slow.text() == "streams slower than asked: ATTITUDE 4.0/10 Hz"
    assert s.due() == []  # 4 Hz is enough data: no tug-of-war
    assert s.review(counted(s, 20.0, mavproxy, counts)) is None  # said once
    # a reboot forgets every request: the streams short of data are asked for again
    slow_again = s.review(counted(s, 30.0, {"GPS_RAW_INT": 0.0, "ATTITUDE": 4.0, "SYSTEM_TIME": 0.0}, counts))
    assert slow_again is None
    assert [r.name for r in s.due()] == ["GPS_RAW_INT", "SYSTEM_TIME"]


def refusal(result="DENIED"):
    return CommandResult(mav.MAV_CMD_SET_MESSAGE_INTERVAL, False, result, 1)


def test_a_refused_stream_is_asked_for_again_only_after_a_reconnection_or_a_reboot():
    s = StreamRequests({**RATES, "GNSS_INTEGRITY": 1.0})
    assert s.answered("GNSS_INTEGRITY", refusal()) is True  # said once
    for _ in range(3):  # every re-assertion: the others, never the refused one (ArduPilot prints each)
        assert [r.name for r in s.due()] == list(RATES)
    s.reset()  # the link came back
    assert "GNSS_INTEGRITY" in [r.name for r in s.due()]
    assert s.answered("GNSS_INTEGRITY", refusal()) is False  # refused again: not said again
    assert "GNSS_INTEGRITY" not in [r.name for r in s.due()]
    # a reboot: the autopilot's time since boot goes back (jitter and a few seconds back are not one)
    assert not any(s.autopilot_clock(t) for t in (100.0, 100.5, 99.9, 96.0, 200.0))
    assert "GNSS_INTEGRITY" not in [r.name for r in s.due()]
    assert s.autopilot_clock(3.0) is True
    assert "GNSS_INTEGRITY" in [r.name for r in s.due()]


def test_no_ack_is_no_refusal():
    s = StreamRequests({"GNSS_INTEGRITY": 1.0})
    assert s.answered("GNSS_INTEGRITY", refusal("NO_ACK")) is False
    assert [r.name for r in s.due()] == ["GNSS_INTEGRITY"]
