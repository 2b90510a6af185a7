"""The solution of the muscle redundancy problem, Eq. (43), at one state."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["MuscleSolution"]


@dataclass(frozen=True)
class MuscleSolution:
    """Solution of Eq. (43) at one state.

    Attributes:
        activations: ``(m,)`` muscle activations a in [a_min, 1].
        muscle_forces: ``(m,)`` tensions f = gain ∘ a + bias [N].
        reserves: ``(k,)`` reserve/residual generalized forces β [N m or N].
        residual: ‖τ − R_m f − S β‖₂ [N m or N], the equilibrium residual.
        status: Status of the accepted solve: ``"solved"`` or ``"almost_solved"``
            (Clarabel's reduced-accuracy success).
        solve_time_s: Wall time of the whole call, all attempts included [s].
        iterations: Iterations of the accepted solve (interior-point or Newton steps).
        solver: Which solver produced it: ``"newton"`` or ``"clarabel"``.
        widenings: Fallback re-solves needed (0: the first solve succeeded).
        beta_max: ``(k,)`` reserve bounds of the accepted solve [N m or N]
            (βᵐᵃˣ · widen_factor ** widenings).
        cost: Value of the cost of Eq. (43) at the solution.
    """

    activations: NDArray[np.float64]
    muscle_forces: NDArray[np.float64]
    reserves: NDArray[np.float64]
    residual: float
    status: str
    solve_time_s: float
    iterations: int
    solver: str = "clarabel"
    widenings: int = 0
    beta_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    cost: float = float("nan")
