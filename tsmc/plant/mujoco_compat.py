"""Every MuJoCo-version-sensitive call of tsmc, in one place.

MuJoCo changed several storage formats across releases: the inertia matrix moved from the
``qM`` layout to a CSR matrix ``d.M`` (and :func:`mujoco.mj_fullM` took ``(m, d, dst)``), the
tendon Jacobian and the actuator moment arms became compressed-row matrices, and the
constraint Jacobian ``efc_J`` is sparse or dense depending on ``m.opt.jacobian`` and ``nv``.
The functions here return plain dense ``numpy`` arrays whatever the installed version is.
Versions are compared as integer tuples, never as strings.
"""

from __future__ import annotations

import weakref

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import UnknownNameError

__all__ = [
    "MUJOCO_VERSION",
    "actuator_generalized_force",
    "actuator_moment",
    "actuator_moment_entries",
    "constraint_jacobian",
    "full_inertia",
    "object_id",
    "object_names",
    "quat_error",
    "tendon_jacobian",
]


def _version_tuple(text: str) -> tuple[int, ...]:
    parts = []
    for piece in text.split("."):
        digits = "".join(ch for ch in piece if ch.isdigit())
        if not digits:
            break
        parts.append(int(digits))
    return tuple(parts)


MUJOCO_VERSION: tuple[int, ...] = _version_tuple(mujoco.__version__)
"""The installed MuJoCo version as an integer tuple, e.g. ``(4, 0, 1)``."""

_MINIMUM_VERSION = (4, 0)
if MUJOCO_VERSION < _MINIMUM_VERSION:
    raise ImportError(
        f"tsmc needs MuJoCo >= {'.'.join(map(str, _MINIMUM_VERSION))}; "
        f"installed: {mujoco.__version__}"
    )


def full_inertia(
    m: mujoco.MjModel, d: mujoco.MjData, out: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Dense joint-space inertia matrix M(q) of the last ``mj_fwdPosition``/``mj_crb``.

    Args:
        m: The model.
        d: Data on which the composite rigid body step has run.
        out: Optional C-contiguous ``(nv, nv)`` array to write into.

    Returns:
        M, ``(nv, nv)`` [kg, kg m, kg m^2 by DoF type], symmetric positive definite.
    """
    if out is None:
        out = np.zeros((m.nv, m.nv))
    # MuJoCo 4 keeps M as the CSR matrix d.M (d.qM is gone) and mj_fullM takes (m, d, dst).
    mujoco.mj_fullM(m, d, out)
    return out


def _csr_to_dense(
    values: NDArray[np.float64],
    rownnz: NDArray[np.int32],
    rowadr: NDArray[np.int32],
    colind: NDArray[np.int32],
    nrow: int,
    ncol: int,
) -> NDArray[np.float64]:
    dense = np.zeros((nrow, ncol))
    if nrow and ncol:
        mujoco.mju_sparse2dense(
            dense,
            np.ascontiguousarray(values, dtype=np.float64),
            np.ascontiguousarray(rownnz[:nrow], dtype=np.int32),
            np.ascontiguousarray(rowadr[:nrow], dtype=np.int32),
            np.ascontiguousarray(colind, dtype=np.int32),
        )
    return dense


def constraint_jacobian(m: mujoco.MjModel, d: mujoco.MjData) -> NDArray[np.float64]:
    """Dense constraint Jacobian ``efc_J`` of the last ``mj_fwdPosition``.

    The first ``d.ne`` rows are the equality constraints, in the order of ``m.eq_*`` (rows of
    inactive or empty equalities are absent); ``d.efc_id`` gives the equality of each row.

    Returns:
        ``(nefc, nv)`` dense copy, whether MuJoCo stored it sparse (``m.opt.jacobian`` sparse,
        or auto with ``nv >= 60``) or dense.
    """
    nefc, nv = int(d.nefc), int(m.nv)
    if nefc == 0:
        return np.zeros((0, nv))
    if mujoco.mj_isSparse(m):
        return _csr_to_dense(
            d.efc_J, d.efc_J_rownnz, d.efc_J_rowadr, d.efc_J_colind, nefc, nv
        )
    return np.array(d.efc_J[: nefc * nv]).reshape(nefc, nv)


def tendon_jacobian(m: mujoco.MjModel, d: mujoco.MjData) -> NDArray[np.float64]:
    """Dense tendon Jacobian ∂L/∂q, ``(ntendon, nv)`` [m/rad or m/m].

    MuJoCo 4 stores ``d.ten_J`` compressed, with its (constant) row structure in
    ``m.ten_J_rownnz``, ``m.ten_J_rowadr`` and ``m.ten_J_colind``.
    """
    return _csr_to_dense(
        d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind, int(m.ntendon), int(m.nv)
    )


def actuator_moment(m: mujoco.MjModel, d: mujoco.MjData) -> NDArray[np.float64]:
    """Dense actuator moment arms, ``(nu, nv)``: generalized force per unit actuator force.

    MuJoCo 4 stores ``d.actuator_moment`` compressed with ``d.moment_rownnz/rowadr/colind``.
    """
    return _csr_to_dense(
        d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind, int(m.nu), int(m.nv)
    )


def actuator_moment_entries(d: mujoco.MjData, ids: NDArray[np.int64]
                            ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(entries, owner)``: the positions in MuJoCo 4's compressed ``d.actuator_moment``
    of the rows of actuators ``ids``, and the index into ``ids`` of each. The structure is
    the same at every state of a model (:func:`tsmc.plant.muscles.moment_arm_support`)."""
    adr = np.asarray(d.moment_rowadr, dtype=np.int64)[ids]
    nnz = np.asarray(d.moment_rownnz, dtype=np.int64)[ids]
    owner = np.repeat(np.arange(len(ids)), nnz)
    entries = np.repeat(adr, nnz) + (np.arange(owner.size) - np.repeat(np.cumsum(nnz) - nnz, nnz))
    return entries, owner


def actuator_generalized_force(m: mujoco.MjModel, d: mujoco.MjData, entries: NDArray[np.int64],
                               owner: NDArray[np.int64],
                               force: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(nv,)`` Σ_k (∂L_k/∂q) F_k of actuators with MuJoCo forces ``force`` (negative
    pulls), from the compressed rows of ``d.actuator_moment``
    (:func:`actuator_moment_entries`) without forming the dense matrix: the generalized
    force ``qfrc_actuator`` those forces give."""
    values = np.asarray(d.actuator_moment)[entries] * force[owner]
    return np.bincount(np.asarray(d.moment_colind)[entries], weights=values,
                       minlength=int(m.nv))


_KIND_NAMES = {
    mujoco.mjtObj.mjOBJ_BODY: "body",
    mujoco.mjtObj.mjOBJ_SITE: "site",
    mujoco.mjtObj.mjOBJ_JOINT: "joint",
    mujoco.mjtObj.mjOBJ_EQUALITY: "equality",
    mujoco.mjtObj.mjOBJ_ACTUATOR: "actuator",
    mujoco.mjtObj.mjOBJ_TENDON: "tendon",
}

_COUNTS = {
    mujoco.mjtObj.mjOBJ_BODY: "nbody",
    mujoco.mjtObj.mjOBJ_SITE: "nsite",
    mujoco.mjtObj.mjOBJ_JOINT: "njnt",
    mujoco.mjtObj.mjOBJ_EQUALITY: "neq",
    mujoco.mjtObj.mjOBJ_ACTUATOR: "nu",
    mujoco.mjtObj.mjOBJ_TENDON: "ntendon",
}


_NAMES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # model -> {type: names}


def object_names(m: mujoco.MjModel, objtype: mujoco.mjtObj) -> tuple[str, ...]:
    """Names of all objects of one type, by id (unnamed objects give ``''``).

    Looked up once per model and type (a compiled model's names do not change).
    """
    by_type = _NAMES.setdefault(m, {})
    names = by_type.get(objtype)
    if names is None:
        count = int(getattr(m, _COUNTS[objtype]))
        names = by_type[objtype] = tuple(
            mujoco.mj_id2name(m, objtype, i) or "" for i in range(count))
    return names


def object_id(m: mujoco.MjModel, objtype: mujoco.mjtObj, name: str, *, where: str = "") -> int:
    """Id of a named object.

    Raises:
        UnknownNameError: The model has no such object; the message lists the valid names.
    """
    index = mujoco.mj_name2id(m, objtype, name)
    if index < 0:
        valid = [n for n in object_names(m, objtype) if n]
        raise UnknownNameError(_KIND_NAMES[objtype], name, valid, where=where)
    return int(index)


def quat_error(quat_target: NDArray[np.float64], quat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector log(R_target Rᵀ) [rad] in the ground frame, from wxyz quaternions.

    The result is the axis-angle vector of the rotation that takes ``quat`` to
    ``quat_target``, expressed in the frame both are expressed in; its norm is at most π,
    and q and −q give the same result.

    Args:
        quat_target: ``(4,)`` wxyz.
        quat: ``(4,)`` wxyz.

    Returns:
        ``(3,)`` [rad].
    """
    inv = np.empty(4)
    mujoco.mju_negQuat(inv, np.asarray(quat, dtype=np.float64))
    rel = np.empty(4)
    mujoco.mju_mulQuat(rel, np.asarray(quat_target, dtype=np.float64), inv)
    out = np.empty(3)
    mujoco.mju_quat2Vel(out, rel, 1.0)
    return out
