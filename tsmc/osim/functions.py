"""OpenSim function elements read from a model file, and their quartic fits for MuJoCo.

:func:`read_function` reads ``Constant``, ``LinearFunction``, ``PolynomialFunction``,
``SimmSpline``, ``NaturalCubicSpline``, ``PiecewiseLinearFunction`` and
``MultiplierFunction`` elements into the functions of :mod:`tsmc.model.functions`, which
evaluate them and their derivatives.

MuJoCo ties joints with a quartic, ``y = a0 + a1 x + a2 x^2 + a3 x^3 + a4 x^4``
(``equality/joint/polycoef``): :func:`fit_quartic` fits one over a range and reports its
largest error.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from tsmc.model.functions import (
    Constant,
    Function,
    Knotted,
    Linear,
    Multiplier,
    Polynomial,
)
from tsmc.osim.document import OsimDocument

FUNCTION_TAGS = (
    "Constant",
    "LinearFunction",
    "PolynomialFunction",
    "SimmSpline",
    "NaturalCubicSpline",
    "PiecewiseLinearFunction",
    "MultiplierFunction",
)

def read_function(doc: OsimDocument, elem: ET.Element) -> Function:
    """Read the function element ``elem`` (one of :data:`FUNCTION_TAGS`).

    Raises:
        FileFormatError: Unsupported function type or malformed data, naming the element.
    """
    tag = elem.tag
    if tag == "Constant":
        return Constant(doc.number(elem, "value"))
    if tag == "LinearFunction":
        coef = doc.floats(elem, "coefficients", 2)
        return Linear(float(coef[0]), float(coef[1]))
    if tag == "PolynomialFunction":
        return Polynomial(tuple(float(c) for c in doc.floats(elem, "coefficients")))
    if tag == "MultiplierFunction":
        return Multiplier(
            read_function(doc, wrapped_function(doc, elem)), doc.number(elem, "scale", 1.0)
        )
    if tag in ("SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction"):
        x = doc.floats(elem, "x")
        y = doc.floats(elem, "y")
        if x.size != y.size or x.size == 0:
            raise doc.error(elem, f"<x> and <y> need the same, nonzero size ({x.size} vs {y.size})")
        if np.any(np.diff(x) <= 0):
            raise doc.error(elem, "<x> must be strictly increasing")
        kind = {"SimmSpline": "simm", "NaturalCubicSpline": "natural"}.get(tag, "linear")
        return Knotted.through(x, y, kind)
    raise doc.error(
        elem, f"function type <{tag}> is not supported; supported: {', '.join(FUNCTION_TAGS)}"
    )


def wrapped_function(doc: OsimDocument, owner: ET.Element, tag: str = "function") -> ET.Element:
    """The function element held by ``owner``: ``<function><X/></function>`` (OpenSim 3,
    MultiplierFunction) or a direct child ``<X name="function">`` (OpenSim 4)."""
    holder = owner.find(tag)
    if holder is not None:
        inner = list(holder)
        if len(inner) != 1:
            raise doc.error(holder, f"<{tag}> must hold exactly one function, has {len(inner)}")
        return inner[0]
    for child in owner:
        if child.tag in FUNCTION_TAGS and child.get("name") == tag:
            return child
    for child in owner:
        if child.tag in FUNCTION_TAGS:
            return child
    raise doc.error(owner, f"missing <{tag}>")


@dataclass(frozen=True)
class QuarticFit:
    """A quartic ``y = Σ c[k] x^k`` fitted to a function over ``[lo, hi]``.

    Attributes:
        coefficients: ``(a0, a1, a2, a3, a4)`` (MuJoCo's ``polycoef``).
        max_error: Largest ``|fit - f|`` over a dense grid of the range (units of ``f``).
        exact: ``True`` when the function is affine, so the fit is exact.
    """

    coefficients: tuple[float, float, float, float, float]
    max_error: float
    exact: bool


def fit_quartic(f, lo: float, hi: float, *, n_samples: int = 801) -> QuarticFit:
    """Fit MuJoCo's equality quartic to ``f`` over ``[lo, hi]``, near minimax.

    Least squares on Chebyshev-distributed samples, refined by Lawson's iteratively
    reweighted least squares towards the minimax (equioscillating) fit.

    Args:
        f: Vectorised callable ``x (n,) -> y (n,)``.
        lo, hi: The range, ``lo < hi``.
        n_samples: Samples of the range.

    Returns:
        The fit and its largest error over the samples.
    """
    theta = np.linspace(np.pi, 0.0, n_samples)
    x = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.cos(theta)
    y = np.asarray(f(x), dtype=np.float64)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = (x - mid) / half
    basis = np.polynomial.chebyshev.chebvander(u, 4)
    weights = np.full(x.size, 1.0 / x.size)
    best = None
    for _ in range(40):
        sw = np.sqrt(weights)
        coef_u, *_ = np.linalg.lstsq(basis * sw[:, None], y * sw, rcond=None)
        err = np.abs(basis @ coef_u - y)
        if best is None or err.max() < best[1]:
            best = (coef_u, err.max())
        if err.max() <= 1e-15 * max(1.0, float(np.abs(y).max())):
            break
        weights = weights * err
        total = weights.sum()
        if total == 0.0:
            break
        weights /= total
    coef_u = best[0]
    # Chebyshev in u = (x - mid) / half  ->  monomials in x.
    power_u = np.polynomial.chebyshev.cheb2poly(coef_u)
    poly_x = np.polynomial.Polynomial(power_u)(np.polynomial.Polynomial([-mid / half, 1 / half]))
    coef = np.zeros(5)
    coef[: poly_x.coef.size] = poly_x.coef[:5]
    dense = np.linspace(lo, hi, 2 * n_samples)
    max_error = float(np.max(np.abs(np.polynomial.polynomial.polyval(dense, coef) - f(dense))))
    return QuarticFit(tuple(float(c) for c in coef), max_error, exact=False)


def affine_quartic(slope: float, intercept: float) -> QuarticFit:
    """The exact 'fit' of an affine function."""
    return QuarticFit((float(intercept), float(slope), 0.0, 0.0, 0.0), 0.0, exact=True)
