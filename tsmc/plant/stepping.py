"""Stepping a constrained plant with hard (ideal) constraints.

MuJoCo's equality constraints are soft; the paper's controller assumes hard ones. Every
tsmc loop therefore steps the hard-constrained equations of motion itself (the
measurements behind this choice are in :mod:`tsmc.pipelines.simulate`):

* **Dynamics**: q̈ = M⁻¹ (N_cᵀ τ − N_cᵀ f − b_c) with Model-A's projection (Eqs. 15–16),
  the exact solution of M q̈ + f + J_cᵀ λ = τ, J_c q̈ = b for any τ.
* **Integrator**: classical 4-stage Runge–Kutta; τ is either held over the step
  (zero-order hold, a digital controller) or re-evaluated at every stage (state-dependent
  forces such as muscles); positions advance on the configuration manifold
  (``mj_integratePos``) as MuJoCo's own RK4 does.
* **Projection** after each step: Gauss–Newton on φ(q) = 0 with mass-weighted
  minimum-norm corrections Δq = −M⁻¹ J_cᵀ (J_c M⁻¹ J_cᵀ)⁺ φ, then, when |J_c q̇| is above
  its tolerance, q̇ ← q̇ − M⁻¹ J_cᵀ (J_c M⁻¹ J_cᵀ)⁺ J_c q̇ (the velocity an ideal constraint
  impulse leaves).
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import DivergenceError, SolverError
from tsmc.plant.constraints import constraint_inertia
from tsmc.plant.plant import Plant

__all__ = ["advance", "hard_accelerations", "project_state", "rk4_step"]

Forces = NDArray[np.float64] | Callable[[Plant], NDArray[np.float64]]
"""Generalized forces τ (nv,): an array held over the step, or ``tau(plant)`` evaluated at
the plant's state at every stage."""


def advance(
    model: mujoco.MjModel, q: NDArray[np.float64], v: NDArray[np.float64], h: float
) -> NDArray[np.float64]:
    """q ⊕ h v on the configuration manifold (``mj_integratePos``), a new (nq,) array."""
    out = np.array(q, dtype=np.float64)
    mujoco.mj_integratePos(model, out, np.asarray(v, dtype=np.float64), h)
    return out


def hard_accelerations(plant: Plant, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """q̈ (nv,) of the hard-constrained dynamics under τ at the plant's current state.

    Model-A's M⁻¹ (N_cᵀ τ − N_cᵀ f − b_c) without forming N_cᵀ: with q̈₀ = M⁻¹ (τ − f),
    q̈ = q̈₀ − W Λ_c (J_c q̈₀ − b), the least M-norm correction that meets J_c q̈ = b
    (Eqs. 15–16; W = M⁻¹ J_cᵀ, Λ_c = (J_c W)⁺).
    """
    free = plant.solve_M(np.asarray(tau, dtype=np.float64) - plant.f)
    if plant.nc == 0:
        return free
    return free - _mass_weighted_correction(plant, plant.J_c @ free - plant.b)


def rk4_step(
    plant: Plant,
    q0: NDArray[np.float64],
    v0: NDArray[np.float64],
    tau: Forces,
    h: float,
    *,
    a0: NDArray[np.float64] | None = None,
    at_start: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One RK4 step of the hard-constrained dynamics.

    Args:
        plant: The plant; its state is changed (it ends at the last stage).
        q0: Positions (nq,) at the start of the step.
        v0: Velocities (nv,) at the start.
        tau: Forces held over the step, or a callable evaluated at each stage.
        h: Step [s].
        a0: q̈ at (q0, v0) when already known (saves one evaluation).
        at_start: The plant is already at (q0, v0) with no external load in f (as
            :meth:`~tsmc.plant.Plant.set_state` ``(q0, v0)`` leaves it), so the first
            stage does not set it again.

    Returns:
        ``(q1, v1)`` after the step (not yet projected onto the constraints).

    Raises:
        DivergenceError: A stage's state or forces are not finite (no time given: the
            caller knows it).
    """
    model = plant.model

    def accel(q: NDArray[np.float64], v: NDArray[np.float64], *, placed: bool = False
              ) -> NDArray[np.float64]:
        _check_finite(q, v)
        if not placed:
            plant.set_state(q, v)
        forces = tau(plant) if callable(tau) else tau
        if not np.isfinite(forces).all():
            raise DivergenceError("the generalized forces of an RK4 stage are not finite: "
                                  "gains too high (--kp/--kd) or a goal that jumps?")
        return hard_accelerations(plant, forces)

    if a0 is None:
        a0 = accel(q0, v0, placed=at_start)
    v2 = v0 + 0.5 * h * a0
    a2 = accel(advance(model, q0, v0, 0.5 * h), v2)
    v3 = v0 + 0.5 * h * a2
    a3 = accel(advance(model, q0, v2, 0.5 * h), v3)
    v4 = v0 + h * a3
    a4 = accel(advance(model, q0, v3, h), v4)
    v1 = v0 + (h / 6.0) * (a0 + 2.0 * a2 + 2.0 * a3 + a4)
    q1 = advance(model, q0, (v0 + 2.0 * v2 + 2.0 * v3 + v4) / 6.0, h)
    _check_finite(q1, v1)
    return q1, v1


def _check_finite(q: NDArray[np.float64], v: NDArray[np.float64]) -> None:
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        raise DivergenceError("the state of an RK4 stage is not finite: gains too high "
                              "for the time step (--kp/--kd) or a goal that jumps?")


def project_state(
    plant: Plant,
    q: NDArray[np.float64],
    v: NDArray[np.float64],
    *,
    tolerance: float = 1e-12,
    velocity_tolerance: float = 1e-9,
    max_iterations: int = 10,
    t: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float]:
    """Project (q, q̇) onto φ(q) = 0 and J_c q̇ = 0 (mass-weighted minimum-norm corrections).

    Positions are corrected while max |φ| > ``tolerance``; velocities when
    max |J_c q̇| > ``velocity_tolerance``. The plant is left at the projected state.

    Args:
        plant: The plant.
        q: Positions (nq,).
        v: Velocities (nv,).
        tolerance: Largest accepted |φ| [m or rad].
        velocity_tolerance: Largest accepted |J_c q̇| [m/s or rad/s].
        max_iterations: Gauss–Newton corrections allowed.
        t: Time of the state [s], for the error message.

    Returns:
        ``(q, q̇, max |φ| before, max |φ| after)``.

    Raises:
        SolverError: |φ| stays above ``tolerance`` after ``max_iterations`` corrections.
    """
    plant.set_state(q, v)
    if plant.nc == 0:
        return q, v, 0.0, 0.0
    before = float(np.max(np.abs(plant.phi)))
    violation = before
    iterations = 0
    while violation > tolerance:
        if iterations == max_iterations:
            raise SolverError(
                f"t = {t:.6g} s: constraint violation {violation:.3g} still above the "
                f"projection tolerance {tolerance:.3g} after {max_iterations} corrections"
            )
        q = advance(plant.model, q, _mass_weighted_correction(plant, -plant.phi), 1.0)
        plant.set_state(q, v)
        violation = float(np.max(np.abs(plant.phi)))
        iterations += 1
    velocity_residual = plant.J_c @ v
    if np.max(np.abs(velocity_residual)) > velocity_tolerance:
        v = v + _mass_weighted_correction(plant, -velocity_residual)
        plant.set_velocity(v)
    return q, v, before, violation


def _mass_weighted_correction(plant: Plant, residual: NDArray[np.float64]) -> NDArray[np.float64]:
    """Δ (nv,) of least M-norm with J_c Δ = residual: W Λ_c residual with W = M⁻¹ J_cᵀ and
    Λ_c = (J_c W)⁺ (Model-A's, Eq. 15; :func:`constraint_inertia`)."""
    W = plant.solve_M(plant.J_c.T)  # noqa: N806
    Lambda_c, _ = constraint_inertia(plant.J_c @ W)  # noqa: N806
    return W @ (Lambda_c @ residual)
