"""Many small independent bounded least-squares problems, solved side by side.

Minimises, for each problem i = 1…m separately, ``cᵢ(xᵢ) = ‖rᵢ(xᵢ)‖²`` over the box
``lᵢ ≤ xᵢ ≤ uᵢ`` (xᵢ of n unknowns, rᵢ of S residuals) by projected Levenberg–Marquardt:
the step solves ``(Aᵢ + λᵢ diag(Aᵢ) + ε I) δᵢ = −Jᵢᵀ rᵢ`` with ``Aᵢ = JᵢᵀJᵢ`` over the
unknowns not held at a bound (those at a bound whose descent direction −Jᵢᵀrᵢ points
out of the box keep their value), the trial
point ``clip(xᵢ + δᵢ, lᵢ, uᵢ)`` is kept when it lowers cᵢ (λᵢ divided by 3) and refused
otherwise (λᵢ times 4). Each problem has its own λ, so an easy problem is not held back
by a hard one, and every evaluation serves all problems at once (the residuals of all
problems as one ``(m, S)`` array). The cost never rises from the start point. A problem
stops once its relative cost decrease falls below ``rtol`` on an accepted step or its λ
exceeds 1e10.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["BatchedResult", "solve_batched"]

Residuals = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""``x (m, n) → r (m, S)``."""
Jacobian = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]
"""``x (m, n) → (r (m, S), ∂r/∂x (m, S, n))``."""


@dataclass(frozen=True)
class BatchedResult:
    """Solutions of the problems.

    Attributes:
        x: ``(m, n)`` the minimisers found.
        cost: ``(m,)`` ``‖rᵢ‖²`` there.
        iterations: Iterations run.
        converged: ``(m,)`` whether each stopped by its tolerance (else by the iteration
            limit).
    """

    x: NDArray[np.float64]
    cost: NDArray[np.float64]
    iterations: int
    converged: NDArray[np.bool_]


def solve_batched(
    residuals: Residuals,
    jacobian: Jacobian,
    x0: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    *,
    max_iterations: int = 60,
    rtol: float = 1e-6,
) -> BatchedResult:
    """Minimise every ``‖rᵢ(xᵢ)‖²`` over its box (module docstring).

    Args:
        residuals: All residuals at once.
        jacobian: All residuals and their Jacobians at once.
        x0: ``(m, n)`` start points, inside the bounds.
        lower: ``(m, n)`` lower bounds.
        upper: ``(m, n)`` upper bounds.
        max_iterations: Iteration limit.
        rtol: Relative cost decrease that ends a problem.
    """
    x = np.clip(np.array(x0, dtype=np.float64), lower, upper)
    r, J = jacobian(x)
    cost = np.einsum("ms,ms->m", r, r)
    lam = np.full(x.shape[0], 1e-3)
    active = np.ones(x.shape[0], dtype=bool)
    eye = np.eye(x.shape[1])
    iterations = 0
    while iterations < max_iterations and active.any():
        iterations += 1
        A = np.einsum("msi,msj->mij", J, J)
        g = np.einsum("msi,ms->mi", J, r)
        held = ((x <= lower) & (g > 0.0)) | ((x >= upper) & (g < 0.0))
        free = (~held).astype(np.float64)
        A = A * free[:, :, None] * free[:, None, :] + (1.0 - free)[:, :, None] * eye
        g = g * free
        diagonal = np.einsum("mii->mi", A)
        damped = A + (lam[:, None] * diagonal)[:, :, None] * eye + 1e-12 * eye
        step = np.linalg.solve(damped, -g[:, :, None])[:, :, 0]
        trial = np.where(active[:, None], np.clip(x + step, lower, upper), x)
        r_trial = residuals(trial)
        cost_trial = np.einsum("ms,ms->m", r_trial, r_trial)
        better = active & (cost_trial < cost)
        small = better & (cost - cost_trial <= rtol * cost)
        lam = np.where(better, lam / 3.0, np.where(active, lam * 4.0, lam))
        x = np.where(better[:, None], trial, x)
        cost = np.where(better, cost_trial, cost)
        active &= ~small & (lam <= 1e10)
        if better.any():
            r, J = jacobian(x)
    converged = ~active
    return BatchedResult(x, cost, iterations, converged)
