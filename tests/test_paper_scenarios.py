"""The paper's scenarios (Tables 3-6, Fig. 18) on point trajectories, with GPS noise modelled as a
Gauss-Markov process (sigma 0.75 m, tau 60 s) plus 0.2 m white noise, and VO noise of 0.3 deg and 1 %
per keyframe step. What is asserted is what the paper reports, qualitatively; thresholds are calibrated
on clean flights whose seeds the assertions never use."""

import dataclasses
import itertools
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from vospoof_companion.config import load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.detection import detect_flight
from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.sim import trajectories as tr
from vospoof_companion.sim.point_flight import NoiseModel, keyframes_from_scenario
from vospoof_companion.sim.point_scenarios import calibrate_points, count_scenario

NOISE = NoiseModel()
CAL_SEEDS = range(10)
TEST_SEEDS = (100, 101, 102)
HEADINGS = (0.0, 20.0, 45.0, 70.0)
# the paper's method as published (its thresholds, declared on SEDCP alone)
PAPER = detector_params(load_config(Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"))


@cache
def calibrated(k: int) -> DetectorParams:
    thresholds = calibrate_points(
        dataclasses.replace(PAPER, window=k), NOISE, CAL_SEEDS, HEADINGS, margin=1.25
    )
    return dataclasses.replace(PAPER, window=k, thresholds=thresholds)


def series(sc, k, seed=None, measure="sedcp"):
    noise = NoiseModel.none() if seed is None else NOISE
    out = detect_flight(
        keyframes_from_scenario(sc, noise, seed=seed or 0), dataclasses.replace(PAPER, window=k)
    )
    windows = [o.window for o in out if o.window is not None]
    assert len(windows) == len(out)  # the batch path yields one window per output
    return np.array([w.center_index for w in windows]), np.array([w.measures[measure] for w in windows])


@pytest.mark.parametrize("k", [9, 15, 21])
@pytest.mark.parametrize("heading", [5.0, 30.0, 60.0, 85.0])
@pytest.mark.parametrize("seed", TEST_SEEDS)
def test_clean_straight_flight_flags_no_window(k, heading, seed):
    sc = tr.straight(heading_deg=heading)
    r = count_scenario(sc, calibrated(k), NOISE, seed)
    assert sum(r.flagged_genuine.values()) == 0 and r.declared_at is None


@pytest.mark.parametrize("k", [9, 15, 21])
@pytest.mark.parametrize("seed", [None, *TEST_SEEDS])
def test_sedcp_peaks_at_the_redirection(k, seed):
    idx, v = series(tr.redirection(20.0), k, seed)
    assert abs(idx[np.argmax(v)] - 32) <= 2  # the bend is the step into keyframe 33


@pytest.mark.parametrize("seed", TEST_SEEDS)
def test_redirection_is_declared_at_its_onset(seed):
    r = count_scenario(tr.redirection(20.0), calibrated(9), NOISE, seed)
    assert r.declared_at is not None and 31 <= r.declared_at <= 35


def nearest(values, target):
    return min(values, key=lambda v: abs(v - target))


def test_sedcp_peaks_at_each_bend():
    idx, v = series(tr.bends(), 9)
    peaks = [int(idx[j]) for j in range(1, len(v) - 1) if v[j] > v[j - 1] and v[j] >= v[j + 1] and v[j] > 1.0]
    assert [nearest(peaks, b) for b in (33, 55, 76)] == [32, 54, 75] or all(
        min(abs(p - b) for p in peaks) <= 1 for b in (33, 55, 76)
    )


@pytest.mark.parametrize("ratio", [1.1, 1.2, 1.3])
def test_hod_measures_stay_near_zero_on_a_velocity_only_spoof(ratio):
    sc = tr.velocity(ratio)
    for m in ("hod_ad", "hod_td"):
        assert series(sc, 9, None, m)[1].max() < 1e-6
    assert series(sc, 9, None, "sedcp")[1].max() > 0.5
    for seed in TEST_SEEDS:
        r = count_scenario(sc, calibrated(9), NOISE, seed)
        assert r.detected["hod_ad"] == 0 and r.detected["hod_td"] == 0
        assert r.detected["sedcp"] > 0


@pytest.mark.parametrize(
    "make",
    [lambda: tr.redirection(20.0), tr.bends, lambda: tr.velocity(1.2)],
    ids=["redirection", "bends", "velocity"],
)
@pytest.mark.parametrize("seed", TEST_SEEDS)
def test_larger_windows_flag_more_fake_positions(make, seed):
    counts = [count_scenario(make(), calibrated(k), NOISE, seed).detected["sedcp"] for k in (9, 15, 21)]
    assert counts[0] < counts[1] < counts[2]


def test_bends_are_seen_by_hod_and_more_with_larger_windows():
    counts = [count_scenario(tr.bends(), calibrated(k), NOISE, 100).detected for k in (9, 15, 21)]
    for m in ("hod_ad", "hod_td"):
        assert 0 < counts[0][m] < counts[1][m] < counts[2][m]


def test_incremental_spoof_measures_keep_growing_inside_the_spoof():
    """Scenario 3: the measures rise continuously during an incremental redirection."""
    sc = tr.incremental(1.0)
    for k in (15, 21):
        idx, v = series(sc, k)
        inside = (idx >= sc.onset + k // 2) & (idx <= sc.n - 1 - k // 2)
        assert np.corrcoef(idx[inside], v[inside])[0, 1] > 0.95
        assert (v[~(idx >= sc.onset - k // 2)] < 1e-6).all()


def test_sedcp_sensitivity_grows_with_the_drift_angle():
    """Fig. 18: the peak at the onset grows with the drift angle, 1 to 5 deg."""
    peaks = [series(tr.redirection(float(a)), 9)[1].max() for a in range(1, 6)]
    assert all(b > a for a, b in itertools.pairwise(peaks))
    noisy = [
        np.mean([series(tr.redirection(float(a)), 9, s)[1].max() for s in TEST_SEEDS]) for a in (1, 3, 5)
    ]
    assert noisy[0] < noisy[1] < noisy[2]
