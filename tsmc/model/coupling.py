"""Dependent coordinates: joints set by joint equalities, evaluated and differentiated.

A MuJoCo joint equality reads ``y - y0 = P(x - x0)`` with ``P(x) = Σ_k c_k x^k`` (k = 0…4),
``y`` the value of ``joint1``, ``x`` that of ``joint2`` (absent: ``y = y0 + c_0``) and
``y0``, ``x0`` their ``qpos0``. When the model records the exact function F of the
equality's first joint (the custom numeric ``tsmc_coupling_<joint1>``,
:data:`tsmc.model.keys.COUPLING_PREFIX`, which the converter writes for every joint that
is a nonlinear OpenSim function of a coordinate), tsmc uses ``y - y0 = F(x - x0)`` instead,
and ``P`` (MuJoCo's quartic fit of F) only serves MuJoCo's own solver:
:func:`coupling_functions` reads those records. Evaluating the equalities in dependency
order sets every dependent joint exactly, without stepping; differentiating them gives the
coupling matrix ``G = ∂q/∂q_ind`` that reduces the tree mass matrix to the independent
coordinates (``Gᵀ M G``). :func:`polynomial_rise`, :func:`polynomial_slope` and
:func:`polynomial_curvature` are the one evaluation of ``P``, ``P′`` and ``P″`` (Horner
form), shared with the constraint rows of :class:`tsmc.plant.Plant`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.model.functions import Function, function_from_record
from tsmc.model.keys import COUPLING_PREFIX, DEFAULT_KEYFRAME, SCALE_PREFIX

_X = TypeVar("_X", float, NDArray[np.float64])


def polynomial_rise(c: Sequence[float], x: _X) -> _X:
    """``P(x) − c_0 = x (c_1 + x (c_2 + x (c_3 + x c_4)))`` of a joint equality.

    Args:
        c: The coefficients ``c_0…c_4`` (``eq_data[:5]``).
        x: ``x − x0`` of the driving joint [rad or m]; a float or an array.
    """
    return x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))


def polynomial_slope(c: Sequence[float], x: _X) -> _X:
    """``P′(x) = c_1 + x (2 c_2 + x (3 c_3 + 4 x c_4))``, as :func:`polynomial_rise`."""
    return c[1] + x * (2 * c[2] + x * (3 * c[3] + x * 4 * c[4]))


def polynomial_curvature(c: Sequence[float], x: _X) -> _X:
    """``P″(x) = 2 c_2 + x (6 c_3 + 12 x c_4)``, as :func:`polynomial_rise`."""
    return 2 * c[2] + x * (6 * c[3] + x * 12 * c[4])


@dataclass(frozen=True)
class JointEquality:
    """An active joint equality: ``joint1 = poly(joint2)`` (``joint2 = -1``: constant), or
    ``joint1 = function(joint2)`` when the model records the exact function (offsets as in
    the module docstring).

    Attributes:
        joint1: The joint the equality sets.
        joint2: The joint it is a function of (-1: a constant).
        coefficients: ``(5,)`` ``c_0…c_4`` of ``polycoef``.
        function: The recorded exact function F, or ``None`` (``P`` of ``polycoef``).
    """

    joint1: int
    joint2: int
    coefficients: NDArray[np.float64]
    function: Function | None = None

    def derivatives(self, x: _X) -> tuple[_X, _X, _X]:
        """``(y − y0, dy/dx, d²y/dx²)`` at ``x = q₂ − x0`` (a float or an array): of the
        recorded F, else ``c_0 + P``, ``P′``, ``P″`` (0 for a constant equality)."""
        if self.function is not None:
            return self.function.at(x) if isinstance(x, float) else self.function.derivatives(x)
        c = self.coefficients.tolist()
        if self.joint2 < 0:
            return c[0] + 0.0 * x, 0.0 * x, 0.0 * x
        return c[0] + polynomial_rise(c, x), polynomial_slope(c, x), polynomial_curvature(c, x)


def coupling_functions(model: mujoco.MjModel) -> dict[int, Function]:
    """``{equality index: F}`` of the joint equalities whose first joint has a recorded
    exact function (custom numeric ``tsmc_coupling_<joint1>``, module docstring).

    Raises:
        InputError: A record that names no joint set by a joint equality with a second
            joint, or a malformed record
            (:func:`tsmc.model.functions.function_from_record`).
    """
    found: dict[int, Function] = {}
    for i in range(model.nnumeric):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, i) or ""
        if not name.startswith(COUPLING_PREFIX):
            continue
        where = f"custom numeric '{name}'"
        start, size = int(model.numeric_adr[i]), int(model.numeric_size[i])
        function = _decoded(tuple(model.numeric_data[start : start + size].tolist()), where)
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                  name.removeprefix(COUPLING_PREFIX))
        equalities = [e for e in range(model.neq) if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
                      and joint >= 0 and int(model.eq_obj1id[e]) == joint]
        if not equalities or any(model.eq_obj2id[e] < 0 for e in equalities):
            raise InputError(f"{where} records the function of joint "
                             f"'{name.removeprefix(COUPLING_PREFIX)}', which no joint equality "
                             "sets from a second joint")
        found.update(dict.fromkeys(equalities, function))
    return found


@functools.lru_cache(maxsize=256)
def _decoded(record: tuple[float, ...], where: str) -> Function:
    """:func:`function_from_record`, once per record (models are read many times)."""
    return function_from_record(record, where=where)


def joint_equalities(model: mujoco.MjModel) -> tuple[JointEquality, ...]:
    """Active joint equalities in dependency order (drivers before the joints they set),
    with their recorded exact functions (:func:`coupling_functions`).

    Raises:
        InputError: A joint set by two equalities, a cycle of equalities, or a bad record.
    """
    functions = coupling_functions(model)
    found: dict[int, JointEquality] = {}
    for eq in range(model.neq):
        if model.eq_type[eq] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[eq]:
            continue
        j1 = int(model.eq_obj1id[eq])
        if j1 in found:
            raise InputError(f"joint '{_joint_name(model, j1)}' is set by two equalities")
        found[j1] = JointEquality(j1, int(model.eq_obj2id[eq]), model.eq_data[eq, :5].copy(),
                                  functions.get(eq))
    ordered: list[JointEquality] = []
    done: set[int] = set()
    while len(ordered) < len(found):
        ready = [
            e
            for j, e in found.items()
            if j not in done and (e.joint2 < 0 or e.joint2 not in found or e.joint2 in done)
        ]
        if not ready:
            names = ", ".join(_joint_name(model, j) for j in found if j not in done)
            raise InputError(f"joint equalities form a cycle through: {names}")
        for e in ready:
            ordered.append(e)
            done.add(e.joint1)
    return tuple(ordered)


def _joint_name(model: mujoco.MjModel, jid: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jid) or f"#{jid}"


class Coupling:
    """The joint equalities of ``model`` resolved once, for repeated evaluation.

    ``complete(qpos)`` evaluates every equality in dependency order (``q(u)``) and
    ``matrix(qpos)`` differentiates them (``G = ∂q̇/∂q̇_ind``). Code that evaluates
    ``q(u)`` or ``G`` many times (a solver's iterations, a projection) builds one
    ``Coupling``, so the equalities, DoFs and names are resolved once;
    :func:`complete_qpos` and :func:`coupling_matrix` build one per call. The equalities,
    ``qpos0`` and the scales are read at construction.

    ``G`` is the constraint null-space basis of :func:`tsmc.plant.reduction.null_basis`
    (Z with J_c Z = 0 and Z[ind] = I) in closed form, G = Z diag(a), for models whose
    constraints are all joint equalities: batched over poses and without a plant, which
    the optimisation IK and the path analysis need.

    Attributes:
        model: The model.
        independent: ``(n_ind,)`` DoF indices of the independent coordinates (columns of
            ``G``), as :func:`independent_dofs`.
        scale: ``(n_ind,)`` ``a`` of each independent coordinate (its joint holds
            ``a · q``, :func:`coordinate_scale`).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        equalities = joint_equalities(model)
        self.independent = _independent(model, equalities)
        self.scale = np.array(
            [
                coordinate_scale(model, _joint_name(model, int(model.dof_jntid[dof])))
                for dof in self.independent
            ],
            dtype=np.float64,
        )
        # (qpos adr, dof of joint1; qpos adr, dof of joint2 or -1; c_0…c_4; F or None)
        self._rows: list[tuple[int, int, int, int, list[float], Function | None]] = []
        for e in equalities:
            c = [float(v) for v in e.coefficients]
            a2 = -1 if e.joint2 < 0 else int(model.jnt_qposadr[e.joint2])
            d2 = -1 if e.joint2 < 0 else int(model.jnt_dofadr[e.joint2])
            self._rows.append((int(model.jnt_qposadr[e.joint1]), int(model.jnt_dofadr[e.joint1]),
                               a2, d2, c, e.function))
        self._qpos0: list[float] = model.qpos0.tolist()
        self._G_base = np.zeros((model.nv, self.independent.size))
        self._G_base[self.independent, np.arange(self.independent.size)] = self.scale

    def complete(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """``qpos`` (…, nq) with every joint set by a joint equality recomputed from it.

        ``y = y0 + (c_0 + polynomial_rise(c, x))``, or ``y = y0 + F(x)`` with a recorded
        function, with ``x = q_2 − x0`` (the module docstring), drivers first; a batch (one
        configuration per row) at once.
        Returns a new array.
        """
        out = np.array(qpos, dtype=np.float64, copy=True)
        if out.ndim == 1:  # one configuration: Python floats are the fastest scalars
            q = out.tolist()
            self._evaluate(q)
            return np.array(q)
        self._evaluate(np.moveaxis(out, -1, 0))  # q[adr]: the batch's (…,) view
        return out

    def _evaluate(self, q: list[float] | NDArray[np.float64]) -> None:
        """Set the dependent entries of ``q`` (nq, …) in place, drivers first."""
        q0 = self._qpos0
        for a1, _, a2, _, c, function in self._rows:
            if a2 < 0:
                q[a1] = q0[a1] + c[0]
                continue
            x = q[a2] - q0[a2]
            if function is None:
                q[a1] = q0[a1] + (c[0] + polynomial_rise(c, x))
            elif isinstance(x, float):
                q[a1] = q0[a1] + function.at(x)[0]
            else:
                q[a1] = q0[a1] + function(x)

    def matrix(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """``G = ∂q̇/∂q̇_ind`` (…, nv, n_ind) at ``qpos`` (…, nq); see :func:`coupling_matrix`.

        A dependent row is ``dy/dx = P′(x)`` (:func:`polynomial_slope`), or ``F′(x)`` with a
        recorded function, times its driver's row, drivers first.
        """
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.ndim == 1:
            G = self._G_base.copy()
            rows, q = G, qpos.tolist()
        else:
            G = np.array(np.broadcast_to(self._G_base, (*qpos.shape[:-1], *self._G_base.shape)))
            rows, q = np.moveaxis(G, (-2, -1), (0, 1)), np.moveaxis(qpos, -1, 0)  # views
        q0 = self._qpos0
        for _, d1, a2, d2, c, function in self._rows:
            if a2 < 0:  # a constant: its row stays zero
                continue
            x = q[a2] - q0[a2]
            if function is None:
                slope = polynomial_slope(c, x)
            elif isinstance(x, float):
                slope = function.at(x)[1]
            else:
                slope = function.derivatives(x)[1]
            rows[d1] = slope * rows[d2]
        return G

    def accelerations(self, qpos: ArrayLike, qvel: ArrayLike, qacc: ArrayLike
                      ) -> NDArray[np.float64]:
        """``qacc`` (…, nv) with every joint set by a joint equality recomputed from it.

        Differentiating ``y = y0 + P(x)`` twice in time gives ``ÿ = P′(x) ẍ + P″(x) ẋ²``
        (:func:`polynomial_slope`, :func:`polynomial_curvature`, or ``F′``, ``F″`` with a
        recorded function; a constant's ÿ = 0), evaluated drivers first, so the result
        satisfies the equality rows ``J_c q̈ = b`` of :class:`tsmc.plant.Plant`.

        Args:
            qpos: ``(…, nq)`` completed poses (:meth:`complete`) [rad, m].
            qvel: ``(…, nv)`` speeds that satisfy the equalities (``G q̇_ind``).
            qacc: ``(…, nv)`` accelerations; the dependent entries are overwritten.

        Returns:
            A new array, the shape of ``qacc`` [rad/s², m/s²].
        """
        out = np.array(qacc, dtype=np.float64, copy=True)
        q = np.moveaxis(np.asarray(qpos, dtype=np.float64), -1, 0)
        v = np.moveaxis(np.asarray(qvel, dtype=np.float64), -1, 0)
        a = np.moveaxis(out, -1, 0)  # a view: a[d] is the batch's (…,) of DoF d
        q0 = self._qpos0
        for _, d1, a2, d2, c, function in self._rows:
            if a2 < 0:
                a[d1] = 0.0
                continue
            x = q[a2] - q0[a2]
            if function is None:
                slope, curvature = polynomial_slope(c, x), polynomial_curvature(c, x)
            else:
                _, slope, curvature = function.derivatives(x)
            a[d1] = slope * a[d2] + curvature * v[d2] ** 2
        return out


def complete_qpos(model: mujoco.MjModel, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
    """``qpos`` (nq,) with every joint set by a joint equality recomputed from it.

    A batch ``(T, nq)`` (one configuration per row) is completed row by row, vectorised.
    Repeated calls on one model: :class:`Coupling`.
    """
    return Coupling(model).complete(qpos)


def independent_dofs(model: mujoco.MjModel) -> NDArray[np.int64]:
    """DOF indices of joints not set by any joint equality, in DOF order."""
    return _independent(model, joint_equalities(model))


def _independent(model: mujoco.MjModel,
                 equalities: tuple[JointEquality, ...]) -> NDArray[np.int64]:
    dependent = {e.joint1 for e in equalities}
    return np.array(
        [d for d in range(model.nv) if int(model.dof_jntid[d]) not in dependent], dtype=np.int64
    )


def coupling_matrix(model: mujoco.MjModel, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
    """``G = ∂q̇/∂q̇_ind`` (nv, n_ind) at ``qpos``, columns as :func:`independent_dofs`.

    The independent velocities are those of the OpenSim coordinates: a joint holding
    ``a · q`` (see :func:`coordinate_scale`) has ``a`` in its column. Dependent joints must
    be hinges or slides (as the converter makes them). For a batch ``qpos`` (T, nq) the
    result is (T, nv, n_ind), one ``G`` per row. Repeated calls on one model:
    :class:`Coupling`.
    """
    return Coupling(model).matrix(qpos)


def coordinate_scale(model: mujoco.MjModel, coordinate: str) -> float:
    """``a`` where the joint named ``coordinate`` holds ``a · q`` (1 when not recorded)."""
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, SCALE_PREFIX + coordinate)
    if nid < 0:
        return 1.0
    return float(model.numeric_data[model.numeric_adr[nid]])


def default_qpos(model: mujoco.MjModel) -> NDArray[np.float64]:
    """The default pose (nq,): the keyframe :data:`DEFAULT_KEYFRAME` if any, else ``qpos0``.

    Converted models hold OpenSim's default coordinate values in that keyframe. Returns a
    new array.
    """
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, DEFAULT_KEYFRAME)
    return np.array(model.key_qpos[key] if key >= 0 else model.qpos0, dtype=np.float64)


def qpos_from_coordinates(
    model: mujoco.MjModel, coordinates: Mapping[str, float]
) -> NDArray[np.float64]:
    """Assembled ``qpos`` (nq,) from OpenSim coordinate values (rad, m).

    Coordinates not given keep ``qpos0``; joints set by equalities are then recomputed, so
    values given for dependent coordinates are overwritten.

    Raises:
        UnknownNameError: A name that is not a joint of ``model``.
    """
    qpos = model.qpos0.copy()
    for name, value in coordinates.items():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            valid = [_joint_name(model, j) for j in range(model.njnt)]
            raise UnknownNameError("coordinate", name, valid, where="model")
        qpos[model.jnt_qposadr[jid]] = coordinate_scale(model, name) * value
    return complete_qpos(model, qpos)


def driving_joint(model: mujoco.MjModel, joint: str) -> str:
    """The independent joint that moves the hinge or slide ``joint``: ``joint`` itself when
    no joint equality sets it, else the joint its chain of equalities ends at (a joint set
    to a constant ends the chain at itself)."""
    ties = {e.joint1: e.joint2 for e in joint_equalities(model) if e.joint2 >= 0}
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    seen = set()
    while jid in ties and jid not in seen:
        seen.add(jid)
        jid = ties[jid]
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jid) or joint
