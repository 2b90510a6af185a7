"""The plant: the one owner of MuJoCo's ``MjModel``/``MjData`` and of the dynamics quantities.

At a state (q, q̇) the plant provides, dense and consistent with each other,

* M(q), the joint-space inertia matrix, and its Cholesky factor (one factorisation per
  state, reused by every solve);
* f(q, q̇) with M q̈ + f = τ − τ_c (Eq. 8): f = ``qfrc_bias`` (Coriolis, centrifugal and
  gravity) − ``qfrc_passive`` (springs, dampers) − the generalized external load given to
  :meth:`Plant.set_state`;
* the equality-constraint Jacobian J_c (Eq. 10) over every active ``connect``, ``weld`` and
  ``joint`` equality of the model (a joint equality with the recorded exact function of
  :func:`tsmc.model.coupling.coupling_functions`, else its polycoef), the constraint
  acceleration bias b = −J̇_c q̇ (Eq. 11) and the violation φ(q) (Eq. 9);
* poses, Jacobians and J̇q̇ of frames (body points and sites) for tasks.

Constraint rows are built from the model's equality definitions
(:mod:`tsmc.plant.equalities`), not read from MuJoCo's ``efc_J``, so that (i) b, which MuJoCo
does not compute, is the exact derivative of the same rows, (ii) the Lagrange multipliers
have a physical meaning (see :attr:`Plant.constraint_labels`), and (iii) the rows exist even
when MuJoCo's own (soft) equality solver is disabled. Their row space equals MuJoCo's
equality rows of ``efc_J`` (tested).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from tsmc.errors import FileFormatError, InputError, SolverError, checked_array
from tsmc.model.coupling import coupling_functions
from tsmc.plant import mujoco_compat
from tsmc.plant.equalities import (
    ActiveLayout,
    active_layout,
    constraint_rows,
    resolve_equality,
)

__all__ = ["Frame", "Plant"]

_OBJ = mujoco.mjtObj


def _compile_error(path: Path | None, exc: ValueError) -> FileFormatError:
    """MuJoCo's compiler message as one line, with its line number when it gives one."""
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    found = re.search(r"\bline (\d+)", str(exc))
    return FileFormatError(path, "; ".join(lines), line=int(found.group(1)) if found else None)


@dataclass(frozen=True)
class Frame:
    """A frame rigidly attached to a body: a body point, or a site.

    Attributes:
        name: Label for reports (the body or site name, with the point when given).
        body_id: Id of the body the frame moves with.
        site_id: Id of the site, or -1 for a body point.
        point: ``(3,)`` [m] offset of the frame origin in the body frame (body points only;
            zero for sites, whose model offset MuJoCo applies).
    """

    name: str
    body_id: int
    site_id: int
    point: tuple[float, float, float]


class Plant:
    """One owner of a MuJoCo model and data, giving the quantities of Eqs. (8)–(11).

    Call :meth:`set_state` (or :meth:`update` after changing ``data`` directly;
    :meth:`update_kinematics` for poses, Jacobians and :meth:`inverse_dynamics` only) before
    reading any state-dependent quantity; all of them refer to that state until the next
    call. Returned arrays are read-only views of the cache: copy them to modify.

    Args:
        model: The MuJoCo model.
        data: Optional data to own (e.g. the one a simulation steps); a new one by default.

    Raises:
        InputError: ``data`` does not belong to ``model``; or the model has an equality
            constraint of a type the controller cannot differentiate (only ``connect``,
            ``weld`` and ``joint`` are supported), or a ``joint`` equality on a ball or free
            joint; or a malformed exact-coupling record.
    """

    def __init__(self, model: mujoco.MjModel, *, data: mujoco.MjData | None = None) -> None:
        if data is not None and (data.qpos.shape != (model.nq,) or data.qvel.shape
                                 != (model.nv,) or data.eq_active.shape != (model.neq,)):
            raise InputError("the MjData given to Plant was not made for its MjModel")
        self._m = model
        self._d = mujoco.MjData(model) if data is None else data
        functions = coupling_functions(model)
        self._equalities = tuple(resolve_equality(model, i, function=functions.get(i))
                                 for i in range(model.neq))
        self._active_layouts: dict[bytes, ActiveLayout] = {}  # by the eq_active flags
        nv = model.nv
        self._M = np.zeros((nv, nv))
        self._chol = np.zeros((nv, nv))  # lower Cholesky factor L of M = L Lᵀ
        self._jac = np.zeros((6, nv))  # frame Jacobian buffers [angular; linear]
        self._jac_dot = np.zeros((6, nv))
        self._f = np.zeros(nv)
        self._Jc = np.zeros((0, nv))
        self._b = np.zeros(0)
        self._phi = np.zeros(0)
        self._labels: tuple[str, ...] = ()
        self._ready = False  # M, f, J_c, b, φ are those of data's state
        self._kinematic = False  # data's poses and velocities are current

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_xml_string(cls, xml: str) -> Plant:
        """Build a plant from an MJCF string.

        Raises:
            FileFormatError: MuJoCo cannot compile the string.
        """
        try:
            model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as exc:
            raise _compile_error(None, exc) from exc
        return cls(model)

    @classmethod
    def from_path(cls, path: str | Path) -> Plant:
        """Build a plant from an MJCF file.

        Raises:
            FileFormatError: The file is missing or MuJoCo cannot compile it.
        """
        path = Path(path)
        if not path.is_file():
            raise FileFormatError(path, "no such MJCF file")
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as exc:
            raise _compile_error(path, exc) from exc
        return cls(model)

    # ------------------------------------------------------------------ state

    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model."""
        return self._m

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data the plant owns (call :meth:`update` after writing to it)."""
        return self._d

    @property
    def nq(self) -> int:
        """Number of position coordinates."""
        return int(self._m.nq)

    @property
    def nv(self) -> int:
        """Number of DoFs (velocity coordinates) n."""
        return int(self._m.nv)

    def set_state(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        *,
        qfrc_external: ArrayLike | None = None,
    ) -> None:
        """Set (q, q̇) and compute every state-dependent quantity once.

        Args:
            q: ``(nq,)`` generalized positions [m, rad; quaternions for ball/free joints].
            qd: ``(nv,)`` generalized velocities [m/s, rad/s].
            qfrc_external: Optional ``(nv,)`` generalized external load [N, N m] (e.g. from
                :meth:`wrench_to_generalized`); it enters f with a minus sign.

        Raises:
            InputError: An array has the wrong shape or is not finite.
        """
        q = checked_array(q, (self.nq,), "q")
        qd = checked_array(qd, (self.nv,), "qd")
        self._d.qpos[:] = q
        self._d.qvel[:] = qd
        self.update(qfrc_external=qfrc_external)

    def set_velocity(self, qd: ArrayLike) -> None:
        """Set q̇ at the current q (after :meth:`set_state`): as ``set_state(q, qd)`` without
        the position stage (M, its factor and φ stay; f, J_c and b are recomputed).

        Raises:
            InputError: ``qd`` has the wrong shape or is not finite, or no state is set.
        """
        self._need_state()
        self._d.qvel[:] = checked_array(qd, (self.nv,), "qd")
        mujoco.mj_fwdVelocity(self._m, self._d)
        self._set_f(None)
        self._build_constraints()

    def update(self, *, qfrc_external: ArrayLike | None = None) -> None:
        """Recompute every state-dependent quantity from ``data.qpos`` and ``data.qvel``.

        Runs ``mj_fwdPosition`` and ``mj_fwdVelocity`` once, then builds M and its
        Cholesky factor, f, J_c, b and φ.

        Args:
            qfrc_external: Optional ``(nv,)`` generalized external load [N, N m].

        Raises:
            SolverError: M is not positive definite (a massless subtree).
        """
        m, d = self._m, self._d
        ext = None if qfrc_external is None else checked_array(qfrc_external, (self.nv,), "qfrc")
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        mujoco_compat.full_inertia(m, d, self._M)
        chol, info = lapack.dpotrf(self._M, lower=1, clean=1)
        if info != 0:
            raise SolverError(
                f"the inertia matrix M is not positive definite (leading minor {info}): "
                "every moving body needs mass and inertia"
            )
        self._chol = chol
        self._set_f(ext)
        self._build_constraints()
        self._ready = self._kinematic = True

    def set_external_load(self, qfrc_external: ArrayLike) -> None:
        """Replace the external load in f at the current state (after :meth:`set_state`,
        :meth:`set_velocity` or :meth:`update`): f = qfrc_bias − qfrc_passive −
        ``qfrc_external``, as :meth:`update` with that load builds it; M, its factor,
        J_c, b and φ do not depend on the load and stay.

        Raises:
            InputError: ``qfrc_external`` is not ``(nv,)`` and finite, or no state is set.
        """
        self._need_state()
        self._set_f(checked_array(qfrc_external, (self.nv,), "qfrc"))

    def _set_f(self, ext: NDArray[np.float64] | None) -> None:
        """f = qfrc_bias − qfrc_passive (− ``ext``) from ``data``'s velocity stage."""
        self._f = self._d.qfrc_bias - self._d.qfrc_passive
        if ext is not None:
            self._f -= ext

    def update_kinematics(self) -> None:
        """Run MuJoCo's position and velocity stages (``mj_fwdPosition``,
        ``mj_fwdVelocity``) on ``data.qpos`` and ``data.qvel`` and nothing more.

        Frame poses and Jacobians, :meth:`wrench_to_generalized`, :meth:`inverse_dynamics`
        and the actuator lengths, moments and velocities of ``data`` then refer to that
        state; M, f, J_c, b and φ are not built (reading them raises until :meth:`update`
        or :meth:`set_state`).
        """
        mujoco.mj_fwdPosition(self._m, self._d)
        mujoco.mj_fwdVelocity(self._m, self._d)
        self._ready, self._kinematic = False, True

    def inverse_dynamics(self, qdd: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(nv,)`` [N, N m] M(q) q̈ + f(q, q̇) at the current state (Eq. 8 with no external
        load): MuJoCo's sparse M times q̈ (``mj_mulM``) plus ``qfrc_bias − qfrc_passive``.

        Args:
            qdd: ``(nv,)`` C-contiguous generalized accelerations [m/s², rad/s²].
        """
        self._need_kinematics()
        out = np.empty(self.nv)
        mujoco.mj_mulM(self._m, self._d, out, qdd)
        out += self._d.qfrc_bias
        out -= self._d.qfrc_passive
        return out

    def _need_state(self) -> None:
        if not self._ready:
            raise InputError("the plant has no state yet: call Plant.set_state(q, qd) first"
                             + (" (update_kinematics builds no M, f or constraint rows)"
                                if self._kinematic else ""))

    def _need_kinematics(self) -> None:
        if not self._kinematic:
            raise InputError("the plant has no state yet: call Plant.set_state(q, qd) first")

    @staticmethod
    def _readonly(arr: NDArray[np.float64]) -> NDArray[np.float64]:
        view = arr.view()
        view.flags.writeable = False
        return view

    @property
    def q(self) -> NDArray[np.float64]:
        """``(nq,)`` current generalized positions (a copy)."""
        return self._d.qpos.copy()

    @property
    def qd(self) -> NDArray[np.float64]:
        """``(nv,)`` current generalized velocities (a copy)."""
        return self._d.qvel.copy()

    @property
    def M(self) -> NDArray[np.float64]:  # noqa: N802 - the paper's symbol
        """``(nv, nv)`` joint-space inertia matrix M(q) (Eq. 8)."""
        self._need_state()
        return self._readonly(self._M)

    @property
    def M_cholesky(self) -> tuple[NDArray[np.float64], bool]:  # noqa: N802
        """Cholesky factor of M as ``scipy.linalg.cho_factor`` returns it: ``(L, True)``.

        L is lower triangular (upper triangle zero) with M = L Lᵀ; it can be passed to
        ``scipy.linalg.cho_solve``.
        """
        self._need_state()
        return (self._readonly(self._chol), True)

    @property
    def f(self) -> NDArray[np.float64]:
        """``(nv,)`` [N, N m] generalized forces f with M q̈ + f = τ − τ_c (Eq. 8)."""
        self._need_state()
        return self._readonly(self._f)

    def solve_M(self, rhs: ArrayLike) -> NDArray[np.float64]:  # noqa: N802
        """M⁻¹ rhs through the cached Cholesky factor.

        Args:
            rhs: ``(nv,)`` or ``(nv, k)``.

        Returns:
            Same shape as ``rhs``.
        """
        self._need_state()
        rhs = np.asarray(rhs, dtype=np.float64)
        x, _ = lapack.dpotrs(self._chol, rhs.reshape(rhs.shape[0], -1), lower=1)
        return x.reshape(rhs.shape)

    # ------------------------------------------------------------------ constraints

    @property
    def nc(self) -> int:
        """Number of constraint rows c (0 before the first state)."""
        return int(self._Jc.shape[0])

    @property
    def J_c(self) -> NDArray[np.float64]:  # noqa: N802
        """``(c, nv)`` constraint Jacobian of the active equalities (Eq. 10)."""
        self._need_state()
        return self._readonly(self._Jc)

    @property
    def b(self) -> NDArray[np.float64]:
        """``(c,)`` constraint acceleration bias b = J_c q̈ = −J̇_c q̇ (Eq. 11)."""
        self._need_state()
        return self._readonly(self._b)

    @property
    def phi(self) -> NDArray[np.float64]:
        """``(c,)`` constraint violation φ(q) [m, rad] (Eq. 9); zero on the manifold."""
        self._need_state()
        return self._readonly(self._phi)

    @property
    def constraint_labels(self) -> tuple[str, ...]:
        """One label per constraint row, ``'<equality>:<component>'``.

        Components: ``fx fy fz`` (connect, weld position rows; λ is a force [N] in the ground
        frame), ``mx my mz`` (weld orientation rows; λ is a torque [N m]), ``f`` (joint
        equality; λ is a generalized force).
        """
        self._need_state()
        return self._labels

    def _build_constraints(self) -> None:
        active_key = self._d.eq_active.tobytes()
        layout = self._active_layouts.get(active_key)
        if layout is None:
            layout = self._active_layouts[active_key] = active_layout(
                self._equalities, self._d.eq_active, self._m.qpos0)
        self._Jc, self._b, self._phi = constraint_rows(self._m, self._d, layout)
        self._labels = layout[3]

    # ------------------------------------------------------------------ names and frames

    def body_id(self, name: str) -> int:
        """Id of a body. Raises :class:`~tsmc.errors.UnknownNameError` listing the bodies."""
        return mujoco_compat.object_id(self._m, _OBJ.mjOBJ_BODY, name)

    def site_id(self, name: str) -> int:
        """Id of a site. Raises :class:`~tsmc.errors.UnknownNameError` listing the sites."""
        return mujoco_compat.object_id(self._m, _OBJ.mjOBJ_SITE, name)

    def joint_id(self, name: str) -> int:
        """Id of a joint. Raises :class:`~tsmc.errors.UnknownNameError` listing the joints."""
        return mujoco_compat.object_id(self._m, _OBJ.mjOBJ_JOINT, name)

    def frame(
        self,
        *,
        body: str | None = None,
        site: str | None = None,
        point: ArrayLike | None = None,
    ) -> Frame:
        """Resolve a frame: a site, or a point [m] in a body's frame (its origin by default).

        Raises:
            InputError: Not exactly one of ``body`` and ``site`` given, or a point with a site.
            UnknownNameError: No such body or site.
        """
        if (body is None) == (site is None):
            raise InputError("give exactly one of body= and site= for a frame")
        if site is not None:
            if point is not None:
                raise InputError(f"site '{site}': a point offset is only valid with body=")
            sid = self.site_id(site)
            return Frame(site, int(self._m.site_bodyid[sid]), sid, (0.0, 0.0, 0.0))
        assert body is not None
        offset = np.zeros(3) if point is None else np.asarray(point, dtype=np.float64)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InputError(f"body '{body}': point must be 3 finite numbers, got {point!r}")
        name = body if point is None else f"{body}@{offset.tolist()}"
        return Frame(name, self.body_id(body), -1, (offset[0], offset[1], offset[2]))

    def frame_position(self, frame: Frame) -> NDArray[np.float64]:
        """``(3,)`` [m] ground position of the frame origin."""
        self._need_kinematics()
        return self._frame_origin(frame).copy()

    def _frame_origin(self, frame: Frame) -> NDArray[np.float64]:
        """Ground position of the frame origin; a view of MuJoCo's data when possible."""
        d = self._d
        if frame.site_id >= 0:
            return d.site_xpos[frame.site_id]
        if frame.point == (0.0, 0.0, 0.0):
            return d.xpos[frame.body_id]
        return d.xpos[frame.body_id] + d.xmat[frame.body_id].reshape(3, 3) @ frame.point

    def frame_quat(self, frame: Frame) -> NDArray[np.float64]:
        """``(4,)`` wxyz orientation of the frame in the ground frame."""
        self._need_kinematics()
        d = self._d
        quat = np.empty(4)
        if frame.site_id >= 0:
            mujoco.mju_mat2Quat(quat, d.site_xmat[frame.site_id])
        else:
            quat[:] = d.xquat[frame.body_id]
        return quat

    def frame_jacobian_and_bias(
        self, frame: Frame
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Frame Jacobian and its J̇ q̇ in one pass (see :meth:`frame_jacobian`).

        Returns:
            ``(J (6, nv), J̇ q̇ (6,))``, rows [angular; linear] [rad/s², m/s²]; ``J`` is a
            new array.
        """
        self._need_kinematics()
        m, d = self._m, self._d
        point = self._frame_origin(frame)
        jac, jac_dot = self._jac, self._jac_dot
        mujoco.mj_jac(m, d, jac[3:], jac[:3], point, frame.body_id)
        mujoco.mj_jacDot(m, d, jac_dot[3:], jac_dot[:3], point, frame.body_id)
        return jac.copy(), np.dot(jac_dot, d.qvel)

    def site_position_jacobians(
        self, sites: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Translational Jacobians of several sites and their J̇ q̇, stacked.

        Args:
            sites: ``(n,)`` site ids.

        Returns:
            ``(J (3n, nv), J̇ q̇ (3n,))``: rows 3i..3i+2 map q̇ to the velocity of site i
            [m/s] and give its J̇ q̇ [m/s²]; new arrays.
        """
        self._need_kinematics()
        m, d = self._m, self._d
        n = len(sites)
        jac, jac_dot = np.empty((3 * n, self.nv)), np.empty((3 * n, self.nv))
        points = d.site_xpos[sites]
        bodies = m.site_bodyid[sites]
        for r in range(n):
            rows = slice(3 * r, 3 * r + 3)
            mujoco.mj_jac(m, d, jac[rows], None, points[r], int(bodies[r]))
            mujoco.mj_jacDot(m, d, jac_dot[rows], None, points[r], int(bodies[r]))
        return jac, jac_dot @ d.qvel

    def frame_jacobian(self, frame: Frame) -> NDArray[np.float64]:
        """``(6, nv)`` frame Jacobian [angular; linear] in the ground frame.

        Rows 0–2 map q̇ to the angular velocity ω [rad/s], rows 3–5 to the velocity of the
        frame origin [m/s] (the paper's spatial order).
        """
        self._need_kinematics()
        jac = self._jac
        mujoco.mj_jac(self._m, self._d, jac[3:], jac[:3], self._frame_origin(frame),
                      frame.body_id)
        return jac.copy()

    def frame_jacobian_dot_qd(self, frame: Frame) -> NDArray[np.float64]:
        """``(6,)`` J̇ q̇ of :meth:`frame_jacobian` [rad/s², m/s²] (``mj_jacDot``).

        The acceleration of the frame is J q̈ + J̇ q̇ (Eq. 22); a task's bias is −J̇ q̇.
        """
        self._need_kinematics()
        jac_dot = self._jac_dot
        mujoco.mj_jacDot(self._m, self._d, jac_dot[3:], jac_dot[:3],
                         self._frame_origin(frame), frame.body_id)
        return np.dot(jac_dot, self._d.qvel)

    def joint_addresses(self, joint_id: int) -> tuple[int, int]:
        """``(qpos address, dof address)`` of a joint."""
        return int(self._m.jnt_qposadr[joint_id]), int(self._m.jnt_dofadr[joint_id])

    def wrench_to_generalized(
        self,
        body_id: int,
        *,
        force: ArrayLike,
        torque: ArrayLike,
        point: ArrayLike,
    ) -> NDArray[np.float64]:
        """Generalized force of a wrench on a body (``mj_applyFT``), for ``qfrc_external``.

        Args:
            body_id: The body the wrench acts on.
            force: ``(3,)`` [N] in the ground frame.
            torque: ``(3,)`` [N m] in the ground frame.
            point: ``(3,)`` [m] ground point where the force acts.

        Returns:
            ``(nv,)`` [N, N m] with the current kinematics.
        """
        self._need_kinematics()
        out = np.zeros(self.nv)
        mujoco.mj_applyFT(
            self._m,
            self._d,
            np.asarray(force, dtype=np.float64),
            np.asarray(torque, dtype=np.float64),
            np.asarray(point, dtype=np.float64),
            body_id,
            out,
        )
        return out
