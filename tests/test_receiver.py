"""The GNSS receiver's own spoofing flag: transitions, what each keyframe carries, and its vote."""

import dataclasses

import pytest
from pymavlink.dialects.v20 import all as mav
from vospoof_companion.daemon.ground_station import event_text
from vospoof_companion.detection import Detector, detect_flight
from vospoof_companion.detection.params import DetectorParams, shipped
from vospoof_companion.detection.receiver import with_receiver_vote
from vospoof_companion.detection.types import WindowResult
from vospoof_companion.mavlink.messages import spoofing_state_name
from vospoof_companion.pipeline.events import Event, ReceiverSpoofing
from vospoof_companion.pipeline.receiver import ReceiverFlags
from vospoof_companion.pipeline.telemetry import IntegritySample
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario

NOT_SPOOFED, MITIGATED, DETECTED = (
    mav.GPS_SPOOFING_STATE_NOT_SPOOFED,
    mav.GPS_SPOOFING_STATE_MITIGATED,
    mav.GPS_SPOOFING_STATE_DETECTED,
)
THRESHOLDS = {"sedcp": 0.31, "gnss_spoofing": 2.0}


def sedcp_only(**changes: object) -> DetectorParams:
    """The shipped defaults declaring on SEDCP alone (and the receiver's vote where asked)."""
    return shipped(**{"declare_measures": ("sedcp",), "declare_immediate": (), **changes})


def sample(t, state, receiver=0):
    return IntegritySample(t, receiver, state, mav.GPS_JAMMING_STATE_NOT_JAMMED)


def test_a_transition_is_reported_once_per_change_and_per_receiver():
    flags = ReceiverFlags()
    got = [
        flags.add(sample(t, s, r)) for t, s, r in [(0, 1, 0), (1, 1, 0), (1.5, 1, 1), (2, 3, 0), (3, 3, 0)]
    ]
    assert [(g.receiver, g.state, g.was) if g else None for g in got] == [
        (0, NOT_SPOOFED, None),
        None,
        (1, NOT_SPOOFED, None),
        (0, DETECTED, NOT_SPOOFED),
        None,
    ]
    assert spoofing_state_name(DETECTED) == "DETECTED"


def test_a_keyframe_keeps_the_worst_since_the_one_before_or_the_state_that_holds():
    flags = ReceiverFlags()
    assert flags.worst(None, 10.0) is None
    for t, s in [(1, NOT_SPOOFED), (2, DETECTED), (3, NOT_SPOOFED)]:
        flags.add(sample(t, s))
    assert flags.worst(0.5, 3.5) == DETECTED  # a DETECTED between two keyframes is not lost
    assert flags.worst(2.5, 3.5) == NOT_SPOOFED
    assert flags.worst(5.0, 9.0) == NOT_SPOOFED  # nothing in between: the last state holds
    assert flags.worst(None, 1.5) == NOT_SPOOFED
    flags.add(sample(4, MITIGATED, receiver=1))
    assert flags.worst(3.5, 5.0) == MITIGATED  # receiver 0's NOT_SPOOFED holds, 1 is worse


def window(judged=True):
    return WindowResult(0, 0.0, 0.0, 0.0, None, None, judged, measures={"sedcp": 0.1}, flags={"sedcp": False})


@pytest.mark.parametrize(
    "threshold,states,flag",
    [(2.0, [1, 3, 1], True), (2.0, [1, 2, None], False), (1.0, [1, 2, None], True), (2.0, [1, 1, 1], False)],
)
def test_the_worst_state_of_the_window_flags_above_its_threshold(threshold, states, flag):
    p = sedcp_only(thresholds={"sedcp": 0.31, "gnss_spoofing": threshold})
    w = with_receiver_vote(window(), states, p)
    assert w.flags["gnss_spoofing"] is flag and w.measures["gnss_spoofing"] == max(s for s in states if s)
    assert w.flags["sedcp"] is False  # the camera's own flags are untouched


def test_no_vote_without_a_state_a_threshold_or_a_judgement():
    p = sedcp_only(thresholds=THRESHOLDS)
    assert with_receiver_vote(window(), [None, None], p) == window()
    assert with_receiver_vote(window(False), [3, 3], p) == window(False)
    assert with_receiver_vote(window(), [3, 3], sedcp_only(thresholds={"sedcp": 0.31})) == window()


def clean_flight_with_receiver(detected_from: int):
    kfs = keyframes_from_scenario(tr.straight(n=30), NoiseModel(), seed=3)
    return [
        dataclasses.replace(kf, gnss_spoofing=DETECTED if kf.index >= detected_from else NOT_SPOOFED)
        for kf in kfs
    ]


@pytest.mark.parametrize(
    "measures,combine,declared",
    [
        (("sedcp",), "any", False),  # off by default: the receiver does not vote
        (("sedcp", "gnss_spoofing"), "any", True),  # one more vote
        (("sedcp", "gnss_spoofing"), "all", False),  # camera and receiver must agree
    ],
)
def test_the_receiver_votes_only_where_declare_measures_names_it(measures, combine, declared):
    p = sedcp_only(thresholds=THRESHOLDS, declare_measures=measures, declare_combine=combine)
    kfs = clean_flight_with_receiver(detected_from=15)
    batch = detect_flight(kfs, p)
    det = Detector(p)
    assert [o for o in (det.update(kf) for kf in kfs) if o.window is not None] == batch
    changes = [o.change for o in batch if o.change]
    assert bool(changes) is declared
    if declared:
        c = changes[0]
        assert c.measures == ("gnss_spoofing",) and c.fired["gnss_spoofing"] == (3.0, 2.0)
        assert (
            c.onset_index is not None and c.onset_index >= 15 - p.half
        )  # the first window that holds a DETECTED keyframe


@pytest.mark.parametrize(
    "state,was,severity,text",
    [
        (NOT_SPOOFED, None, mav.MAV_SEVERITY_INFO, "VOSPOOF GNSS receiver 0: spoofing NOT_SPOOFED"),
        (MITIGATED, NOT_SPOOFED, mav.MAV_SEVERITY_WARNING, "spoofing MITIGATED (was NOT_SPOOFED)"),
        (DETECTED, MITIGATED, mav.MAV_SEVERITY_CRITICAL, "spoofing DETECTED (was MITIGATED)"),
    ],
)
def test_the_ground_station_is_told_each_transition(state, was, severity, text):
    line = event_text(Event(0.0, None, None, ReceiverSpoofing(0, state, was)))
    assert line is not None and line.severity == severity and line.text.endswith(text)
