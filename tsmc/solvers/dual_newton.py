"""Weighted least-norm with equality rows and bounds, by Newton's method on the dual.

Solves the strictly convex quadratic programme

    minimise    Σᵢ wᵢ xᵢ²          (wᵢ > 0)
    subject to  A x = b             (r rows)
                l ≤ x ≤ u

which is the form of the muscle redundancy problem of Eq. (43) (x = activations and scaled
reserves, diagonal cost). Its Lagrange dual is unconstrained: for multipliers λ (r,) the
inner minimum over the box is separable,

    x(λ) = clip(Aᵀλ / (2w), l, u),
    d(λ) = λᵀb + Σᵢ (wᵢ xᵢ(λ)² − (Aᵀλ)ᵢ xᵢ(λ)),

d is concave and continuously differentiable with ∇d(λ) = b − A x(λ), and by strong duality
(the feasible set is a polytope) the maximiser λ* gives the primal optimum x(λ*), feasible
exactly when ∇d(λ*) = 0. ∇d is piecewise linear, so a generalized Newton step (semismooth
Newton) uses the Hessian −A_F diag(1/(2w_F)) A_Fᵀ over the free variables F (those not
clipped). The full step is taken when it raises d enough (Armijo); otherwise the step goes to
the exact maximiser of d along the Newton direction (:func:`exact_line_step`), which keeps the
ascent global. From the previous interval's λ the active set rarely changes and the method
ends in a few steps, each one (r × r) linear solve: much cheaper than an interior-point
solve, which cannot be warm-started. A problem whose equality rows cannot be met within the
bounds has an unbounded dual; the iteration then reports that it did not converge and the
caller falls back to an interior-point solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DualNewtonResult", "exact_line_step", "solve_dual_newton"]

_ARMIJO = 1e-4  # sufficient increase of the dual for a full step


@dataclass(frozen=True)
class DualNewtonResult:
    """Result of :func:`solve_dual_newton`.

    Attributes:
        x: ``(n,)`` primal solution x(λ), within the bounds.
        multipliers: ``(r,)`` equality multipliers λ (the ∂cost/∂b of the rows).
        converged: Whether max |A x − b| ≤ tolerance.
        iterations: Newton steps taken.
        residual: max |A x − b| at the returned x.
    """

    x: NDArray[np.float64]
    multipliers: NDArray[np.float64]
    converged: bool
    iterations: int
    residual: float


def exact_line_step(
    g: NDArray[np.float64],
    a: NDArray[np.float64],
    slope: float,
    half_inv_w: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> float:
    """The t > 0 that maximises φ(t) = d(λ + t Δ).

    With g = Aᵀλ / (2w) and a = AᵀΔ, variable i moves as xᵢ(t) = clip(gᵢ + t aᵢ/(2wᵢ)) and
    φ'(t) = φ'(0) − Σᵢ aᵢ (xᵢ(t) − xᵢ(0)) is piecewise linear and non-increasing: while
    variable i is free it lowers the slope of φ' by aᵢ²/(2wᵢ). Sweeping the times at which
    variables enter and leave their free interval gives the root of φ' exactly.

    Args:
        g: ``(n,)`` unclipped x at λ.
        a: ``(n,)`` AᵀΔ.
        slope: φ'(0) = Δᵀ∇d(λ) > 0.
        half_inv_w, lower, upper: As in :func:`solve_dual_newton`.

    Returns:
        The step; ``inf`` when φ' stays positive (the dual is unbounded along Δ).
    """
    h = a * half_inv_w
    moving = h != 0.0
    g, h, lower, upper = g[moving], h[moving], lower[moving], upper[moving]
    t_a, t_b = (lower - g) / h, (upper - g) / h
    enter = np.maximum(np.minimum(t_a, t_b), 0.0)
    leave = np.maximum(t_a, t_b)
    free = leave > enter
    rate = (a[moving] * h)[free]  # aᵢ²/(2wᵢ) ≥ 0
    times = np.concatenate([enter[free], leave[free]])
    deltas = np.concatenate([-rate, rate])
    order = np.argsort(times, kind="stable")
    times, deltas = times[order], deltas[order]
    rates = np.cumsum(deltas)  # slope of φ' after each event
    values = slope + np.concatenate([[0.0], np.cumsum(rates[:-1] * np.diff(times))])
    # φ' is constant (= slope) before the first event, then linear between events.
    crossing = np.flatnonzero(values <= 0.0)
    if crossing.size == 0 or crossing[0] == 0:  # every variable clipped beyond: unbounded
        return np.inf
    j = crossing[0]
    return float(times[j - 1] - values[j - 1] / rates[j - 1])


def solve_dual_newton(
    A: NDArray[np.float64],  # noqa: N803 - matrix symbol
    b: NDArray[np.float64],
    w: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    *,
    multipliers: NDArray[np.float64] | None = None,
    tolerance: float = 1e-10,
    max_iter: int = 50,
) -> DualNewtonResult:
    """Minimise Σ wᵢ xᵢ² subject to A x = b, l ≤ x ≤ u (method: :mod:`tsmc.solvers.dual_newton`).

    Args:
        A: ``(r, n)`` equality rows, best scaled to O(1) coefficients.
        b: ``(r,)`` right-hand side.
        w: ``(n,)`` cost weights > 0.
        lower: ``(n,)`` lower bounds.
        upper: ``(n,)`` upper bounds ≥ lower.
        multipliers: ``(r,)`` starting λ (e.g. the previous solve's); default zero.
        tolerance: Convergence threshold on max |A x − b| (in the units of b).
        max_iter: Newton step limit.

    Returns:
        The :class:`DualNewtonResult`; ``converged`` is False when the step limit is hit or
        the line search stalls (e.g. the rows cannot be met within the bounds).
    """
    half_inv_w = 0.5 / w
    lam = np.zeros(b.shape) if multipliers is None else np.array(multipliers, dtype=float)
    g = A.T @ lam * half_inv_w
    x = np.clip(g, lower, upper)
    value = _dual_value(lam, b, w, g, x)
    gradient = b - A @ x
    residual = float(np.abs(gradient).max(initial=0.0))
    diagonal = np.diag_indices(b.size)
    regularization = 1e-12 * max(1.0, float(np.abs(A).max(initial=0.0)) ** 2)
    steps = 0
    while residual > tolerance:
        if steps == max_iter:
            return DualNewtonResult(x, lam, False, steps, residual)
        free = (g > lower) & (g < upper)
        A_free = A[:, free]  # noqa: N806
        H = (A_free * half_inv_w[free]) @ A_free.T  # noqa: N806
        H[diagonal] += regularization
        try:
            step = np.linalg.solve(H, gradient)
        except np.linalg.LinAlgError:
            return DualNewtonResult(x, lam, False, steps, residual)
        a_step = A.T @ step
        h = a_step * half_inv_w  # dg/dt along the step
        slope = float(gradient @ step)
        # The full Newton step when it raises the dual enough, else the exact maximiser.
        t = 1.0
        if _dual_value(lam + step, b, w, g + h, np.clip(g + h, lower, upper)) <= (
                value + _ARMIJO * slope):
            t = exact_line_step(g, a_step, slope, half_inv_w, lower, upper)
            if not 0.0 < t < np.inf:
                return DualNewtonResult(x, lam, False, steps, residual)
        lam, g = lam + t * step, g + t * h
        x = np.clip(g, lower, upper)
        value = _dual_value(lam, b, w, g, x)
        gradient = b - A @ x
        residual = float(np.abs(gradient).max(initial=0.0))
        steps += 1
    return DualNewtonResult(x, lam, True, steps, residual)


def _dual_value(lam, b, w, g, x) -> float:
    """d(λ) = λᵀb + Σᵢ wᵢ xᵢ (xᵢ − 2 gᵢ), with g = Aᵀλ / (2w) and x = clip(g)."""
    return float(lam @ b + x @ (w * (x - 2.0 * g)))
