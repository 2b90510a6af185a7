"""The accelerations as an affine function of the actuator forces: q̈ = A f + a₀.

At a state (q, q̇) with the external loads' generalized force τ_e, the equations of motion
M q̈ + c = τ_e + B f + J_cᵀ λ with the constraints J_c q̈ = b (Eqs. 8–11) give, in the
independent DoFs (q̇ = Z q̇_ind, Z[ind] = I, Z[dep] = −J_c,d⁻¹ J_c,i as
:func:`~tsmc.plant.reduction.null_basis` builds it, here by one solve with the square
J_c,d):

    H q̈_ind = Zᵀ (B f + τ_e − c − M ζ),   H = Zᵀ M Z,   q̈ = Z q̈_ind + ζ,

where ζ (zero on the independent DoFs) takes the dependent accelerations to
J_c,d ζ_d = b − 2 J_c q̇ / τ − φ / τ² (Baumgarte's stabilisation with time constant
τ = :data:`BAUMGARTE_STEPS` steps, which holds the integrated state on the constraints).
B is ``(nv, k)``: a coordinate actuator is a unit column on its DoF; a residual is the
root generalized force its OpenSim point or torque actuator applies at unit force
(:meth:`~tsmc.pipelines.cmc.actuators.Actuators.residual_wrench_basis`), so f is in the
actuators' own convention (forces along ground axes at their points, torques about
ground axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from tsmc.errors import InputError, SolverError
from tsmc.pipelines.cmc.actuators import Actuators
from tsmc.plant import Plant

__all__ = ["BAUMGARTE_STEPS", "ActuatorMatrix", "AffineDynamics", "accelerations",
           "affine_dynamics"]

BAUMGARTE_STEPS = 10.0
"""Time constant of the constraint stabilisation, in integration steps."""


@dataclass(frozen=True)
class AffineDynamics:
    """q̈ = A f + a₀ at one state.

    Attributes:
        A: ``(nv, k)`` [1/kg, 1/(kg m²), ...] acceleration per unit actuator force.
        a0: ``(nv,)`` [m/s², rad/s²] acceleration without actuator forces.
    """

    A: NDArray[np.float64]  # noqa: N815 - the map's symbol
    a0: NDArray[np.float64]


class ActuatorMatrix:
    """B at any state of the plant, for one actuator set (module docstring): unit columns
    for the coordinate actuators, and for the residuals the root generalized forces of
    :meth:`~tsmc.pipelines.cmc.actuators.Actuators.residual_wrench_basis`.

    Raises:
        InputError: The residuals are not all point or torque actuators of a set.
    """

    def __init__(self, plant: Plant, acts: Actuators) -> None:
        self._acts = acts
        self._nv = plant.nv
        reserves = np.flatnonzero(~acts.residual)
        self._reserve_dofs, self._reserves = acts.dofs[reserves], reserves
        rows = np.flatnonzero(acts.residual)
        self._block = np.ix_(acts.dofs[rows], rows)
        specs = [acts.specs[j] if acts.specs else None for j in rows]
        if any(spec is None or spec.kind == "coordinate" for spec in specs):
            raise InputError("RRA needs residuals that are point and torque actuators of an "
                             "actuator set (--actuators), as OpenSim's RRA actuators")

    def __call__(self, plant: Plant) -> NDArray[np.float64]:
        """``(nv, k)`` B at the plant's state."""
        B = np.zeros((self._nv, self._acts.dofs.size))  # noqa: N806
        B[self._reserve_dofs, self._reserves] = 1.0
        basis = self._acts.residual_wrench_basis(plant.model, plant.data)
        if basis is not None:
            B[self._block] = basis
        return B


def _forward(plant: Plant, forces: NDArray[np.float64], dep: NDArray[np.int64],
             ind: NDArray[np.int64], h: float) -> NDArray[np.float64]:
    """``(nv, m)`` q̈ of each column of ``forces`` ``(nv, m)`` [N, N m] acting alone (the
    last column with the bias: it holds −c), ζ added to the last column only."""
    M = plant.M  # noqa: N806
    if not dep.size:
        return plant.solve_M(forces)
    J_c = plant.J_c  # noqa: N806
    Z = np.zeros((plant.nv, ind.size))  # noqa: N806 - null_basis, J_c,d square
    Z[ind, np.arange(ind.size)] = 1.0
    tau_s = BAUMGARTE_STEPS * h
    rhs = np.array(plant.b) - 2.0 * (J_c @ plant.data.qvel) / tau_s - plant.phi / tau_s**2
    _, _, solved, info = lapack.dgesv(J_c[:, dep], np.column_stack([J_c[:, ind], rhs]))
    if info:
        raise SolverError(f"the dependent DoFs' constraint Jacobian is singular (dgesv "
                          f"info {info})")
    Z[dep] = -solved[:, :-1]
    zeta = np.zeros(plant.nv)
    zeta[dep] = solved[:, -1]
    forces = forces.copy()
    forces[:, -1] -= M @ zeta
    _, reduced, info = lapack.dposv(Z.T @ M @ Z, Z.T @ forces)
    if info:
        raise SolverError(f"the reduced inertia matrix is not positive definite (dposv "
                          f"info {info})")
    out = Z @ reduced
    out[:, -1] += zeta
    return out


def affine_dynamics(plant: Plant, actuators: NDArray[np.float64],
                    external: NDArray[np.float64], dep: NDArray[np.int64],
                    ind: NDArray[np.int64], h: float) -> AffineDynamics:
    """q̈ = A f + a₀ at the plant's state (module docstring).

    Args:
        plant: The plant at the state.
        actuators: ``(nv, k)`` B at the state (:class:`ActuatorMatrix`).
        external: ``(nv,)`` τ_e, the external loads' generalized force [N, N m].
        dep, ind: Dependent and independent DoFs.
        h: The integration step [s] that sets Baumgarte's time constant.
    """
    solved = _forward(plant, np.column_stack([actuators, external - plant.f]), dep, ind, h)
    return AffineDynamics(solved[:, :-1], solved[:, -1])


def accelerations(plant: Plant, applied: NDArray[np.float64], dep: NDArray[np.int64],
                  ind: NDArray[np.int64], h: float) -> NDArray[np.float64]:
    """``(nv,)`` q̈ at the plant's state under the generalized force ``applied`` ``(nv,)``
    [N, N m] (actuators and external loads, e.g. held from the start of an interval), as
    :func:`affine_dynamics` gives it, in one solve."""
    return _forward(plant, (applied - plant.f)[:, None], dep, ind, h)[:, 0]
