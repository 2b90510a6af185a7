"""Names of a model's coordinates: labels of ``qpos``/``qvel`` entries and OpenSim's types.

A hinge or slide joint is one OpenSim coordinate and labels its one entry with its name; a
ball joint has the entries ``<joint>_qw … _qz`` in ``qpos`` and ``<joint>_wx … _wz`` in
``qvel``, a free joint ``<joint>_px … _pz, _qw … _qz`` and ``<joint>_vx … _vz, _wx … _wz``.
An unnamed joint ``j`` is called ``joint<j>``.
"""

from __future__ import annotations

import mujoco

from tsmc.errors import InputError
from tsmc.model.keys import COUPLED_TEXT, SCALE_PREFIX, custom_text

HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
BALL = int(mujoco.mjtJoint.mjJNT_BALL)
FREE = int(mujoco.mjtJoint.mjJNT_FREE)
"""MuJoCo's joint types as the ints of ``model.jnt_type``."""
_QPOS_PARTS = {FREE: ("px", "py", "pz", "qw", "qx", "qy", "qz"), BALL: ("qw", "qx", "qy", "qz")}
_DOF_PARTS = {FREE: ("vx", "vy", "vz", "wx", "wy", "wz"), BALL: ("wx", "wy", "wz")}


def _labels(model: mujoco.MjModel, parts: dict[int, tuple[str, ...]]) -> tuple[str, ...]:
    labels: list[str] = []
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        suffixes = parts.get(int(model.jnt_type[j]))
        if suffixes is None:
            labels.append(name)
        else:
            labels += [f"{name}_{c}" for c in suffixes]
    return tuple(labels)


def qpos_labels(model: mujoco.MjModel) -> tuple[str, ...]:
    """``(nq,)`` label of each ``qpos`` entry (the module docstring)."""
    return _labels(model, _QPOS_PARTS)


def dof_labels(model: mujoco.MjModel) -> tuple[str, ...]:
    """``(nv,)`` label of each DoF (``qvel`` entry; the module docstring)."""
    return _labels(model, _DOF_PARTS)


def coordinate_joints(model: mujoco.MjModel) -> dict[str, int]:
    """``{joint name: joint id}`` of every joint (all must be hinges or slides).

    Raises:
        InputError: A ball or free joint (analyze works on one joint per coordinate).
    """
    joints = {}
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
        if int(model.jnt_type[j]) not in (HINGE, SLIDE):
            kind = mujoco.mjtJoint(int(model.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise InputError(
                f"joint '{name}' is a {kind} joint; analyze needs one hinge or slide joint "
                "per coordinate (as tsmc convert makes them)"
            )
        joints[name] = j
    return joints


def rotational_coordinates(model: mujoco.MjModel) -> tuple[str, ...]:
    """Coordinates whose columns are in degrees when a file says ``inDegrees=yes``.

    As OpenSim: only coordinates of motion type *Rotational*, i.e. hinge joints that the
    converter did not list as *Coupled* (custom text :data:`tsmc.model.keys.COUPLED_TEXT`;
    e.g. MoBL's wrist ``flexion`` and ``deviation``). OpenSim writes Coupled coordinates
    unconverted (radians) even in a file that says ``inDegrees=yes``. A hinge that carries
    ``a · q`` (custom numeric :data:`tsmc.model.keys.SCALE_PREFIX` ``<coordinate>``) is
    Coupled too, for MJCF files without the list.

    Raises:
        InputError: A ball or free joint (:func:`coordinate_joints`).
    """
    coupled = set(custom_text(model, COUPLED_TEXT).split()) - {"-"}
    return tuple(
        name
        for name, j in coordinate_joints(model).items()
        if int(model.jnt_type[j]) == HINGE
        and name not in coupled
        and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, SCALE_PREFIX + name) < 0
    )
