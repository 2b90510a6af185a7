"""Labels, kinds and axes of a model's coordinates (qpos) and degrees of freedom (qvel).

A hinge or slide joint has one coordinate and one DoF named after the joint; a free joint
has 7 coordinates (``_px, _py, _pz`` [m], ``_qw … _qz``) and 6 DoFs (``_vx, _vy, _vz``
[m/s] then ``_wx, _wy, _wz`` [rad/s]); a ball joint 4 coordinates and 3 DoFs. The *root*
DoFs are the 6 of a body attached to the world by a 6-DoF joint (where a computed muscle
control puts its residual actuators).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.plant._mujoco import object_names
from tsmc.plant.plant import Plant

__all__ = ["BALL", "FREE", "HINGE", "SLIDE", "dof_axes", "dof_layout", "qpos_labels"]

HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
FREE = int(mujoco.mjtJoint.mjJNT_FREE)
BALL = int(mujoco.mjtJoint.mjJNT_BALL)


def dof_layout(model: mujoco.MjModel) -> tuple[list[str], NDArray[np.bool_], NDArray[np.bool_]]:
    """DoF labels ``(nv,)``, translational flags ``(nv,)`` and root flags ``(nv,)``."""
    labels: list[str] = []
    trans: list[bool] = []
    for j, name in enumerate(object_names(model, mujoco.mjtObj.mjOBJ_JOINT)):
        kind = int(model.jnt_type[j])
        name = name or f"joint{j}"
        if kind == FREE:
            labels += [f"{name}_{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
            trans += [True] * 3 + [False] * 3
        elif kind == BALL:
            labels += [f"{name}_{c}" for c in ("wx", "wy", "wz")]
            trans += [False] * 3
        else:
            labels.append(name)
            trans.append(kind == SLIDE)
    root = np.zeros(model.nv, dtype=bool)
    for b in range(1, model.nbody):
        if int(model.body_parentid[b]) != 0 or int(model.body_dofnum[b]) != 6:
            continue
        start = int(model.body_dofadr[b])
        root[start : start + 6] = True
    return labels, np.array(trans, dtype=bool), root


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


def qpos_labels(model: mujoco.MjModel) -> tuple[str, ...]:
    """``(nq,)`` labels of the coordinates."""
    labels: list[str] = []
    for j, name in enumerate(object_names(model, mujoco.mjtObj.mjOBJ_JOINT)):
        name = name or f"joint{j}"
        kind = int(model.jnt_type[j])
        if kind == FREE:
            labels += [f"{name}_{c}" for c in ("px", "py", "pz", "qw", "qx", "qy", "qz")]
        elif kind == BALL:
            labels += [f"{name}_{c}" for c in ("qw", "qx", "qy", "qz")]
        else:
            labels.append(name)
    return tuple(labels)
