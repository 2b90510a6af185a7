"""RRA's optimisation target of one control interval (OpenSim's ``ActuatorForceTarget``).

With the tracked accelerations q̈_T = A_T f + a₀,T (rows of
:class:`~tsmc.pipelines.rra.dynamics.AffineDynamics`), their desired values q̈*_T, the
task weights w and the actuators' optimal forces F_opt, the actuator forces minimise

    J(f) = Σ_i (f_i / F_opt,i)² + Σ_j w_j (q̈_j − q̈*_j)²,    f_lo ≤ f ≤ f_hi,

the squared stresses plus the weighted squared acceleration errors. Unconstrained, the
minimiser solves the normal equations (A_Tᵀ W A_T + D²) f = A_Tᵀ W (q̈*_T − a₀,T) with
D = diag(1 / F_opt) (one solve of a k × k matrix); when it leaves the bounds, the
bounded linear least-squares problem of the stacked rows [√W A_T; D] is solved by
``scipy.optimize.lsq_linear`` (BVLS).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from tsmc.errors import SolverError

__all__ = ["ForceTarget", "TargetSolution", "solve_target"]


@dataclass(frozen=True)
class ForceTarget:
    """One interval's problem (module docstring).

    Attributes:
        A: ``(n, k)`` tracked accelerations per unit force.
        a0: ``(n,)`` tracked accelerations without actuator forces.
        desired: ``(n,)`` q̈* [m/s², rad/s²].
        weight: ``(n,)`` w_j [1].
        optimal_force: ``(k,)`` F_opt [N or N m].
        lower, upper: ``(k,)`` force bounds [N or N m] (may be infinite).
    """

    A: NDArray[np.float64]  # noqa: N815 - the map's symbol
    a0: NDArray[np.float64]
    desired: NDArray[np.float64]
    weight: NDArray[np.float64]
    optimal_force: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def cost(self, f: NDArray[np.float64]) -> float:
        """J(f) (module docstring)."""
        error = self.A @ f + self.a0 - self.desired
        return float(np.sum((f / self.optimal_force) ** 2) + np.sum(self.weight * error**2))


@dataclass(frozen=True)
class TargetSolution:
    """The minimiser of a :class:`ForceTarget`.

    Attributes:
        force: ``(k,)`` f [N or N m].
        bounded: Whether a bound is active (solved by BVLS).
    """

    force: NDArray[np.float64]
    bounded: bool


def solve_target(target: ForceTarget) -> TargetSolution:
    """Minimise J(f) within the bounds (closed form when no bound is active)."""
    root_w = np.sqrt(target.weight)
    weighted = root_w[:, None] * target.A
    normal = weighted.T @ weighted
    normal.flat[:: normal.shape[0] + 1] += target.optimal_force**-2.0
    rhs = weighted.T @ (root_w * (target.desired - target.a0))
    _, force, info = lapack.dposv(normal, rhs)  # symmetric positive definite: D² > 0
    if info:
        raise SolverError(f"the target's normal matrix is not positive definite (dposv "
                          f"info {info})")
    if np.all(force >= target.lower) and np.all(force <= target.upper):
        return TargetSolution(force, False)
    from scipy import optimize  # only for an active bound: its import takes ~0.5 s

    rows = np.vstack([weighted, np.diag(1.0 / target.optimal_force)])
    values = np.concatenate([root_w * (target.desired - target.a0),
                             np.zeros(target.optimal_force.size)])
    solution = optimize.lsq_linear(rows, values, bounds=(target.lower, target.upper),
                                   method="bvls")
    return TargetSolution(np.clip(solution.x, target.lower, target.upper), True)
