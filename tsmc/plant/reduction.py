"""Independent coordinates of a constrained plant.

With hard constraints φ(q) = 0 (Jacobian J_c, c independent rows) only the components of
a generalized force τ in the constraint null space move the model. The nv DoFs are split
into c *dependent* DoFs d (for a joint equality its first joint; the others chosen by
pivoted QR of J_c, root DoFs last) and nv − c independent DoFs i. Then

    Z = [I; −J_c,d⁻¹ J_c,i]  (rows i, then d; nv × (nv − c)),  J_c Z = 0,

so q̇ = Z q̇_i meets J_c q̇ = 0 and the generalized forces that act on the motion are
Zᵀ τ ((nv − c,) [N m, N]). An equilibrium such as Eq. (43) is written in these
coordinates: Zᵀ (R_m f + S β) = Zᵀ τ.
"""

from __future__ import annotations

import mujoco
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from tsmc.model.coordinates import HINGE, SLIDE
from tsmc.plant.dofs import dof_layout
from tsmc.plant.plant import Plant
from tsmc.plant.stepping import project_state

__all__ = ["assemble_dependent", "constraint_columns", "dependent_dofs", "null_basis"]


def dependent_dofs(plant: Plant) -> NDArray[np.int64]:
    """c dependent DoFs: first joints of joint equalities, the rest by pivoted QR of J_c."""
    model = plant.model
    J = np.array(plant.J_c)
    if J.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    _, _, root = dof_layout(model)
    chosen: list[int] = []
    rows_left = []
    row = 0
    for i in range(model.neq):
        if not plant.data.eq_active[i]:
            continue
        kind = int(model.eq_type[i])
        n_rows = {int(mujoco.mjtEq.mjEQ_JOINT): 1, int(mujoco.mjtEq.mjEQ_CONNECT): 3}.get(
            kind, 6 if float(model.eq_data[i, 10]) != 0.0 else 3)
        if kind == int(mujoco.mjtEq.mjEQ_JOINT):
            chosen.append(int(model.jnt_dofadr[model.eq_obj1id[i]]))
        else:
            rows_left.extend(range(row, row + n_rows))
        row += n_rows
    if rows_left:
        weights = np.where(root, 1e-3, 1.0)
        weights[chosen] = 0.0
        _, _, piv = scipy.linalg.qr(J[rows_left] * weights, pivoting=True, mode="economic")
        chosen += [int(p) for p in piv[: np.linalg.matrix_rank(J[rows_left])]]
    return np.array(sorted(chosen), dtype=np.int64)


def constraint_columns(plant: Plant) -> NDArray[np.bool_]:
    """``(nv,)`` DoFs that a constraint row may involve (J_c's nonzeros at this state and
    the second joint of every joint equality, whose coefficient P′ may vanish)."""
    model = plant.model
    columns = np.any(np.abs(plant.J_c) > 0.0, axis=0)
    for i in range(model.neq):
        if int(model.eq_type[i]) == int(mujoco.mjtEq.mjEQ_JOINT) and model.eq_obj2id[i] >= 0:
            columns[int(model.jnt_dofadr[model.eq_obj2id[i]])] = True
    return columns


def null_basis(J_c: NDArray[np.float64], dep: NDArray[np.int64],
               ind: NDArray[np.int64]) -> NDArray[np.float64]:
    """Z (nv, nv − c) with J_c Z = 0 and Z[ind] = I: tsmc's constraint null-space basis.

    Z[dep] = −J_c,d⁺ J_c,i by least squares (J_c,d is square and invertible for c
    independent rows from :func:`dependent_dofs`). It serves TSCMC's reduction of Eq. (43)
    and its initial velocity (:func:`tsmc.pipelines.cmc.problem.prepare_cmc`) and TSDIK's
    initial velocity (:func:`tsmc.pipelines.tsdik.run_tsdik`) because

    * it holds for every equality type (joint, connect, weld), where the analytic
      ∂q/∂q_ind of :class:`tsmc.model.coupling.Coupling` covers joint equalities only;
    * its coordinates are the independent DoFs themselves (Zᵀ τ has one row per
      independent DoF, so reserves and moment arms keep their DoFs' rows), which an
      orthonormal (SVD) basis of the null space does not give.

    A least-squares velocity q̇ = Z (J Z)⁺ v_d does not depend on the basis when J Z has
    full column rank.

    Args:
        J_c: ``(c, nv)`` constraint Jacobian.
        dep: ``(c,)`` dependent DoFs.
        ind: ``(nv − c,)`` independent DoFs.
    """
    nv = J_c.shape[1]
    Z = np.zeros((nv, ind.size))  # noqa: N806
    Z[ind, np.arange(ind.size)] = 1.0
    if dep.size:
        Z[dep] = -np.linalg.lstsq(J_c[:, dep], J_c[:, ind], rcond=None)[0]
    return Z


def assemble_dependent(plant: Plant, q: NDArray[np.float64], v: NDArray[np.float64],
                       dep: NDArray[np.int64], ind: NDArray[np.int64], *,
                       tolerance: float) -> tuple[NDArray, NDArray]:
    """Satisfy the constraints by moving the dependent DoFs only (Newton on φ = 0), then
    set their velocities (J_c q̇ = 0), keeping the independent coordinates as given; a
    final mass-weighted projection (:func:`~tsmc.plant.stepping.project_state`) polishes
    the result.

    Args:
        plant: The plant (left at an intermediate state).
        q: ``(nq,)`` coordinates; v: ``(nv,)`` velocities.
        dep, ind: Dependent and independent DoFs (:func:`dependent_dofs`).
        tolerance: Accepted max |φ| [m, rad].

    Raises:
        SolverError: The constraints cannot be satisfied.
    """
    model = plant.model
    q, v = q.copy(), v.copy()
    if dep.size:
        scalar = np.array([int(model.jnt_type[model.dof_jntid[d]]) in (HINGE, SLIDE)
                           for d in dep])
        if scalar.all():
            qpos = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in dep])
            for _ in range(20):
                plant.set_state(q, v)
                if np.max(np.abs(plant.phi)) <= tolerance:
                    break
                q[qpos] -= np.linalg.lstsq(plant.J_c[:, dep], plant.phi, rcond=None)[0]
            plant.set_state(q, v)
            v[dep] = -np.linalg.lstsq(plant.J_c[:, dep], plant.J_c[:, ind] @ v[ind],
                                      rcond=None)[0]
    q, v, _, _ = project_state(plant, q, v, tolerance=tolerance)
    return q, v
