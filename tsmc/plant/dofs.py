"""Kinds and axes of a model's degrees of freedom (qvel), with their labels.

A hinge or slide joint has one DoF named after the joint; a free joint has 6 DoFs
(``_vx, _vy, _vz`` [m/s] then ``_wx, _wy, _wz`` [rad/s]) and a ball joint 3 (labels:
:func:`tsmc.model.coordinates.dof_labels`). The *root* DoFs are the 6 of a body attached to
the world by a 6-DoF joint (where a computed muscle control puts its residual actuators).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.model.coordinates import BALL, FREE, HINGE, SLIDE, dof_labels
from tsmc.plant.plant import Plant

__all__ = ["dof_axes", "dof_layout"]



def dof_layout(model: mujoco.MjModel) -> tuple[list[str], NDArray[np.bool_], NDArray[np.bool_]]:
    """DoF labels ``(nv,)``, translational flags ``(nv,)`` and root flags ``(nv,)``."""
    trans: list[bool] = []
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        if kind == FREE:
            trans += [True] * 3 + [False] * 3
        elif kind == BALL:
            trans += [False] * 3
        else:
            trans.append(kind == SLIDE)
    root = np.zeros(model.nv, dtype=bool)
    for b in range(1, model.nbody):
        if int(model.body_parentid[b]) != 0 or int(model.body_dofnum[b]) != 6:
            continue
        start = int(model.body_dofadr[b])
        root[start : start + 6] = True
    return list(dof_labels(model)), np.array(trans, dtype=bool), root


def dof_axes(plant: Plant) -> NDArray[np.float64]:
    """``(nv, 3)`` ground-frame axis of every hinge/slide DoF at the reference pose."""
    model = plant.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    axes = np.zeros((model.nv, 3))
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        adr = int(model.jnt_dofadr[j])
        if kind in (HINGE, SLIDE):
            axes[adr] = data.xaxis[j]
        elif kind == FREE:
            axes[adr : adr + 3] = np.eye(3)
            axes[adr + 3 : adr + 6] = data.xmat[model.jnt_bodyid[j]].reshape(3, 3).T
    return axes
