"""The incremental detector and the batch path agree; the decision rule; time order."""

import dataclasses

import pytest
from vospoof_companion.detection import Detector, detect_flight
from vospoof_companion.detection.decision import Declarer
from vospoof_companion.detection.params import ParamError, shipped
from vospoof_companion.detection.types import WindowResult
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario


@pytest.mark.parametrize("k", [9, 15, 21])
def test_one_at_a_time_equals_all_at_once(k):
    params = shipped(window=k)
    kfs = keyframes_from_scenario(tr.bends(), NoiseModel(), seed=5)
    batch = detect_flight(kfs, params)
    det = Detector(params)
    live = [o for o in (det.update(kf) for kf in kfs) if o.window is not None]
    assert live == batch
    assert len(batch) == len(kfs) - k + 1
    assert any(o.change for o in batch)


def test_windows_come_out_half_a_window_late():
    det = Detector(shipped(window=9))
    kfs = keyframes_from_scenario(tr.straight(n=12), NoiseModel.none())
    outs = [det.update(kf) for kf in kfs]
    assert [o.window is None for o in outs[:8]] == [True] * 8
    w8, w11 = outs[8].window, outs[11].window
    assert w8 is not None and w11 is not None and w8.center_index == 4 and w11.center_index == 7


def test_keyframes_out_of_time_order_are_refused():
    det = Detector()
    kfs = keyframes_from_scenario(tr.straight(n=3), NoiseModel.none())
    det.update(kfs[1])
    with pytest.raises(ValueError, match="time order"):
        det.update(kfs[0])


def window(i, flagged, judged=True):
    return WindowResult(
        center_index=i,
        center_time_s=100.0 + i,
        start_time_s=0,
        end_time_s=0,
        lat_deg=1.0 * i,
        lon_deg=2.0,
        judged=judged,
        flags={"sedcp": flagged, "hod_ad": False} if judged else {},
    )


def test_declared_at_ceil_half_of_k_and_reports_the_onset():
    dec = Declarer(shipped(window=9))
    pattern = [False, True, False, True, True, True, True]
    changes = [dec.update(window(i, f)) for i, f in enumerate(pattern)]
    assert changes[:6] == [None] * 6
    c = changes[6]
    assert c is not None
    assert c.kind == "spoofing_declared" and c.votes == 5 and c.of == 7
    assert c.center_index == 6 and c.time_s == 106.0
    assert c.onset_index == 1 and c.onset_time_s == 101.0 and c.onset_lat_deg == 1.0


def test_unjudged_windows_neither_vote_nor_clear():
    dec = Declarer(shipped(window=3, clear_after=2))
    assert dec.update(window(0, True)) is None
    assert dec.update(window(1, False, judged=False)) is None
    declared = dec.update(window(2, True))
    assert declared is not None and declared.kind == "spoofing_declared"
    for i in range(3, 20):
        assert dec.update(window(i, False, judged=False)) is None
    assert dec.declared
    assert dec.update(window(20, False)) is None
    cleared = dec.update(window(21, False))
    assert cleared is not None and cleared.kind == "spoofing_cleared"
    assert not dec.declared


def test_a_flag_resets_the_clean_run():
    dec = Declarer(shipped(window=3, clear_after=3))
    dec.update(window(0, True))
    dec.update(window(1, True))
    assert dec.declared
    seq = [False, False, True, False, False, False]
    kinds = [getattr(dec.update(window(2 + i, f)), "kind", None) for i, f in enumerate(seq)]
    assert kinds == [None, None, None, None, None, "spoofing_cleared"]


def test_all_combine_needs_every_declaration_measure():
    p = shipped(window=3, declare_measures=("sedcp", "hod_ad"), declare_combine="all")
    dec = Declarer(p)
    for i in range(5):
        assert dec.update(window(i, True)) is None  # hod_ad never flags
    p_any = dataclasses.replace(p, declare_combine="any")
    dec = Declarer(p_any)
    assert [dec.update(window(i, True)) is None for i in range(2)] == [True, False]


@pytest.mark.parametrize(
    "kw,key",
    [
        ({"window": 8}, "detector.window"),
        ({"window": 1}, "detector.window"),
        ({"fit": "affine"}, "detector.fit"),
        ({"thresholds": {"sedcp": -1}}, "detector.thresholds.sedcp"),
        ({"thresholds": {"bogus": 1}}, "detector.thresholds.bogus"),
        ({"declare_measures": ("hod_td",), "thresholds": {"sedcp": 0.3}}, "detector.declare.measures"),
        ({"declare_votes": 99}, "detector.declare.votes"),
        ({"min_gps_span_m": 0.0}, "detector.min_gps_span_m"),
    ],
)
def test_bad_parameters_name_the_key_and_value(kw, key):
    with pytest.raises(ParamError, match=key.replace(".", r"\.")):
        shipped(**kw)
