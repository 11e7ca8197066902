"""The measures against the paper's worked example (Tables 1-2) and cases that catch its Eq. 10 typo."""

import math

import numpy as np
import pytest
from vospoof_companion.detection.measures import hod, hod_ad, hod_td, sedcp


def polyline(sides):
    """Points from (length, azimuth from +Y clockwise in degrees) sides, starting at the origin."""
    pts = [0j]
    for d, theta in sides:
        t = math.radians(theta)
        pts.append(pts[-1] + d * complex(math.sin(t), math.cos(t)))
    return np.array(pts)


WORKED_SIDES = [(150, 60), (180, 115), (120, 35), (180, 345)]
# Table 1 of the paper: (first bin, second bin, first portion, second portion), bins numbered from 1.
TABLE_1 = [(2, 3, 100, 50), (3, 4, 80, 100), (1, 2, 26.67, 93.33), (8, 1, 60, 120)]


@pytest.mark.parametrize("side,row", list(zip(WORKED_SIDES, TABLE_1, strict=True)))
def test_paper_table_1_each_side(side, row):
    first, second, p1, p2 = row
    h = hod(polyline([side]), 8)
    assert h[first - 1] == pytest.approx(p1, abs=0.01)
    assert h[second - 1] == pytest.approx(p2, abs=0.01)
    assert h.sum() == pytest.approx(side[0])


def test_paper_worked_example_total():
    """The sum of Table 1's rows. Table 2 of the paper (and the vector quoted from it,
    [86.67, 193.33, 130, 100, 0, 0, 0, 120]) has side DE's two portions swapped: 345 deg is 15 deg
    from bin 1 (0/360 deg) and 30 deg from bin 8 (315 deg), so bin 1 takes the larger share, 120, as
    Table 1, Eq. 10-12 and the reading notes ("60 to bin 8, 120 to bin 1") all say."""
    pts = polyline(WORKED_SIDES)
    assert hod(pts, 8) == pytest.approx([146.6667, 193.3333, 130, 100, 0, 0, 0, 60], abs=1e-3)
    table_2_as_printed = [86.67, 193.33, 130, 100, 0, 0, 0, 120]
    assert hod(pts, 8) != pytest.approx(table_2_as_printed, abs=0.1)
    swapped_de = hod(polyline(WORKED_SIDES[:3]), 8) + np.array([60, 0, 0, 0, 0, 0, 0, 120])
    assert swapped_de == pytest.approx(table_2_as_printed, abs=0.01)


@pytest.mark.parametrize(
    "theta,bins,expected_bins",
    [
        (60, 8, {1: 100, 2: 50}),  # Table 1, AB
        (345, 8, {7: 50, 0: 100}),  # the last bin wraps to the first (Eq. 12)
        (100, 8, {2: 150 * (1 - 10 / 45), 3: 150 * 10 / 45}),
        (200, 8, {4: 150 * (1 - 20 / 45), 5: 150 * 20 / 45}),
        (10, 4, {0: 150 * (1 - 10 / 90), 1: 150 * 10 / 90}),
        (270, 6, {4: 150 * (1 - 30 / 60), 5: 150 * 30 / 60}),
    ],
)
def test_split_uses_the_filled_bins_angle_not_bn_minus_one(theta, bins, expected_bins):
    """With the printed Eq. 10, `(BN - 1) x BI`, every one of these would put weight elsewhere."""
    h = hod(polyline([(150, theta)]), bins)
    expected = np.zeros(bins)
    for b, v in expected_bins.items():
        expected[b] = v
    assert h == pytest.approx(expected, abs=1e-9)
    assert h.sum() == pytest.approx(150)


def test_azimuth_is_from_plus_y_clockwise():
    assert np.argmax(hod(np.array([0, 1j]), 8)) == 0  # north
    assert np.argmax(hod(np.array([0, 1 + 0j]), 8)) == 2  # east: 90 deg
    assert np.argmax(hod(np.array([0, -1 + 0j]), 8)) == 6  # west: 270 deg


def test_zero_displacement_adds_nothing():
    assert hod(np.array([0, 0, 0j]), 8).sum() == 0


def test_hod_ad_range_and_edge_cases():
    a = [1.0, 2, 0, 0]
    assert hod_ad(a, a) == 0.0
    assert hod_ad(a, [3 * x for x in a]) == pytest.approx(0.0, abs=1e-12)
    assert hod_ad([1.0, 0], [0, 1.0]) == pytest.approx(0.5)
    assert hod_ad([0.0] * 4, [0.0] * 4) == 0.0
    assert hod_ad([0.0] * 4, a) == 0.5
    rng = np.random.default_rng(0)
    for _ in range(100):
        v = hod_ad(rng.uniform(0, 1, 8).tolist(), rng.uniform(0, 1, 8).tolist())
        assert 0.0 <= v <= 1.0


def test_hod_ad_keeps_precision_for_tiny_angles():
    """0.002 is the paper's threshold; acos would lose the digits around 1e-6."""
    a = [1.0, 0.0]
    eps = 1e-9
    b = [1.0, eps]
    assert hod_ad(a, b) == pytest.approx(eps / math.pi, rel=1e-6)


def test_hod_ad_matches_the_papers_formula_away_from_zero():
    a = [86.67, 193.33, 130, 100, 0, 0, 0, 120]
    b = [80.0, 200, 120, 110, 5, 0, 0, 115]
    ref = math.acos(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))) / math.pi
    assert hod_ad(a, b) == pytest.approx(ref, rel=1e-9)


def test_hod_td_and_sedcp():
    assert hod_td([1.0, 2, 3], [2.0, 2, 0]) == 4.0
    assert sedcp(np.array([0, 1, 2 + 0j]), np.array([0, 1 + 1j, 5 + 4j])) == pytest.approx(6.0)
