"""OpenSim functions against OpenSim itself (oracle) and scipy; quartic fits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from tsmc.model.functions import (
    Constant,
    Knotted,
    Linear,
    Multiplier,
    Polynomial,
    spline_second_derivatives,
)
from tsmc.osim.functions import affine_quartic, fit_quartic

# gait2354 knee translation knots (x [rad], y [m]).
KNOTS_X = np.array(
    [
        -2.0944,
        -1.74533,
        -1.39626,
        -1.0472,
        -0.698132,
        -0.349066,
        -0.174533,
        0.197344,
        0.337395,
        0.490178,
        1.52146,
        2.0944,
    ]
)
KNOTS_Y = np.array(
    [
        -0.0032,
        0.00179,
        0.00411,
        0.0041,
        0.00212,
        -0.001,
        -0.0031,
        -0.005227,
        -0.005435,
        -0.005574,
        -0.005435,
        -0.00525,
    ]
)
SAMPLES = np.linspace(-2.6, 2.6, 257)  # inside and outside the knots


def _knotted(kind: str, n: int) -> Knotted:
    x, y = KNOTS_X[:n], KNOTS_Y[:n]
    m = np.zeros(n) if kind == "linear" else spline_second_derivatives(x, y, kind)
    return Knotted(tuple(x), tuple(y), kind, tuple(m))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 12])
@pytest.mark.parametrize("kind", ["simm", "linear"])
def test_knotted_matches_opensim(opensim, kind, n):
    cls = opensim.SimmSpline if kind == "simm" else opensim.PiecewiseLinearFunction
    ref = cls()
    for a, b in zip(KNOTS_X[:n], KNOTS_Y[:n], strict=True):
        ref.addPoint(float(a), float(b))
    expected = np.array([ref.calcValue(opensim.Vector(1, float(t))) for t in SAMPLES])
    np.testing.assert_allclose(_knotted(kind, n)(SAMPLES), expected, rtol=0, atol=1e-15)


def test_polynomial_matches_opensim(opensim):
    coefficients = (0.3, -2.0, 0.5, 1.25)
    ref = opensim.PolynomialFunction(opensim.Vector(list(coefficients)))
    expected = np.array([ref.calcValue(opensim.Vector(1, float(t))) for t in SAMPLES])
    np.testing.assert_allclose(Polynomial(coefficients)(SAMPLES), expected, rtol=1e-14, atol=1e-14)


def test_natural_spline_matches_scipy_inside_knots():
    spline = _knotted("natural", 12)
    inside = np.linspace(KNOTS_X[0], KNOTS_X[-1], 301)
    reference = CubicSpline(KNOTS_X, KNOTS_Y, bc_type="natural")(inside)
    np.testing.assert_allclose(spline(inside), reference, rtol=0, atol=1e-15)


def test_affine_detection():
    assert Linear(2.0, 0.5).affine() == (2.0, 0.5)
    assert Constant(0.3).affine() == (0.0, 0.3)
    assert Multiplier(Linear(1.0, 0.1), 2.0).affine() == (2.0, 0.2)
    assert Polynomial((0.0, 0.0, 3.0, 1.0)).affine() == (3.0, 1.0)
    assert Polynomial((1.0, 3.0, 1.0)).affine() is None
    line = Knotted((-1.0, 0.0, 2.0), (-0.5, 0.0, 1.0), "simm", (0.0, 0.0, 0.0))
    slope, intercept = line.affine()
    assert slope == pytest.approx(0.5, abs=1e-15) and intercept == pytest.approx(0.0, abs=1e-15)
    assert _knotted("simm", 12).affine() is None


def test_fit_quartic_is_exact_for_quartics_and_bounded_otherwise():
    coef = np.array([0.1, -0.4, 0.25, 0.05, -0.02])
    fit = fit_quartic(lambda x: np.polynomial.polynomial.polyval(x, coef), -2.0, 1.0)
    np.testing.assert_allclose(fit.coefficients, coef, rtol=0, atol=1e-12)
    assert fit.max_error < 1e-12
    spline = _knotted("simm", 12)
    fit = fit_quartic(spline, -2.0944, 0.174533)
    dense = np.linspace(-2.0944, 0.174533, 5001)
    error = np.abs(np.polynomial.polynomial.polyval(dense, fit.coefficients) - spline(dense))
    assert error.max() == pytest.approx(fit.max_error, rel=0.02)
    # near minimax: no worse than the least-squares quartic of numpy
    ls = np.polynomial.polynomial.polyfit(dense, spline(dense), 4)
    ls_error = np.abs(np.polynomial.polynomial.polyval(dense, ls) - spline(dense)).max()
    assert fit.max_error <= ls_error * 1.0001
    print(
        f"knee spline quartic: max error {fit.max_error * 1e3:.4f} mm (least squares "
        f"{ls_error * 1e3:.4f} mm)"
    )


def test_affine_quartic():
    fit = affine_quartic(2.0, -0.5)
    assert fit.coefficients == (-0.5, 2.0, 0.0, 0.0, 0.0) and fit.exact and fit.max_error == 0.0
