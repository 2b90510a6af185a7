"""The not-a-knot cubic spline against scipy's CubicSpline, an independent implementation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from tsmc.geometry.cubic import NotAKnotSpline


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 60])
@pytest.mark.parametrize("width", [None, 1, 3])
def test_matches_scipy_on_random_knots(n, width):
    rng = np.random.default_rng(n * 10 + (width or 0))
    t = np.cumsum(rng.uniform(0.005, 0.05, n))  # non-uniform, as rounded TRC times are
    y = rng.normal(size=(n,) if width is None else (n, width))
    ours = NotAKnotSpline(t, y)
    reference = CubicSpline(t, y, axis=0, bc_type="not-a-knot")
    times = np.concatenate([t, np.linspace(t[0], t[-1], 97)])
    scale = np.abs(y).max() / (t[-1] - t[0]) ** 2
    for nu in range(3):
        expected = reference(times, nu)
        got = ours(times, nu)
        assert got.shape == expected.shape
        tolerance = 1e-11 * scale * max(1.0, (t[-1] - t[0]) ** (2 - nu))
        np.testing.assert_allclose(got, expected, rtol=1e-11, atol=tolerance)
    np.testing.assert_allclose(ours(t), y, rtol=0, atol=1e-13 * np.abs(y).max())


def test_reproduces_a_cubic_exactly_and_a_scalar_time():
    """A cubic is its own not-a-knot spline (the end conditions hold for it)."""
    t = np.array([0.0, 0.3, 0.5, 1.1, 1.2, 2.0])
    y = 1.0 - 2.0 * t + 0.5 * t**2 + 0.25 * t**3
    spline = NotAKnotSpline(t, y)
    probe = np.linspace(0.0, 2.0, 41)
    np.testing.assert_allclose(spline(probe), 1.0 - 2.0 * probe + 0.5 * probe**2
                               + 0.25 * probe**3, atol=1e-13)
    np.testing.assert_allclose(spline(probe, 1), -2.0 + probe + 0.75 * probe**2, atol=1e-12)
    np.testing.assert_allclose(spline(probe, 2), 1.0 + 1.5 * probe, atol=1e-11)
    assert spline(0.7).shape == ()
    with pytest.raises(ValueError):
        spline(0.7, 3)
