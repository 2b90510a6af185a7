"""OpenSim's ``SimmSpline``: SIMM's cubic spline through knots, evaluated as OpenSim does.

Knots x_0 < … < x_{n−1} with values y_i get per-interval cubics
y_k + b_k t + c_k t² + d_k t³ (t = x − x_k) whose end conditions match the third
derivatives of the cubics through the first and the last four knots (divided
differences), from one tridiagonal solve. Outside [x_0, x_{n−1}] the spline continues on
the tangent line at the end knot; within 2e-13 of an end knot it returns that knot's
value; inside, the interval comes from SIMM's binary search. Two knots give the line
through them. Spacings below 1e-7 count as 1e-7.

:class:`SimmSplines` holds one spline per muscle (knot counts may differ) and evaluates
``(samples, muscles)`` arrays column by column.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SimmSplines", "spline_coefficients"]

_TINY = 1e-7
_ROUNDOFF = 2e-13


def spline_coefficients(x: ArrayLike, y: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """(b, c, d) (n,) of the spline through n ≥ 2 knots (x, y)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n = x.size
    b, c, d = np.zeros(n), np.zeros(n), np.zeros(n)
    if n == 2:
        b[:] = (y[1] - y[0]) / max(_TINY, x[1] - x[0])
        return b, c, d
    last = n - 1
    d[0] = max(_TINY, x[1] - x[0])
    c[1] = (y[1] - y[0]) / d[0]
    for i in range(1, last):
        d[i] = max(_TINY, x[i + 1] - x[i])
        b[i] = 2.0 * (d[i - 1] + d[i])
        c[i + 1] = (y[i + 1] - y[i]) / d[i]
        c[i] = c[i + 1] - c[i]
    b[0], b[last] = -d[0], -d[last - 1]
    c[0] = c[last] = 0.0
    if n > 3:
        d31, d20 = max(_TINY, x[3] - x[1]), max(_TINY, x[2] - x[0])
        d1, d2 = max(_TINY, x[last] - x[n - 3]), max(_TINY, x[last - 1] - x[n - 4])
        d30, d3 = max(_TINY, x[3] - x[0]), max(_TINY, x[last] - x[n - 4])
        c[0] = (c[2] / d31 - c[1] / d20) * d[0] * d[0] / d30
        c[last] = -(c[last - 1] / d1 - c[n - 3] / d2) * d[last - 1] * d[last - 1] / d3
    for i in range(1, n):
        t = d[i - 1] / b[i - 1]
        b[i] -= t * d[i - 1]
        c[i] -= t * c[i - 1]
    c[last] /= b[last]
    for i in range(last - 1, -1, -1):
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
    b[last] = (y[last] - y[last - 1]) / d[last - 1] + d[last - 1] * (c[last - 1] + 2.0 * c[last])
    for i in range(last):
        b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i])
        d[i] = (c[i + 1] - c[i]) / d[i]
        c[i] *= 3.0
    c[last] *= 3.0
    d[last] = d[last - 1]
    return b, c, d


@dataclass(frozen=True)
class SimmSplines:
    """One SimmSpline per muscle, knots padded with NaN to a common width.

    Attributes:
        x, y, b, c, d: (muscles, width) knots and coefficients.
        count: (muscles,) number of knots of each spline.
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    count: NDArray[np.int64]

    @classmethod
    def from_knots(cls, knots: Sequence[tuple[ArrayLike, ArrayLike]]) -> SimmSplines:
        """Splines through ``[(x, y), ...]``, one per muscle, each with ≥ 2 knots."""
        width = max((len(x) for x, _ in knots), default=2)
        arrays = {name: np.full((len(knots), width), np.nan) for name in "xybcd"}
        count = np.zeros(len(knots), dtype=np.int64)
        for m, (x, y) in enumerate(knots):
            n = len(x)
            count[m] = n
            arrays["x"][m, :n], arrays["y"][m, :n] = x, y
            arrays["b"][m, :n], arrays["c"][m, :n], arrays["d"][m, :n] = spline_coefficients(x, y)
        return cls(count=count, **arrays)

    def _locate(self, value: NDArray, column: NDArray) -> NDArray:
        """SIMM's binary search: k with x_k ≤ value ≤ x_{k+1} (value inside the range)."""
        lo = np.zeros(value.shape, dtype=np.int64)
        hi = self.count[column].copy()
        k = (lo + hi) // 2
        searching = hi > 2
        k = np.where(searching, k, 0)
        while searching.any():
            k = np.where(searching, (lo + hi) // 2, k)
            left = self.x[column, k]
            right = self.x[column, np.minimum(k + 1, self.count[column] - 1)]
            below, above = searching & (value < left), searching & ~(value < left) & (value > right)
            hi = np.where(below, k, hi)
            lo = np.where(above, k, lo)
            searching = below | above
        return k

    def _evaluate(self, flat: NDArray, column: NDArray, order: int) -> NDArray[np.float64]:
        last = self.count[column] - 1
        x0, xn = self.x[column, 0], self.x[column, last]
        inside = np.isfinite(flat) & (flat >= x0) & (flat <= xn)
        k = np.where(inside, self._locate(np.where(inside, flat, x0), column), 0)
        t = flat - self.x[column, k]
        b, c, d = self.b[column, k], self.c[column, k], self.d[column, k]
        if order == 0:
            out = self.y[column, k] + t * (b + t * (c + t * d))
            out = np.where(np.abs(flat - xn) <= _ROUNDOFF, self.y[column, last], out)
            out = np.where(np.abs(flat - x0) <= _ROUNDOFF, self.y[column, 0], out)
            beyond = self.y[column, last] + (flat - xn) * self.b[column, last]
            out = np.where(flat > xn, beyond, out)
            out = np.where(flat < x0, self.y[column, 0] + (flat - x0) * self.b[column, 0], out)
        else:
            out = b + t * (2.0 * c + 3.0 * t * d)
            near_end = (np.abs(flat - xn) <= _ROUNDOFF) | (flat > xn)
            out = np.where(near_end, self.b[column, last], out)
            out = np.where((np.abs(flat - x0) <= _ROUNDOFF) | (flat < x0), self.b[column, 0], out)
        return out

    def _columns(self, x: ArrayLike) -> tuple[NDArray, NDArray, tuple[int, ...]]:
        x = np.asarray(x, dtype=np.float64)
        shape = np.broadcast_shapes(x.shape, (self.count.size,))
        column = np.broadcast_to(np.arange(self.count.size), shape).ravel()
        return np.broadcast_to(x, shape).ravel(), column, shape

    def value(self, x: ArrayLike) -> NDArray[np.float64]:
        """The splines at x (..., muscles), column m on spline m."""
        flat, column, shape = self._columns(x)
        return self._evaluate(flat, column, 0).reshape(shape)

    def slope(self, x: ArrayLike) -> NDArray[np.float64]:
        """First derivatives at x (..., muscles)."""
        flat, column, shape = self._columns(x)
        return self._evaluate(flat, column, 1).reshape(shape)

    def value_on(self, x: ArrayLike, column: ArrayLike) -> NDArray[np.float64]:
        """Spline ``column[i]`` at ``x[i]`` (flat arrays of one shape)."""
        x = np.asarray(x, dtype=np.float64)
        column = np.broadcast_to(np.asarray(column, dtype=np.int64), x.shape)
        return self._evaluate(x.ravel(), column.ravel(), 0).reshape(x.shape)
