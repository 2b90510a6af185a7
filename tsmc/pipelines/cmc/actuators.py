"""Reserve and residual actuators of a CMC run: one generalized force on one DoF each.

*Residuals* are the DoFs of a 6-DoF root joint (three translations: forces [N]; three
rotations: moments [N m]); *reserves* are the other independent DoFs
(:mod:`tsmc.plant.reduction`: no actuator on a DoF a constraint drives). By default every
independent DoF gets one (:func:`default_actuators`, βᵐᵃˣ = 100 N or N m,
:data:`tsmc.defaults.DEFAULT_BETA_MAX`); an OpenSim CMC actuator set replaces
them (:func:`set_actuators`). βᵐᵃˣ comes from the optimal force by
:func:`~tsmc.solvers.redundancy.beta_max_for_optimal_force` (OpenSim's cost
Σ a² + Σ (β/F_opt)²), and the controls of the actuators are β / F_opt.

In the loop a residual is a generalized force on its root DoF (a force through the root
joint's origin, a moment about the joint's own Euler axis). The outputs give instead the
values of the set's own actuators that apply the same root generalized forces (forces at
their points, e.g. 7 cm behind gait2354's pelvis origin, along their directions; torques
about their ground axes: a 6 × 6 solve per recorded pose, :func:`residuals_as_actuators`
with :meth:`Actuators.residual_wrench_basis`), so they compare one to one with OpenSim's
``_Actuation_force.sto``. Under ``torque`` actuation τ acts on every DoF; the actuators
only label its components.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.setups import ActuatorSpec
from tsmc.model.coordinates import HINGE, SLIDE
from tsmc.pipelines.cmc.config import CmcConfig
from tsmc.plant import Plant
from tsmc.plant.dofs import dof_axes
from tsmc.plant.mujoco_compat import object_names
from tsmc.solvers.redundancy import beta_max_for_optimal_force

__all__ = ["Actuators", "default_actuators", "residuals_as_actuators", "set_actuators"]

_AXIS_PARALLEL = 0.99  # |cos| above which an actuator direction is a DoF's axis


@dataclass(frozen=True)
class Actuators:
    """Reserve and residual actuators: one generalized force on one DoF each.

    Attributes:
        names: ``(k,)`` labels (OpenSim names from an actuator set, else
            ``<dof>_residual`` / ``<dof>_reserve``).
        dofs: ``(k,)`` DoF index of each.
        residual: ``(k,)`` True for root DoFs (residuals), False for reserves.
        translational: ``(k,)`` True where the DoF is a translation (force [N]).
        optimal_force: ``(k,)`` F_opt: control = β / F_opt [N or N m].
        beta_max: ``(k,)`` βᵐᵃˣ of Eq. (43) [N or N m].
        specs: ``(k,)`` the actuator set's entries (``None`` for default actuators).
    """

    names: tuple[str, ...]
    dofs: NDArray[np.int64]
    residual: NDArray[np.bool_]
    translational: NDArray[np.bool_]
    optimal_force: NDArray[np.float64]
    beta_max: NDArray[np.float64]
    specs: tuple[ActuatorSpec | None, ...] = ()

    def residual_wrench_basis(self, model: mujoco.MjModel,
                              data: mujoco.MjData) -> NDArray[np.float64] | None:
        """``(r, r)`` G: column j the root generalized force of residual j at unit value,
        as its OpenSim actuator applies it (a point force along its direction at its
        point, or a torque about its axis against the ground), at ``data``'s pose
        (``mj_kinematics`` and ``mj_comPos`` done). ``None`` unless every residual comes
        from a point or torque actuator of the set.
        """
        rows = np.flatnonzero(self.residual)
        specs = [self.specs[j] if self.specs else None for j in rows]
        if not rows.size or any(sp is None or sp.kind == "coordinate" for sp in specs):
            return None
        basis = np.zeros((rows.size, rows.size))
        jac_p, jac_r = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        for col, spec in enumerate(specs):
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.target)
            frame = data.xmat[body].reshape(3, 3)
            if spec.kind == "point":
                point = np.asarray(spec.point, dtype=np.float64)
                world = point if spec.point_is_global else data.xpos[body] + frame @ point
                direction = np.asarray(spec.direction, dtype=np.float64)
                if not spec.force_is_global:
                    direction = frame @ direction
                mujoco.mj_jac(model, data, jac_p, None, world, body)
                force = jac_p.T @ (direction / np.linalg.norm(direction))
            else:
                axis = np.asarray(spec.axis, dtype=np.float64)
                if not spec.torque_is_global:
                    axis = frame @ axis
                mujoco.mj_jac(model, data, None, jac_r, data.xpos[body], body)
                force = jac_r.T @ (axis / np.linalg.norm(axis))
            basis[:, col] = force[self.dofs[rows]]
        return basis


def default_actuators(independent: NDArray[np.bool_], labels: Sequence[str],
                      trans: NDArray[np.bool_], root: NDArray[np.bool_],
                      config: CmcConfig) -> Actuators:
    """One actuator per independent DoF: residuals on the root DoFs (βᵐᵃˣ
    ``config.residual_max``), reserves on the others (``config.reserve_max``); F_opt = βᵐᵃˣ.

    Args:
        independent: ``(nv,)`` True on the independent DoFs.
        labels, trans, root: :func:`tsmc.plant.dofs.dof_layout` of the model.
        config: Settings.
    """
    dofs = np.flatnonzero(independent)
    names = tuple(f"{labels[d]}_{'residual' if root[d] else 'reserve'}" for d in dofs)
    beta = np.where(root[dofs], config.residual_max, config.reserve_max)
    return Actuators(names, dofs.astype(np.int64), root[dofs], trans[dofs], beta.copy(), beta)


def set_actuators(plant: Plant, specs: Sequence[ActuatorSpec], path: Path,
                  independent: NDArray[np.bool_], labels: Sequence[str],
                  trans: NDArray[np.bool_], root: NDArray[np.bool_], n_muscles: int,
                  config: CmcConfig) -> Actuators:
    """The enabled actuators of an OpenSim CMC actuator set, one DoF each.

    A ``CoordinateActuator`` acts on its coordinate's DoF; a ``PointActuator`` (a
    ``TorqueActuator``) on the root body, against the ground, on the root translation
    (rotation) whose axis at the reference pose is parallel to its direction (|cos| ≥
    0.99). βᵐᵃˣ comes from the optimal force by
    :func:`~tsmc.solvers.redundancy.beta_max_for_optimal_force` with muscles and γ > 0,
    else βᵐᵃˣ = F_opt.

    Args:
        plant: The model's plant.
        specs: The set's entries (:func:`tsmc.io.setups.read_actuator_set`).
        path: The set's file, for error messages.
        independent: ``(nv,)`` True on the independent DoFs.
        labels, trans, root: :func:`tsmc.plant.dofs.dof_layout` of the model.
        n_muscles: Muscles of the redundancy problem (0 under torque actuation).
        config: Settings.

    Raises:
        UnknownNameError: A target that is not in the model.
        InputError: A point or torque actuator off the root or not against the ground, a
            direction parallel to no root DoF, a dependent DoF, two actuators on one DoF,
            or no enabled actuator.
    """
    model = plant.model
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    bodies = object_names(model, mujoco.mjtObj.mjOBJ_BODY)
    axes = dof_axes(plant)
    root_body = {int(model.dof_bodyid[d]) for d in np.flatnonzero(root)}
    names, dofs, forces, kept = [], [], [], []
    for spec in specs:
        if not spec.enabled:
            continue
        where = f"{path}, actuator '{spec.name}'"
        if spec.kind == "coordinate":
            if spec.target not in joints:
                valid = [n for j, n in enumerate(joints) if int(model.jnt_type[j]) in
                         (HINGE, SLIDE)]
                raise UnknownNameError("coordinate", spec.target, valid, where=where)
            dof = int(model.jnt_dofadr[joints.index(spec.target)])
        else:
            if spec.target not in bodies:
                raise UnknownNameError("body", spec.target, bodies[1:], where=where)
            against_ground = spec.body_b is None or spec.body_b.lower() in ("ground", "world")
            if bodies.index(spec.target) not in root_body or not against_ground:
                raise InputError(f"{where}: point and torque actuators are supported on the "
                                 "root body only (as residuals), acting against the ground")
            direction = np.asarray(spec.direction if spec.kind == "point" else spec.axis)
            is_global = spec.force_is_global if spec.kind == "point" else spec.torque_is_global
            if not is_global:
                body = bodies.index(spec.target)
                data = mujoco.MjData(model)
                mujoco.mj_kinematics(model, data)
                direction = data.xmat[body].reshape(3, 3) @ direction
            direction = direction / np.linalg.norm(direction)
            wanted = root & (trans if spec.kind == "point" else ~trans)
            cosines = np.where(wanted, np.abs(axes @ direction), 0.0)
            dof = int(np.argmax(cosines))
            if cosines[dof] < _AXIS_PARALLEL:
                raise InputError(f"{where}: direction {direction.round(3).tolist()} is not "
                                 "parallel to a root DoF axis")
        if not independent[dof]:
            raise InputError(f"{where}: DoF '{labels[dof]}' is driven by a constraint; "
                             "valid: independent DoFs")
        if dof in dofs:
            raise InputError(f"{where}: DoF '{labels[dof]}' already has actuator "
                             f"'{names[dofs.index(dof)]}'")
        names.append(spec.name)
        dofs.append(dof)
        forces.append(spec.optimal_force)
        kept.append(spec)
    if not names:
        raise InputError(f"{path}: no enabled coordinate, point or torque actuator")
    dof_arr = np.array(dofs, dtype=np.int64)
    f_opt = np.array(forces, dtype=np.float64)
    if n_muscles and config.gamma > 0.0:
        beta = beta_max_for_optimal_force(f_opt, n_muscles=n_muscles, gamma=config.gamma)
    else:
        beta = f_opt.copy()
    return Actuators(tuple(names), dof_arr, root[dof_arr], trans[dof_arr], f_opt, beta,
                     tuple(kept))


def residuals_as_actuators(model: mujoco.MjModel, acts: Actuators, q: NDArray[np.float64],
                            beta: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``(T, r)`` values of the set's residual actuators giving the root generalized forces
    β of each recorded pose (:meth:`Actuators.residual_wrench_basis`), or ``None``."""
    data = mujoco.MjData(model)
    rows = np.flatnonzero(acts.residual)
    out = np.zeros((q.shape[0], rows.size))
    for k in range(q.shape[0]):
        data.qpos[:] = q[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        basis = acts.residual_wrench_basis(model, data)
        if basis is None:
            return None
        out[k] = np.linalg.solve(basis, beta[k, rows])
    return out
