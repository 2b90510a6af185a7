"""Not-a-knot cubic interpolating spline of samples, with its first and second derivatives.

On knots t₀ < … < t_{n−1} with samples y_i, the spline is a cubic on each interval
[t_i, t_{i+1}] (h_i = t_{i+1} − t_i, slope m_i = (y_{i+1} − y_i) / h_i) fixed by its
derivatives s_i at the knots:

    y(t) = y_i + s_i τ + c_i τ² + d_i τ³,  τ = t − t_i,
    w_i = (s_i + s_{i+1} − 2 m_i) / h_i,  d_i = w_i / h_i,  c_i = (m_i − s_i) / h_i − w_i.

C² continuity at the interior knots gives, for i = 1 … n−2,

    h_i s_{i−1} + 2 (h_{i−1} + h_i) s_i + h_{i−1} s_{i+1} = 3 (h_i m_{i−1} + h_{i−1} m_i),

and *not-a-knot* ends (the third derivative continuous at t₁ and at t_{n−2}, so the first
two and the last two intervals are one cubic each) close the tridiagonal system:

    h₁ s₀ + (t₂ − t₀) s₁ = ((h₀ + 2 (t₂ − t₀)) h₁ m₀ + h₀² m₁) / (t₂ − t₀),

and its mirror image at the right end. Two samples give the line through them and three
the parabola (a 3 × 3 system). This is the interpolant of
``scipy.interpolate.CubicSpline(…, bc_type="not-a-knot")`` evaluated as its piecewise
polynomial is, operation for operation (so the two agree to the last bit; tested), written
here so that marker and goal splines need only ``scipy.linalg``. The value at τ is
summed from the lowest power up, y_i + s_i τ + c_i τ² + d_i τ³ with the powers τ², τ³ built
by repeated products, and the derivatives as s_i + 2 c_i τ + 3 d_i τ² and 2 c_i + 6 d_i τ.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve, solve_banded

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
        h = np.diff(t)[:, None]
        m = np.diff(y, axis=0) / h
        s = self._derivatives(t, h, m)
        w = (s[:-1] + s[1:] - 2.0 * m) / h
        self.t = t
        self._y = y[:-1]
        self._s = s[:-1]
        self._c = (m - s[:-1]) / h - w
        self._d = w / h

    @staticmethod
    def _derivatives(t: NDArray[np.float64], h: NDArray[np.float64],
                     m: NDArray[np.float64]) -> NDArray[np.float64]:
        """The knot derivatives s (n, d) of the not-a-knot system (the module docstring)."""
        n = t.size
        if n == 2:
            return np.vstack([m[0], m[0]])
        if n == 3:  # the parabola through the three samples
            a = np.array([[1.0, 1.0, 0.0], [h[1, 0], 2.0 * (h[0, 0] + h[1, 0]), h[0, 0]],
                          [0.0, 1.0, 1.0]])
            rhs = np.stack([2.0 * m[0], 3.0 * (h[0] * m[1] + h[1] * m[0]), 2.0 * m[1]])
            return solve(a, rhs, overwrite_a=True, overwrite_b=True, check_finite=False)
        bands = np.zeros((3, n))  # solve_banded's (upper, diagonal, lower) rows
        rhs = np.empty((n, m.shape[1]))
        hh = h[:, 0]
        bands[1, 1:-1] = 2.0 * (hh[:-1] + hh[1:])
        bands[0, 2:] = hh[:-1]  # coefficient of s_{i+1} in row i
        bands[2, :-2] = hh[1:]  # coefficient of s_{i-1} in row i
        rhs[1:-1] = 3.0 * (h[1:] * m[:-1] + h[:-1] * m[1:])
        span = t[2] - t[0]
        bands[1, 0] = hh[1]
        bands[0, 1] = span
        rhs[0] = ((h[0] + 2.0 * span) * h[1] * m[0] + h[0] ** 2 * m[1]) / span
        span = t[-1] - t[-3]
        bands[1, -1] = hh[-2]
        bands[2, -2] = span
        rhs[-1] = (h[-1] ** 2 * m[-2] + (2.0 * span + h[-1]) * h[-2] * m[-1]) / span
        return solve_banded((1, 1), bands, rhs, overwrite_ab=True, overwrite_b=True,
                            check_finite=False)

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
            tau2 = tau * tau
            out = ((self._y[i] + s * tau) + c * tau2) + d * (tau2 * tau)
        elif nu == 1:
            out = (s + (c * tau) * 2.0) + (d * (tau * tau)) * 3.0
        elif nu == 2:
            out = c * 2.0 + (d * tau) * 6.0
        else:
            raise ValueError(f"derivative order {nu} is not 0, 1 or 2")
        return out.reshape(time.shape + self._shape)
