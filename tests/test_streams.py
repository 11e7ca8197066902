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


def flowing(names) -> dict[str, int]:
    """Counts of streams already flowing when the first period begins."""
    return dict.fromkeys(names, 1)


def test_rates_as_asked_are_asked_for_again_every_time():
    s = StreamRequests(RATES)
    counts = flowing(RATES)
    assert s.measure(0.0, counts) is None
    for i in range(1, 4):
        rates = counted(s, 10.0 * i, RATES, counts)
        assert rates == RATES
        assert s.review(rates) is None
        assert [r.name for r in s.due()] == list(RATES)


def test_a_stream_the_vehicle_does_not_have_is_no_override():
    s = StreamRequests({**RATES, "DISTANCE_SENSOR": 10.0})
    counts = flowing(RATES)
    s.measure(0.0, counts)
    assert s.review(counted(s, 10.0, RATES, counts)) is None
    assert [r.name for r in s.due()] == [*RATES, "DISTANCE_SENSOR"]


def test_faster_than_asked_is_no_override():
    s = StreamRequests(RATES)
    counts = flowing(RATES)
    s.measure(0.0, counts)
    assert s.review(counted(s, 10.0, {n: 4 * hz for n, hz in RATES.items()}, counts)) is None
    assert len(s.due()) == len(RATES)


@pytest.mark.realtime
def test_a_ground_station_setting_4_hz_is_reported_once_and_not_fought():
    s = StreamRequests(RATES)
    counts = flowing(RATES)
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


def test_a_stream_that_starts_during_a_period_is_not_judged_on_it():
    # LOCAL_POSITION_NED comes once the EKF has an origin, seconds into the first period: 2.4 of 5 Hz
    # there is its start, not another client (ArduCopter SITL said so at every bench)
    s = StreamRequests({**RATES, "LOCAL_POSITION_NED": 5.0})
    counts = flowing(RATES)
    s.measure(0.0, counts)
    counts["LOCAL_POSITION_NED"] = 24
    rates = counted(s, 10.0, RATES, counts)
    assert rates is not None and "LOCAL_POSITION_NED" not in rates and s.review(rates) is None
    counts["LOCAL_POSITION_NED"] += 50
    rates = counted(s, 20.0, RATES, counts)
    assert rates is not None and rates["LOCAL_POSITION_NED"] == 5.0 and s.review(rates) is None


def test_the_rate_a_stream_settles_at_is_said_not_only_the_first_periods_mix():
    # the first period half at 10 Hz and half at a ground station's 4 Hz, then 4 Hz for good
    s = StreamRequests(RATES)
    counts = flowing(RATES)
    s.measure(0.0, counts)
    first = s.review(counted(s, 10.0, {**RATES, "ATTITUDE": 7.2}, counts))
    assert first is not None and first.text() == "streams slower than asked: ATTITUDE 7.2/10 Hz"
    settled = s.review(counted(s, 20.0, {**RATES, "ATTITUDE": 4.0}, counts))
    assert settled is not None and settled.text() == "streams slower than asked: ATTITUDE 4.0/10 Hz"
    assert s.review(counted(s, 30.0, {**RATES, "ATTITUDE": 4.0}, counts)) is None  # said once
    assert s.review(counted(s, 40.0, {**RATES, "ATTITUDE": 3.5}, counts)) is None  # within 25 %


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
