"""Rows of a model's equality constraints: J_c, b and φ of Eqs. (9)–(11) per equality type.

Rows are built from the model's equality definitions, in MuJoCo's row order:

* ``connect``: 3 rows, φ = p₁ − p₂ (the anchor points on the first and second object, ground
  frame [m]), J = J_p(body₁, p₁) − J_p(body₂, p₂). λ is the force [N] that the first object
  exerts on the second at the anchor, in the ground frame.
* ``weld``: 3 position rows as for ``connect`` (MuJoCo's anchors), then 3 orientation rows:
  φ = log(R₁ R_rel R₂ᵀ) (rotation vector in the ground frame [rad]; R_rel is the weld's
  ``relpose``), J = J_ω(body₁) − J_ω(body₂). MuJoCo's ``torquescale`` only weights its soft
  solver and is ignored, except that ``torquescale = 0`` (orientation not constrained) drops
  the orientation rows. λ is [force [N]; torque [N m]] exerted by the first on the second.
* ``joint``: 1 row, φ = q₁ − q₁⁰ − P(q₂ − q₂⁰) with P the polynomial of ``polycoef`` (or
  φ = q₁ − q₁⁰ − c₀ without a second joint), J = e₁ − P′ e₂, b = P″ q̇₂². When the model
  records the exact function F of the first joint
  (:func:`tsmc.model.coupling.coupling_functions`), F takes P's place: φ = q₁ − q₁⁰ −
  F(q₂ − q₂⁰), J = e₁ − F′ e₂, b = F″ q̇₂². λ is a generalized force [N m or N].

``tendon``, ``flex`` and other equality types are rejected by :func:`resolve_equality`.
:class:`tsmc.plant.Plant` resolves the equalities once, caches the :func:`active_layout` of
each set of active flags and calls :func:`constraint_rows` at every state.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.model.coupling import polynomial_curvature, polynomial_rise, polynomial_slope
from tsmc.model.functions import Function
from tsmc.plant import mujoco_compat

__all__ = ["ActiveLayout", "Equality", "JointLayout", "active_layout", "constraint_rows",
           "resolve_equality"]

_OBJ = mujoco.mjtObj
_EQ = mujoco.mjtEq
_SUPPORTED_EQUALITIES = {
    int(_EQ.mjEQ_CONNECT): "connect",
    int(_EQ.mjEQ_WELD): "weld",
    int(_EQ.mjEQ_JOINT): "joint",
}
_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass(frozen=True)
class Equality:
    """One active-able equality constraint, as resolved from the model."""

    index: int
    kind: str  # "connect" | "weld" | "joint"
    name: str
    rows: int
    body: tuple[int, int]  # connect/weld: bodies of object 1 and 2
    site: tuple[int, int]  # connect/weld with site semantic, else (-1, -1)
    dof: tuple[int, int]  # joint: dof addresses of joint 1 and 2 (-1 if none)
    qpos: tuple[int, int]  # joint: qpos addresses of joint 1 and 2 (-1 if none)
    function: Function | None = None  # joint: the recorded exact F, else None (polycoef)


class JointLayout:
    """The joint-equality rows of one set of active equalities, as plain numbers: per row
    ``(row, q₁ address, q₁⁰, q₁ DoF, q₂ address, q₂⁰, q₂ DoF, F or None)`` (q₂ address −1
    for a constant). A handful of rows is evaluated faster in Python scalars than in
    numpy."""

    def __init__(self, joints: list[tuple[Equality, int]], qpos0: NDArray[np.float64]) -> None:
        self.eqs = np.array([e.index for e, _ in joints], dtype=np.int64)
        self.items = tuple(
            (row, int(e.qpos[0]), float(qpos0[e.qpos[0]]), int(e.dof[0]),
             int(e.qpos[1]) if e.dof[1] >= 0 else -1,
             float(qpos0[e.qpos[1]]) if e.dof[1] >= 0 else 0.0, int(e.dof[1]), e.function)
            for e, row in joints)


ActiveLayout = tuple[tuple[tuple[Equality, int], ...], JointLayout | None, int, tuple[str, ...]]
"""``(connect/weld equalities with their first row, the joint layout or None, number of rows,
row labels)`` of one set of active equalities."""


def resolve_equality(m: mujoco.MjModel, i: int, *, function: Function | None = None
                     ) -> Equality:
    """Equality ``i`` of ``m`` as the plant differentiates it; ``function`` is the recorded
    exact F of a joint equality (:func:`tsmc.model.coupling.coupling_functions`).

    Raises:
        InputError: Another type than ``connect``, ``weld`` or ``joint``, or a ``joint``
            equality on a ball or free joint.
    """
    eq_type = int(m.eq_type[i])
    name = mujoco.mj_id2name(m, _OBJ.mjOBJ_EQUALITY, i) or f"equality{i}"
    if eq_type not in _SUPPORTED_EQUALITIES:
        kind = mujoco.mjtEq(eq_type).name.removeprefix("mjEQ_").lower()
        raise InputError(
            f"equality '{name}' is of type '{kind}', which the controller does not "
            f"support; supported: {', '.join(_SUPPORTED_EQUALITIES.values())}"
        )
    kind = _SUPPORTED_EQUALITIES[eq_type]
    obj = (int(m.eq_obj1id[i]), int(m.eq_obj2id[i]))
    if kind == "joint":
        for j in obj:
            if j >= 0 and int(m.jnt_type[j]) not in _SCALAR_JOINTS:
                raise InputError(
                    f"joint equality '{name}' couples joint "
                    f"'{mujoco.mj_id2name(m, _OBJ.mjOBJ_JOINT, j)}', which is not a "
                    "hinge or slide; valid: hinge, slide"
                )
        dof = tuple(int(m.jnt_dofadr[j]) if j >= 0 else -1 for j in obj)
        qpos = tuple(int(m.jnt_qposadr[j]) if j >= 0 else -1 for j in obj)
        return Equality(i, kind, name, 1, (-1, -1), (-1, -1), dof, qpos, function)
    if int(m.eq_objtype[i]) == int(_OBJ.mjOBJ_SITE):
        site = obj
        body = (int(m.site_bodyid[obj[0]]), int(m.site_bodyid[obj[1]]))
    else:
        site = (-1, -1)
        body = obj
    rows = 3
    if kind == "weld" and float(m.eq_data[i, 10]) != 0.0:
        rows = 6
    return Equality(i, kind, name, rows, body, site, (-1, -1), (-1, -1))


def constraint_rows(
    m: mujoco.MjModel, d: mujoco.MjData, layout: ActiveLayout
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(J_c (c, nv), b (c,), φ (c,))`` of the active equalities at ``d``'s state (Eqs. 9–11;
    the rows of the module docstring)."""
    nv = m.nv
    frames, joints, nc, _ = layout
    J = np.zeros((nc, nv))  # noqa: N806
    b = np.zeros(nc)
    phi = np.zeros(nc)
    if frames:
        qd = d.qvel
        jac_a = np.zeros((3, nv))
        jac_b = np.zeros((3, nv))
        rot_a = np.zeros((3, nv))
        rot_b = np.zeros((3, nv))
    for e, row in frames:
        data = m.eq_data[e.index]
        p = [_anchor(d, e, k, data) for k in (0, 1)]
        phi[row : row + 3] = p[0] - p[1]
        want_rot = e.rows == 6
        mujoco.mj_jac(m, d, jac_a, rot_a if want_rot else None, p[0], e.body[0])
        mujoco.mj_jac(m, d, jac_b, rot_b if want_rot else None, p[1], e.body[1])
        J[row : row + 3] = jac_a - jac_b
        if want_rot:
            J[row + 3 : row + 6] = rot_a - rot_b
        mujoco.mj_jacDot(m, d, jac_a, rot_a if want_rot else None, p[0], e.body[0])
        mujoco.mj_jacDot(m, d, jac_b, rot_b if want_rot else None, p[1], e.body[1])
        b[row : row + 3] = -(jac_a - jac_b) @ qd
        if want_rot:
            b[row + 3 : row + 6] = -(rot_a - rot_b) @ qd
            phi[row + 3 : row + 6] = _weld_rotation_error(m, d, e, data)
    if joints is not None:
        _joint_rows(m, d, joints, J, phi, b)
    return J, b, phi


def active_layout(
    equalities: tuple[Equality, ...], eq_active: NDArray[np.uint8], qpos0: NDArray[np.float64]
) -> ActiveLayout:
    """Rows of the active equalities: ``(connect/weld equalities with their first row,
    the joint layout or None, number of rows, row labels)``."""
    frames: list[tuple[Equality, int]] = []
    joints: list[tuple[Equality, int]] = []
    labels: list[str] = []
    row = 0
    for e in equalities:
        if not eq_active[e.index]:
            continue
        if e.kind == "joint":
            joints.append((e, row))
            labels.append(f"{e.name}:f")
        else:
            frames.append((e, row))
            labels += [f"{e.name}:f{a}" for a in "xyz"]
            if e.rows == 6:
                labels += [f"{e.name}:m{a}" for a in "xyz"]
        row += e.rows
    layout = JointLayout(joints, qpos0) if joints else None
    return tuple(frames), layout, row, tuple(labels)


def _anchor(
    d: mujoco.MjData, e: Equality, k: int, data: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Ground position [m] of the anchor of object k (0 or 1) of a connect or weld."""
    if e.site[k] >= 0:
        return d.site_xpos[e.site[k]].copy()
    # connect: anchor k is data[3k:3k+3]; weld: object 1 uses data[3:6], object 2 data[0:3]
    start = 3 * k if e.kind == "connect" else 3 * (1 - k)
    body = e.body[k]
    return d.xpos[body] + d.xmat[body].reshape(3, 3) @ data[start : start + 3]


def _weld_rotation_error(
    m: mujoco.MjModel, d: mujoco.MjData, e: Equality, data: NDArray[np.float64]
) -> NDArray[np.float64]:
    quats = []
    for k in (0, 1):
        q = np.empty(4)
        if e.site[k] >= 0:
            mujoco.mju_mulQuat(q, d.xquat[e.body[k]], m.site_quat[e.site[k]])
        else:
            q[:] = d.xquat[e.body[k]]
        quats.append(q)
    target = quats[0]
    if e.site[0] < 0:
        target = np.empty(4)
        mujoco.mju_mulQuat(target, quats[0], data[6:10])
    return mujoco_compat.quat_error(target, quats[1])


def _joint_rows(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    layout: JointLayout,
    J: NDArray[np.float64],  # noqa: N803
    phi: NDArray[np.float64],
    b: NDArray[np.float64],
) -> None:
    """Rows of the joint equalities q₁ − q₁⁰ = p(x), x = q₂ − q₂⁰, with p = Σₖ cₖ xᵏ
    (k = 0..4) or the recorded F: φ, J = [1 on q₁, −p′(x) on q₂] and b = −J̇ q̇ = p″(x) q̇₂²
    (the polynomial's p, p′ and p″ from :func:`tsmc.model.coupling.polynomial_rise` and its
    siblings, F's from :meth:`tsmc.model.functions.Function.at`)."""
    q, qd = d.qpos.tolist(), d.qvel.tolist()
    coefficients = m.eq_data[layout.eqs, :5].tolist()
    for (row, first, q1_0, dof, second, q2_0, dof2, function), c in zip(
            layout.items, coefficients, strict=True):
        J[row, dof] = 1.0
        if second < 0:
            phi[row] = q[first] - q1_0 - c[0]
            continue
        x = q[second] - q2_0
        if function is None:
            phi[row] = q[first] - q1_0 - c[0] - polynomial_rise(c, x)
            J[row, dof2] -= polynomial_slope(c, x)
            b[row] = polynomial_curvature(c, x) * qd[dof2] ** 2
            continue
        value, slope, curvature = function.at(x)
        phi[row] = q[first] - q1_0 - value
        J[row, dof2] -= slope
        b[row] = curvature * qd[dof2] ** 2
