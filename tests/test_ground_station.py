"""Every STATUSTEXT the pipeline's events produce, one case per payload type, word for word."""

from __future__ import annotations

from typing import get_args

import pytest
from pymavlink.dialects.v20.all import GPS_SPOOFING_STATE_NOT_SPOOFED
from vospoof_companion.daemon.ground_station import StatusLine, event_text
from vospoof_companion.detection.types import StateChange
from vospoof_companion.mavlink.messages import (
    GPS_SPOOFING_STATE_DETECTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
)
from vospoof_companion.pipeline.events import (
    CameraMirrored,
    ClockAligned,
    Event,
    GpsLost,
    GpsRecovered,
    HeadingFault,
    InputSkipped,
    LatencyEstimated,
    Payload,
    ReceiverSpoofing,
    ReferencesLearned,
    ReferencesNotLearned,
    SpoofingCleared,
    SpoofingDeclared,
    TurnCheck,
    VoDegraded,
    VoRecovered,
    assert_never,
)

DECLARED = StateChange(
    "spoofing_declared",
    100.0,
    47.1,
    8.5,
    12,
    onset_time_s=3600.0 + 61.0,
    onset_lat_deg=47.123456,
    onset_lon_deg=8.654321,
    fired={"sedcp": (0.52, 0.31), "course": (3.14, 1.2)},
)

CASES: list[tuple[Payload, StatusLine | None]] = [
    (
        SpoofingDeclared(DECLARED, {}),
        StatusLine(
            MAV_SEVERITY_CRITICAL,
            "VOSPOOF GPS SPOOFING declared at 47.00000,8.00000 since 01:01:01Z from 47.12346,8.65432 "
            "(sedcp 0.52>0.31, course 3.14>1.2)",
        ),
    ),
    (
        SpoofingCleared(StateChange("spoofing_cleared", 200.0, None, None, 20)),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF spoofing cleared at 47.00000,8.00000"),
    ),
    (VoDegraded("dark"), StatusLine(MAV_SEVERITY_WARNING, "VOSPOOF vo degraded: dark")),
    (VoRecovered("dark"), StatusLine(MAV_SEVERITY_INFO, "VOSPOOF vo recovered")),
    (
        GpsLost("no 3D fix for 2.1 s"),
        StatusLine(MAV_SEVERITY_WARNING, "VOSPOOF gps lost: no 3D fix for 2.1 s"),
    ),
    (GpsRecovered(3), StatusLine(MAV_SEVERITY_INFO, "VOSPOOF gps recovered")),
    (
        HeadingFault(-31.6, 40.0, 71.6),
        StatusLine(
            MAV_SEVERITY_WARNING, "VOSPOOF heading fault: compass yaw stepped -32 deg, the camera saw no turn"
        ),
    ),
    (
        LatencyEstimated(0.234, 0.1, True, 0.02, 1.0, 2.0, 30),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF GPS latency 0.23 s (from SEDCP)"),
    ),
    (
        ClockAligned(0.0421, "estimated", True, 412.0, 0.8, "", 0.01),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF camera clock +0.042 s (from 412 deg of turns)"),
    ),
    (
        ReferencesLearned({"course_offset_deg": 2.345, "log_scale": 0.01234}),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF learned course_offset_deg 2.35, log_scale 0.0123"),
    ),
    (ReferencesNotLearned({"log_scale": "no straight flight"}), None),
    (
        ReceiverSpoofing(1, GPS_SPOOFING_STATE_DETECTED, GPS_SPOOFING_STATE_NOT_SPOOFED),
        StatusLine(MAV_SEVERITY_CRITICAL, "VOSPOOF GNSS receiver 1: spoofing DETECTED (was NOT_SPOOFED)"),
    ),
    (
        TurnCheck(True, 0.0345, 0.01, 0.02, 0.1, ""),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF turn check on: timing known to 34 ms"),
    ),
    (
        CameraMirrored(-88.0, -90.0),
        StatusLine(
            MAV_SEVERITY_WARNING,
            "VOSPOOF camera mirrored: image turned -88 deg for a -90 deg turn; not judging "
            "(turn off its flip/mirror setting)",
        ),
    ),
    (InputSkipped("video-0001.times.csv", "its torn last row dropped"), None),
]

# the variants of a type whose wording depends on its fields
VARIANTS: list[tuple[Payload, StatusLine | None]] = [
    (
        LatencyEstimated(0.1, 0.1, False, float("nan"), 1.0, 1.0, 30),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF GPS latency 0.10 s (configured; not observable yet)"),
    ),
    (
        ClockAligned(0.0, "estimated", False, 30.0, 0.0, "too few turns"),
        StatusLine(MAV_SEVERITY_WARNING, "VOSPOOF camera clock not aligned: too few turns"),
    ),
    (
        ClockAligned(-0.25, "configured", True, 0.0, 0.0, "", 0.0),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF camera clock -0.250 s (configured)"),
    ),
    (
        TurnCheck(False, None, None, 0.02, 0.1, "no clock alignment given"),
        StatusLine(MAV_SEVERITY_INFO, "VOSPOOF turn check off: no clock alignment given"),
    ),
    (
        TurnCheck(False, 0.303, 0.003, 0.3, 0.03, "time offset known to 303 ms, 30 ms needed", True),
        StatusLine(
            MAV_SEVERITY_INFO,
            "VOSPOOF turn check off: time offset known to 303 ms, 30 ms needed; steady turns judged "
            "pair by pair",
        ),
    ),
]


@pytest.mark.parametrize("payload,line", CASES + VARIANTS, ids=lambda v: type(v).__name__)
def test_each_event_has_its_line(payload, line):
    assert event_text(Event(500.0, 47.0, 8.0, payload)) == line


def test_the_cases_cover_every_payload_type():
    assert {type(p) for p, _ in CASES} == set(get_args(Payload))


def test_a_place_unknown_is_left_out():
    line = event_text(
        Event(0.0, None, None, SpoofingCleared(StateChange("spoofing_cleared", 0, None, None, 0)))
    )
    assert line == StatusLine(MAV_SEVERITY_INFO, "VOSPOOF spoofing cleared")


def test_an_unlisted_payload_is_an_error_not_silence():
    """At run time too: a type `event_text` does not list raises, where it used to say nothing."""
    with pytest.raises(AssertionError, match="unhandled event payload"):
        event_text(Event(0.0, None, None, object()))
    with pytest.raises(AssertionError):
        assert_never(object())  # type: ignore[arg-type]  # mypy: an object is not Never
