"""Not-a-knot cubic interpolating spline of samples, with its first and second derivatives.

On knots t₀ < … < t_{n−1} with samples y_i, the spline is a cubic on each interval
[t_i, t_{i+1}] (h_i = t_{i+1} − t_i, slope m_i = (y_{i+1} − y_i) / h_i) fixed by its
derivatives s_i at the knots:

    y(t) = y_i + s_i τ + c_i τ² + d_i τ³,  τ = t − t_i,
    c_i = (3 m_i − 2 s_i − s_{i+1}) / h_i,  d_i = (s_i + s_{i+1} − 2 m_i) / h_i².

C² continuity at the interior knots gives, for i = 1 … n−2,

    h_i s_{i−1} + 2 (h_{i−1} + h_i) s_i + h_{i−1} s_{i+1} = 3 (h_i m_{i−1} + h_{i−1} m_i),

and *not-a-knot* ends (the third derivative continuous at t₁ and at t_{n−2}, so the first
two and the last two intervals are one cubic each) close the tridiagonal system:

    h₁ s₀ + (h₀ + h₁) s₁ = ((h₀ + 2 (h₀ + h₁)) h₁ m₀ + h₀² m₁) / (h₀ + h₁),

and its mirror image at the right end. Two samples give the line through them and three
the parabola. This is the interpolant of ``scipy.interpolate.CubicSpline(…,
bc_type="not-a-knot")`` (tested against it); it is written here so that marker and goal
splines need only ``scipy.linalg``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_banded

__all__ = ["NotAKnotSpline"]


class NotAKnotSpline:
    """Not-a-knot cubic spline through ``(t, y)``, evaluated with :meth:`__call__`.

    Args:
        t: ``(n,)`` strictly increasing knots (n ≥ 2), e.g. times [s].
        y: ``(n,)`` or ``(n, d)`` finite samples at the knots.

    The caller validates the knots (``tsmc.geometry.splines`` does).
    """

    def __init__(self, t: ArrayLike, y: ArrayLike) -> None:
        t = np.asarray(t, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        self._shape = y.shape[1:]
        y = y.reshape(t.size, -1)
        h = np.diff(t)
        m = np.diff(y, axis=0) / h[:, None]
        n = t.size
        if n == 2:
            s = np.vstack([m[0], m[0]])
        elif n == 3:  # the parabola through the three samples
            second = (m[1] - m[0]) / (h[0] + h[1])  # half its second derivative
            s = np.vstack([m[0] - second * h[0], m[0] + second * h[0], m[1] + second * h[1]])
        else:
            s = self._derivatives(h, m)
        self.t = t
        self._y = y
        self._s = s
        self._c = (3.0 * m - 2.0 * s[:-1] - s[1:]) / h[:, None]
        self._d = (s[:-1] + s[1:] - 2.0 * m) / (h[:, None] ** 2)

    @staticmethod
    def _derivatives(h: NDArray[np.float64], m: NDArray[np.float64]) -> NDArray[np.float64]:
        """The knot derivatives s (n, d) of the not-a-knot system (the module docstring)."""
        n = h.size + 1
        bands = np.zeros((3, n))  # solve_banded's (upper, diagonal, lower) rows
        rhs = np.empty((n, m.shape[1]))
        bands[1, 1:-1] = 2.0 * (h[:-1] + h[1:])
        bands[0, 2:] = h[:-1]  # coefficient of s_{i+1} in row i
        bands[2, :-2] = h[1:]  # coefficient of s_{i-1} in row i
        rhs[1:-1] = 3.0 * (h[1:, None] * m[:-1] + h[:-1, None] * m[1:])
        first, second = h[0], h[1]
        bands[1, 0] = second
        bands[0, 1] = first + second
        rhs[0] = ((first + 2.0 * (first + second)) * second * m[0] + first**2 * m[1]) / (
            first + second)
        last, before = h[-1], h[-2]
        bands[1, -1] = before
        bands[2, -2] = last + before
        rhs[-1] = (last**2 * m[-2] + (2.0 * (before + last) + last) * before * m[-1]) / (
            before + last)
        return solve_banded((1, 1), bands, rhs)

    def __call__(self, time: ArrayLike, nu: int = 0) -> NDArray[np.float64]:
        """The spline (``nu`` = 0) or its ``nu``-th derivative (1, 2) at ``time``.

        Args:
            time: ``()`` or ``(k,)`` evaluation points; outside [t₀, t_{n−1}] the end
                cubics are continued.
            nu: Order of the derivative, 0, 1 or 2.

        Returns:
            ``time.shape + y.shape[1:]``.
        """
        time = np.asarray(time, dtype=np.float64)
        flat = time.reshape(-1)
        i = np.clip(np.searchsorted(self.t, flat, side="right") - 1, 0, self.t.size - 2)
        tau = (flat - self.t[i])[:, None]
        s, c, d = self._s[i], self._c[i], self._d[i]
        if nu == 0:
            out = self._y[i] + tau * (s + tau * (c + tau * d))
        elif nu == 1:
            out = s + tau * (2.0 * c + tau * (3.0 * d))
        elif nu == 2:
            out = 2.0 * c + tau * (6.0 * d)
        else:
            raise ValueError(f"derivative order {nu} is not 0, 1 or 2")
        return out.reshape(time.shape + self._shape)
