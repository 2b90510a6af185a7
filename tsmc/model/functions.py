"""OpenSim functions of one variable: value, first and second derivative, and their record.

Supported (OpenSim class → here): ``Constant`` → :class:`Constant`, ``LinearFunction`` →
:class:`Linear`, ``PolynomialFunction`` → :class:`Polynomial`, ``SimmSpline``,
``NaturalCubicSpline`` and ``PiecewiseLinearFunction`` → :class:`Knotted`,
``MultiplierFunction`` → :class:`Multiplier`; :class:`Rescaled` is ``f(x / a)``, a function
of a coordinate written as one of the joint value ``a · q``.

- ``SimmSpline`` is the interpolating cubic spline of Forsythe, Malcolm & Moler (1977): at
  each end the spline's third derivative equals that of the cubic through the four end
  knots (the parabola through three knots, a straight line through two); outside the
  knots it continues along the end tangents.
- ``NaturalCubicSpline`` has zero second derivative at both ends, and the same linear
  extrapolation.
- ``PiecewiseLinearFunction`` interpolates linearly and extrapolates the end segments.

Derivatives are those OpenSim's ``calcDerivative`` gives: of the cubic (or linear) piece
inside the knots; outside them the end tangent's slope and a zero second derivative.

**Record.** :func:`function_record` writes a function as a flat tuple of numbers and
:func:`function_from_record` reads it back (the converter stores the exact coupling
functions of dependent joints, :data:`tsmc.model.keys.COUPLING_PREFIX`). A record is a
type code followed by the parameters: ``[0, value]`` (Constant), ``[1, slope, intercept]``
(Linear), ``[2, c_n … c_0]`` (Polynomial, highest power first as OpenSim writes it),
``[3 | 4 | 5, x_0 … x_{n−1}, y_0 … y_{n−1}]`` (SimmSpline, NaturalCubicSpline,
PiecewiseLinearFunction), ``[6, scale, inner…]`` (Multiplier) and ``[7, a, inner…]``
(Rescaled).
"""

from __future__ import annotations

import functools
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError

__all__ = ["Constant", "Function", "Knotted", "Linear", "Multiplier", "Polynomial",
           "Rescaled", "function_from_record", "function_record", "spline_second_derivatives"]

_AFFINE_RTOL = 1e-10
Derivatives = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


class Function:
    """A scalar function of one variable ``f(x)``, with ``f′`` and ``f″``."""

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """``f(x)``, vectorised over ``x``."""
        return self.derivatives(x)[0]

    def derivatives(self, x: ArrayLike) -> Derivatives:
        """``(f, f′, f″)`` at ``x``, each of ``x``'s shape."""
        raise NotImplementedError

    def at(self, x: float) -> tuple[float, float, float]:
        """``(f, f′, f″)`` at one ``x``, as Python floats (the fast path for one state)."""
        f, f1, f2 = self.derivatives(x)
        return float(f), float(f1), float(f2)

    def affine(self) -> tuple[float, float] | None:
        """``(slope, intercept)`` when the function is exactly affine, else ``None``."""
        raise NotImplementedError

    def describe(self) -> str:
        """The OpenSim type, e.g. ``MultiplierFunction(SimmSpline)``."""
        raise NotImplementedError


@dataclass(frozen=True)
class Constant(Function):
    value: float

    def derivatives(self, x: ArrayLike) -> Derivatives:
        zero = np.zeros(np.shape(x))
        return np.full(np.shape(x), self.value, dtype=np.float64), zero, zero.copy()

    def at(self, x: float) -> tuple[float, float, float]:
        return self.value, 0.0, 0.0

    def affine(self) -> tuple[float, float]:
        return 0.0, self.value

    def describe(self) -> str:
        return "Constant"


@dataclass(frozen=True)
class Linear(Function):
    slope: float
    intercept: float

    def derivatives(self, x: ArrayLike) -> Derivatives:
        t = np.asarray(x, dtype=np.float64)
        return self.slope * t + self.intercept, np.full(t.shape, self.slope), np.zeros(t.shape)

    def at(self, x: float) -> tuple[float, float, float]:
        return self.slope * x + self.intercept, self.slope, 0.0

    def affine(self) -> tuple[float, float]:
        return self.slope, self.intercept

    def describe(self) -> str:
        return "LinearFunction"


@dataclass(frozen=True)
class Polynomial(Function):
    """``c[0] x^n + c[1] x^(n-1) + … + c[n]`` (OpenSim's order: highest power first)."""

    coefficients: tuple[float, ...]

    def derivatives(self, x: ArrayLike) -> Derivatives:
        c = np.asarray(self.coefficients, dtype=np.float64)
        t = np.asarray(x, dtype=np.float64)
        return (np.polyval(c, t), np.polyval(np.polyder(c), t) * np.ones(t.shape),
                np.polyval(np.polyder(c, 2), t) * np.ones(t.shape))

    def at(self, x: float) -> tuple[float, float, float]:
        f = f1 = f2 = 0.0
        for c in self.coefficients:  # Horner for p, p′ and p″ together
            f2 = f2 * x + 2.0 * f1
            f1 = f1 * x + f
            f = f * x + c
        return f, f1, f2

    def affine(self) -> tuple[float, float] | None:
        c = np.asarray(self.coefficients)
        if c.size > 2 and np.any(c[:-2] != 0.0):
            return None
        padded = np.concatenate([np.zeros(2), c])[-2:]
        return float(padded[0]), float(padded[1])

    def describe(self) -> str:
        return "PolynomialFunction"


@dataclass(frozen=True)
class Multiplier(Function):
    """``scale · function(x)``."""

    function: Function
    scale: float

    def derivatives(self, x: ArrayLike) -> Derivatives:
        f, f1, f2 = self.function.derivatives(x)
        return self.scale * f, self.scale * f1, self.scale * f2

    def at(self, x: float) -> tuple[float, float, float]:
        f, f1, f2 = self.function.at(x)
        return self.scale * f, self.scale * f1, self.scale * f2

    def affine(self) -> tuple[float, float] | None:
        inner = self.function.affine()
        return None if inner is None else (self.scale * inner[0], self.scale * inner[1])

    def describe(self) -> str:
        return f"MultiplierFunction({self.function.describe()})"


@dataclass(frozen=True)
class Rescaled(Function):
    """``function(x / a)``: a function of the coordinate q as one of the joint value x = a q,
    so ``f′ = function′ / a`` and ``f″ = function″ / a²``."""

    function: Function
    a: float

    def derivatives(self, x: ArrayLike) -> Derivatives:
        f, f1, f2 = self.function.derivatives(np.asarray(x, dtype=np.float64) / self.a)
        return f, f1 / self.a, f2 / (self.a * self.a)

    def at(self, x: float) -> tuple[float, float, float]:
        f, f1, f2 = self.function.at(x / self.a)
        return f, f1 / self.a, f2 / (self.a * self.a)

    def affine(self) -> tuple[float, float] | None:
        inner = self.function.affine()
        return None if inner is None else (inner[0] / self.a, inner[1])

    def describe(self) -> str:
        return self.function.describe()


def _cubic_piece(t, x0, x1, y0, y1, m0, m1):
    """``(f, f′, f″)`` on [x0, x1] of the cubic with values y and second derivatives m at
    its ends: with h = x1 − x0, A = (x1 − t)/h, B = (t − x0)/h,
    f = A y0 + B y1 + ((A³ − A) m0 + (B³ − B) m1) h²/6, f′ = (y1 − y0)/h +
    ((1 − 3A²) m0 + (3B² − 1) m1) h/6, f″ = A m0 + B m1; floats or arrays, by products
    only, so both give the same bits."""
    h = x1 - x0
    a = (x1 - t) / h
    b = (t - x0) / h
    f = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * (h * h) / 6
    f1 = (y1 - y0) / h + ((1.0 - 3.0 * a * a) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6
    return f, f1, a * m0 + b * m1


@dataclass(frozen=True)
class Knotted(Function):
    """Interpolation through knots ``(x, y)``: a cubic spline or piecewise linear.

    Attributes:
        x: Knot abscissae, strictly increasing, shape ``(n,)``.
        y: Knot values, shape ``(n,)``.
        kind: ``"simm"`` (FMM end conditions), ``"natural"`` or ``"linear"``.
        m: Second derivative at each knot, shape ``(n,)`` (zeros for ``"linear"``).
    """

    x: tuple[float, ...]
    y: tuple[float, ...]
    kind: str
    m: tuple[float, ...]

    @classmethod
    def through(cls, x: ArrayLike, y: ArrayLike, kind: str) -> Knotted:
        """The ``kind`` interpolant through knots ``x`` (strictly increasing) and ``y``."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        m = np.zeros(x.size) if kind == "linear" else spline_second_derivatives(x, y, kind)
        return cls(tuple(x.tolist()), tuple(y.tolist()), kind, tuple(m.tolist()))

    def derivatives(self, x: ArrayLike) -> Derivatives:
        xs, ys, ms = self._arrays
        t = np.asarray(x, dtype=np.float64)
        if xs.size == 1:
            return np.full(t.shape, ys[0]), np.zeros(t.shape), np.zeros(t.shape)
        i = np.clip(np.searchsorted(xs, t, side="right") - 1, 0, xs.size - 2)
        f, f1, f2 = _cubic_piece(t, xs[i], xs[i + 1], ys[i], ys[i + 1], ms[i], ms[i + 1])
        slope0, slope1 = self._end_slopes
        below, above = t < xs[0], t > xs[-1]
        f = np.where(below, ys[0] + slope0 * (t - xs[0]),
                     np.where(above, ys[-1] + slope1 * (t - xs[-1]), f))
        f1 = np.where(below, slope0, np.where(above, slope1, f1))
        return f, f1, np.where(below | above, 0.0, f2)

    def at(self, x: float) -> tuple[float, float, float]:
        xs, ys, ms = self.x, self.y, self.m
        n = len(xs)
        if n == 1:
            return ys[0], 0.0, 0.0
        if x < xs[0]:
            return ys[0] + self._end_slopes[0] * (x - xs[0]), self._end_slopes[0], 0.0
        if x > xs[-1]:
            return ys[-1] + self._end_slopes[1] * (x - xs[-1]), self._end_slopes[1], 0.0
        i = min(max(bisect_right(xs, x) - 1, 0), n - 2)
        return _cubic_piece(x, xs[i], xs[i + 1], ys[i], ys[i + 1], ms[i], ms[i + 1])

    def describe(self) -> str:
        return {"simm": "SimmSpline", "natural": "NaturalCubicSpline"}.get(
            self.kind, "PiecewiseLinearFunction"
        )

    @functools.cached_property
    def _arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(x, y, m)`` as arrays, made once for the vectorised evaluations."""
        return np.asarray(self.x), np.asarray(self.y), np.asarray(self.m)

    @functools.cached_property
    def _end_slopes(self) -> tuple[float, float]:
        xs, ys, ms = self.x, self.y, self.m
        h0, h1 = xs[1] - xs[0], xs[-1] - xs[-2]
        slope0 = (ys[1] - ys[0]) / h0 - h0 * (2 * ms[0] + ms[1]) / 6
        slope1 = (ys[-1] - ys[-2]) / h1 + h1 * (ms[-2] + 2 * ms[-1]) / 6
        return float(slope0), float(slope1)

    def affine(self) -> tuple[float, float] | None:
        xs, ys = np.asarray(self.x), np.asarray(self.y)
        if xs.size == 1:
            return 0.0, float(ys[0])
        slope = (ys[-1] - ys[0]) / (xs[-1] - xs[0])
        intercept = ys[0] - slope * xs[0]
        scale = max(float(np.max(np.abs(ys))), 1e-300)
        if np.max(np.abs(slope * xs + intercept - ys)) > _AFFINE_RTOL * scale:
            return None
        return float(slope), float(intercept)


def spline_second_derivatives(x: NDArray[np.float64], y: NDArray[np.float64], kind: str):
    """Second derivatives at the knots of an interpolating cubic spline.

    Interior rows are the usual continuity conditions
    ``h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] = 6 (s[i] - s[i-1])`` with
    ``s`` the secant slopes. End rows: ``"natural"``: ``M = 0``; ``"simm"`` (FMM): the
    spline's third derivative on the end interval, ``(M[1] - M[0]) / h[0]``, equals six
    times the third divided difference of the four end knots (natural with three knots).

    Args:
        x: Knots, shape ``(n,)``, strictly increasing.
        y: Values, shape ``(n,)``.
        kind: ``"simm"`` or ``"natural"``.

    Returns:
        ``M``, shape ``(n,)``.
    """
    n = x.size
    if n < 3:
        return np.zeros(n)
    h = np.diff(x)
    s = np.diff(y) / h
    a = np.zeros((n, n))
    rhs = np.zeros(n)
    for i in range(1, n - 1):
        a[i, i - 1 : i + 2] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6 * (s[i] - s[i - 1])
    if kind == "simm":

        def third_divided_difference(k: int) -> float:
            if n == 3:  # no cubic through four knots: a parabola (zero third derivative)
                return 0.0
            d1 = np.diff(y[k : k + 4]) / np.diff(x[k : k + 4])
            d2 = np.diff(d1) / (x[k + 2 : k + 4] - x[k : k + 2])
            return float((d2[1] - d2[0]) / (x[k + 3] - x[k]))

        a[0, :2] = -1.0 / h[0], 1.0 / h[0]
        rhs[0] = 6 * third_divided_difference(0)
        a[-1, -2:] = -1.0 / h[-1], 1.0 / h[-1]
        rhs[-1] = 6 * third_divided_difference(max(n - 4, 0))
    else:
        a[0, 0] = a[-1, -1] = 1.0
    return np.linalg.solve(a, rhs)


_KNOT_KINDS = {3: "simm", 4: "natural", 5: "linear"}


def function_record(function: Function) -> tuple[float, ...]:
    """The record of ``function`` (module docstring), a flat tuple of floats."""
    if isinstance(function, Constant):
        return 0.0, float(function.value)
    if isinstance(function, Linear):
        return 1.0, float(function.slope), float(function.intercept)
    if isinstance(function, Polynomial):
        return 2.0, *map(float, function.coefficients)
    if isinstance(function, Knotted):
        code = {kind: code for code, kind in _KNOT_KINDS.items()}[function.kind]
        return float(code), *map(float, function.x), *map(float, function.y)
    if isinstance(function, Multiplier):
        return 6.0, float(function.scale), *function_record(function.function)
    if isinstance(function, Rescaled):
        return 7.0, float(function.a), *function_record(function.function)
    raise TypeError(f"no record for {type(function).__name__}")


def function_from_record(data: Sequence[float] | NDArray[np.float64], *,
                         where: str) -> Function:
    """The function of a record (module docstring).

    Args:
        data: The record's numbers.
        where: What holds the record, for the error message (e.g. the custom numeric).

    Raises:
        InputError: An unknown type code, a wrong number of parameters, a parameter that
            is not finite, knots that do not increase strictly or a zero scale ``a``.
    """
    values = np.asarray(data, dtype=np.float64)
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise InputError(f"{where}: a function record needs finite numbers, got {values}")
    code, rest = values[0], values[1:]
    if code in (6.0, 7.0):
        if rest.size < 2:
            raise InputError(f"{where}: record code {code:g} needs a factor and a function")
        inner = function_from_record(rest[1:], where=where)
        if code == 6.0:
            return Multiplier(inner, float(rest[0]))
        if rest[0] == 0.0:
            raise InputError(f"{where}: the joint scale a of a Rescaled record is zero")
        return Rescaled(inner, float(rest[0]))
    if code == 0.0 and rest.size == 1:
        return Constant(float(rest[0]))
    if code == 1.0 and rest.size == 2:
        return Linear(float(rest[0]), float(rest[1]))
    if code == 2.0 and rest.size >= 1:
        return Polynomial(tuple(rest.tolist()))
    if code in _KNOT_KINDS and rest.size >= 2 and rest.size % 2 == 0:
        x, y = rest[: rest.size // 2], rest[rest.size // 2 :]
        if np.any(np.diff(x) <= 0.0):
            raise InputError(f"{where}: knots must increase strictly, got {x}")
        return Knotted.through(x, y, _KNOT_KINDS[int(code)])
    raise InputError(
        f"{where}: record code {code:g} with {rest.size} parameters is not a function; "
        "valid: 0 Constant (1), 1 Linear (2), 2 Polynomial (≥ 1), 3 SimmSpline, "
        "4 NaturalCubicSpline, 5 PiecewiseLinearFunction (2n), 6 Multiplier, 7 Rescaled"
    )
