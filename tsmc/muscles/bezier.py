"""Curves made of quintic Bézier segments with linear extensions, as OpenSim's
``SmoothSegmentedFunction`` defines them, for a stack of curves of one kind.

A segment is the pair of quintic Bézier polynomials

    x(u) = Σ_k C(5,k) u^k (1-u)^(5-k) X_k,    y(u) = Σ_k C(5,k) u^k (1-u)^(5-k) Y_k,

u ∈ [0, 1]. Segments join end to start, so that x runs monotonically over the curve's
domain [x0, x1]; outside it the curve continues as the lines y0 + y'0 (x - x0) and
y1 + y'1 (x - x1). A value at x is found by solving x(u) = x for u on the segment
holding x (safeguarded Newton, to the last bit) and evaluating y(u); the slope is
dy/dx = y'(u) / x'(u).

The corner segments come from :func:`corner_control_points`: two points with their
slopes and a curviness c ∈ [0, 1] give six control points that start along the first
tangent and end along the second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.muscles.simtk import SQRT_EPS

__all__ = ["BezierCurves", "corner_control_points", "scaled_curviness"]

_BINOMIAL = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0])
_MAX_ITERATIONS = 200


def scaled_curviness(curviness: ArrayLike) -> NDArray[np.float64]:
    """The curviness a user gives (0 straightest, 1 sharpest) as the fraction of the way
    to the tangents' intersection the inner control points sit: 0.1 + 0.8 c."""
    return 0.1 + 0.8 * np.asarray(curviness, dtype=float)


def corner_control_points(
    x0: ArrayLike, y0: ArrayLike, dydx0: ArrayLike,
    x1: ArrayLike, y1: ArrayLike, dydx1: ArrayLike,
    c: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Control points of one corner segment from (x0, y0) with slope y'0 to (x1, y1) with
    slope y'1 (any broadcastable shapes).

    The tangent lines meet at (x_c, y_c) (at the mid-abscissa when the slopes agree to
    √ε); the inner points are P0 + c (C - P0) (twice) and P1 + c (C - P1) (twice), so the
    segment leaves and enters along the tangents.

    Args:
        x0, y0, dydx0: Start point and slope.
        x1, y1, dydx1: End point and slope.
        c: Scaled curviness in [0, 1] (:func:`scaled_curviness`).

    Returns:
        ``(X, Y)``, each ``(..., 6)``.

    Raises:
        ValueError: When the tangents meet outside the corner (the segment would be
            S-shaped): the squared distance between the two points must exceed that from
            either point to the intersection.
    """
    x0, y0, dydx0, x1, y1, dydx1, c = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (x0, y0, dydx0, x1, y1, dydx1, c)))
    parallel = np.abs(dydx0 - dydx1) <= SQRT_EPS
    with np.errstate(divide="ignore", invalid="ignore"):
        x_c = np.where(parallel, 0.5 * (x0 + x1),
                       (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1))
    y_c = (x_c - x1) * dydx1 + y1
    to_start = (x_c - x0) ** 2 + (y_c - y0) ** 2
    to_end = (x_c - x1) ** 2 + (y_c - y1) ** 2
    chord = (x1 - x0) ** 2 + (y1 - y0) ** 2
    if not np.all((chord > to_start) & (chord > to_end)):
        raise ValueError("the tangents at the two points do not form a C-shaped corner")
    x0_mid, y0_mid = x0 + c * (x_c - x0), y0 + c * (y_c - y0)
    x1_mid, y1_mid = x1 + c * (x_c - x1), y1 + c * (y_c - y1)
    X = np.stack([x0, x0_mid, x0_mid, x1_mid, x1_mid, x1], axis=-1)
    Y = np.stack([y0, y0_mid, y0_mid, y1_mid, y1_mid, y1], axis=-1)
    return X, Y


def _bernstein(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quintic Bernstein basis ``(..., 6)`` at u."""
    k = np.arange(6)
    return _BINOMIAL * u[..., None] ** k * (1.0 - u[..., None]) ** (5 - k)


def _bernstein_slope(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """d/du of the quintic Bernstein basis, ``(..., 6)``."""
    quartic = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) * (
        u[..., None] ** np.arange(5) * (1.0 - u[..., None]) ** (4 - np.arange(5)))
    out = np.zeros((*u.shape, 6))
    out[..., :5] -= 5.0 * quartic
    out[..., 1:] += 5.0 * quartic
    return out


@dataclass(frozen=True)
class BezierCurves:
    """``m`` curves of one kind, each of ``s`` quintic Bézier segments, evaluated for
    arguments ``(..., m)`` (the last axis picks the curve).

    Attributes:
        x_points: X control points ``(m, s, 6)``, increasing over each curve.
        y_points: Y control points ``(m, s, 6)``.
        x0, x1: Domain ends ``(m,)``.
        y0, y1: Values at the domain ends ``(m,)``.
        dydx0, dydx1: Slopes of the linear extensions below x0 and above x1 ``(m,)``.
    """

    x_points: NDArray[np.float64]
    y_points: NDArray[np.float64]
    x0: NDArray[np.float64]
    x1: NDArray[np.float64]
    y0: NDArray[np.float64]
    y1: NDArray[np.float64]
    dydx0: NDArray[np.float64]
    dydx1: NDArray[np.float64]

    @classmethod
    def from_segments(cls, segments: list[tuple[NDArray, NDArray]], *, x0, x1, y0, y1,
                      dydx0, dydx1) -> BezierCurves:
        """Curves from their segments in order, each an ``(X, Y)`` pair of ``(m, 6)``
        (:func:`corner_control_points`), and their ends ``(m,)`` (or scalars)."""
        X = np.stack([np.atleast_2d(x) for x, _ in segments], axis=1)
        Y = np.stack([np.atleast_2d(y) for _, y in segments], axis=1)
        m = X.shape[0]
        ends = (np.broadcast_to(np.asarray(v, dtype=float), (m,)).copy()
                for v in (x0, x1, y0, y1, dydx0, dydx1))
        return cls(X, Y, *ends)

    @property
    def count(self) -> int:
        """Number of curves m."""
        return self.x_points.shape[0]

    def value(self, x: ArrayLike) -> NDArray[np.float64]:
        """y(x) for ``x`` of shape ``(..., m)``."""
        return self.value_and_slope(x)[0]

    def slope(self, x: ArrayLike) -> NDArray[np.float64]:
        """dy/dx at ``x`` of shape ``(..., m)``."""
        return self.value_and_slope(x)[1]

    def value_and_slope(self, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(y, dy/dx)`` at ``x`` of shape ``(..., m)``; the linear extensions outside
        [x0, x1]."""
        x = np.asarray(x, dtype=float)
        x, curve = np.broadcast_arrays(x, np.arange(self.count))
        y, dydx = self.evaluate(x.ravel(), curve.ravel())
        return y.reshape(x.shape), dydx.reshape(x.shape)

    def evaluate(self, x: ArrayLike, curve: ArrayLike) -> tuple[NDArray[np.float64],
                                                                  NDArray[np.float64]]:
        """``(y, dy/dx)`` of curve ``curve[i]`` at ``x[i]`` (1-D arrays of one length)."""
        x = np.asarray(x, dtype=float)
        curve = np.asarray(curve)
        inside = (x >= self.x0[curve]) & (x <= self.x1[curve])
        below = x < self.x0[curve]
        y = np.where(below, self.y0[curve] + self.dydx0[curve] * (x - self.x0[curve]),
                     self.y1[curve] + self.dydx1[curve] * (x - self.x1[curve]))
        dydx = np.where(below, self.dydx0[curve], self.dydx1[curve])
        if inside.any():
            xi, ci = x[inside], curve[inside]
            X, Y = self._segment_points(xi, ci)
            u = _solve_u(xi, X)
            y[inside] = np.sum(_bernstein(u) * Y, axis=-1)
            d = _bernstein_slope(u)
            dydx[inside] = np.sum(d * Y, axis=-1) / np.sum(d * X, axis=-1)
        return y, dydx

    @classmethod
    def concatenate(cls, parts: list[BezierCurves]) -> BezierCurves:
        """The curves of ``parts`` (same segment count) in order, as one stack."""
        return cls(*(np.concatenate([getattr(p, f) for p in parts])
                     for f in ("x_points", "y_points", "x0", "x1", "y0", "y1", "dydx0",
                               "dydx1")))

    def _segment_points(self, x: NDArray, curve: NDArray) -> tuple[NDArray, NDArray]:
        """Control points ``(n, 6)`` of the segment holding each x: the first whose
        [X_0, X_5) contains it, the last for x at the curve's end."""
        starts = self.x_points[curve, :, 0]
        segment = np.sum(x[:, None] >= starts, axis=1) - 1
        segment = np.clip(segment, 0, self.x_points.shape[1] - 1)
        return self.x_points[curve, segment], self.y_points[curve, segment]


def _solve_u(x: NDArray[np.float64], X: NDArray[np.float64]) -> NDArray[np.float64]:
    """u ∈ [0, 1] with x(u) = x on segments ``X`` ``(n, 6)``: Newton steps kept inside a
    shrinking bracket (bisection when a step leaves it), until x(u) = x to rounding or
    the bracket closes."""
    lo, hi = np.zeros_like(x), np.ones_like(x)
    span = X[:, 5] - X[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.clip(np.where(span > 0, (x - X[:, 0]) / span, 0.5), 0.0, 1.0)
    tol = 2.0 * np.finfo(float).eps * np.maximum(np.abs(X).max(axis=1), 1.0)
    active = np.ones(x.shape, dtype=bool)
    for _ in range(_MAX_ITERATIONS):
        ua, Xa = u[active], X[active]
        f = np.sum(_bernstein(ua) * Xa, axis=-1) - x[active]
        done = (np.abs(f) <= tol[active]) | (hi[active] - lo[active] <= 4 * np.finfo(float).eps)
        lo[active] = np.where(f < 0, ua, lo[active])
        hi[active] = np.where(f > 0, ua, hi[active])
        df = np.sum(_bernstein_slope(ua) * Xa, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = ua - f / df
        la, ha = lo[active], hi[active]
        bisect = ~np.isfinite(step) | (step <= la) | (step >= ha)
        u[active] = np.where(done, ua, np.where(bisect, 0.5 * (la + ha), step))
        active[active] = ~done
        if not active.any():
            break
    return u
