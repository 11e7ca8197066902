import cmath
import math

import numpy as np
import pytest
from vospoof_companion.geometry.conformal import fit_endpoints, fit_least_squares


def transformed(points, rot_deg, scale, shift):
    return shift + scale * cmath.exp(1j * math.radians(rot_deg)) * points


@pytest.mark.parametrize("fit", [fit_endpoints, fit_least_squares])
def test_recovers_rotation_scale_translation(fit):
    src = np.array([0, 10 + 3j, 25 + 1j, 40 - 5j, 52 + 2j])
    dst = transformed(src, 37.0, 0.04, 3 - 2j)
    sim = fit(src, dst, min_span=1.0)
    assert sim is not None
    assert sim.scale == pytest.approx(0.04)
    assert math.degrees(sim.rotation_rad) == pytest.approx(37.0)
    assert sim.translation == pytest.approx(3 - 2j)
    assert np.allclose(sim.apply(src), dst)


def test_endpoints_fit_maps_the_first_and_last_points_exactly_even_with_a_bent_middle():
    src = np.array([0, 10, 20 + 8j, 30])
    dst = np.array([1 + 1j, 2 + 1j, 3 + 1j, 4 + 1j])
    sim = fit_endpoints(src, dst, min_span=1.0)
    assert sim is not None
    out = sim.apply(src)
    assert out[0] == pytest.approx(dst[0]) and out[-1] == pytest.approx(dst[-1])
    assert abs(out[2] - dst[2]) > 0.5


@pytest.mark.parametrize("fit", [fit_endpoints, fit_least_squares])
def test_coincident_control_points_are_not_judgeable(fit):
    hover = np.zeros(5, dtype=complex) + 0.3j
    line = np.arange(5) * (3 + 4j)
    assert fit(hover, hover, min_span=1.0) is None
    assert fit(hover, line, min_span=1.0) is None  # the source has no extent: no scale, no rotation
    assert fit(line, hover, min_span=1.0) is None  # the target has none: a zero scale is no fit either
    # control points closer than min_span count as coincident; just beyond it they do not
    assert fit(line * 0.9 / abs(line[-1]), line, min_span=1.0) is None
    assert fit(line * 4.0 / abs(line[-1]), line, min_span=1.0) is not None


def test_a_closed_loop_has_coincident_endpoints_but_extent_for_least_squares():
    loop = np.array([0, 10, 10 + 10j, 10j, 0])
    assert fit_endpoints(loop, loop + 1, min_span=1.0) is None
    sim = fit_least_squares(loop, loop + 1, min_span=1.0)
    assert sim is not None and sim.a == pytest.approx(1.0) and sim.translation == pytest.approx(1.0)


def test_a_nan_point_is_no_fit_for_least_squares_and_ignored_between_the_endpoints():
    src, dst = np.array([0, np.nan, 5 + 0j]), np.array([0, 1, 2 + 0j])
    assert fit_least_squares(src, dst, 1.0) is None
    sim = fit_endpoints(src, dst, 1.0)  # the middle point is not a control point
    assert sim is not None and sim.apply(src[[0, 2]]) == pytest.approx(dst[[0, 2]])


def test_nan_never_comes_out_of_the_endpoint_fit():
    assert fit_endpoints(np.array([0, 1, np.nan + 0j]), np.array([0, 1, 2 + 0j]), 0.1) is None
    assert fit_endpoints(np.array([0, 1, 2 + 0j]), np.array([0, 1, np.nan + 0j]), 0.1) is None
