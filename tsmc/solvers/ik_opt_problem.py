"""The optimisation IK problem: weighted marker and coordinate residuals and their Jacobian.

The objective of one frame is

    E(u) = Σ_i w_i ‖p_i(q(u)) − m_i‖² + Σ_j ω_j (θ_j(q(u)) − θ̄_j)²

over the independent coordinates ``u`` (OpenSim's coordinates that no joint equality
sets), where ``p_i`` are model marker sites, ``m_i`` the measured markers (missing ones
drop out of that frame), and ``θ_j`` coordinates with targets ``θ̄_j`` (the setup's
coordinate tasks). This is the objective of OpenSim's IK tool; :class:`OptIkProblem` gives
``E = ‖r‖²`` as a residual ``r`` with its Jacobian ``∂r/∂u``, and
:func:`tsmc.solvers.ik_opt.solve_frame` minimises it.

**Constraints.** Joint (polycoef) equalities are eliminated: ``q(u)`` sets every
dependent joint from its driver, and the chain rule goes through the coupling matrix
``G = ∂q̇/∂u̇``, so the marker Jacobian is ``J_p G`` (both from one
:class:`tsmc.model.coupling.Coupling`, resolved once per problem). Closed loops
(``connect``/``weld`` equalities) cannot be eliminated: the problem gives their violation φ
and ``J_c G`` (:meth:`OptIkProblem.loop_constraints`) and projects a configuration back
onto φ(q) = 0 by minimum-norm Gauss–Newton steps (:meth:`OptIkProblem.project`). The
limits of independent coordinates (``jnt_limited``) are :attr:`OptIkProblem.lower` and
:attr:`OptIkProblem.upper`.


**Kinematics.** The problem owns a private ``MjData`` and calls only ``mj_kinematics``
and ``mj_comPos`` (no inertia, no constraint solver), the two stages r and J depend on.
The marker Jacobians of all sites come from MuJoCo's
own formula, ``J_p[:, k] = cdof_lin[k] + cdof_ang[k] × (p − c_root)`` for the DoFs ``k``
that move the site's body (the same quantity ``mj_jacSite`` returns; tested against it and
against finite differences), evaluated once per body and then per site as a (3, 6) block
(:meth:`OptIkProblem.evaluate`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.errors import InputError
from tsmc.model.coupling import Coupling, coordinate_scale, joint_equalities
from tsmc.plant import Plant, mujoco_compat

__all__ = ["CoordinateTerm", "FrameTerms", "OptIkProblem", "build_problem"]

_LOOP_EQUALITIES = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD))
_PROJECTION_TOLERANCE = 1e-10
_PROJECTION_ITERATIONS = 30
# −[o]× in the row-major (3, 6) block T of OptIkProblem.evaluate: slots, axes of o, signs
_SKEW_SLOTS = np.array([1, 2, 6, 8, 12, 13])
_SKEW_AXES = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGNS = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


@dataclass(frozen=True)
class CoordinateTerm:
    """A weighted coordinate term ``ω (θ − θ̄)²`` of the objective.

    Attributes:
        joint: Joint name (an OpenSim coordinate; its value is ``qpos / coordinate_scale``).
        weight: ``ω`` ≥ 0 [1 / rad² or 1 / m², as OpenSim].
        target: ``θ̄`` [rad or m].
    """

    joint: str
    weight: float
    target: float


class FrameTerms(NamedTuple):
    """One frame's prepared targets (:meth:`OptIkProblem.frame_terms`)."""

    ids: NDArray[np.int64]  # (K',) site ids of the present markers
    root: NDArray[np.int64]  # (K',) their root bodies
    body: NDArray[np.int64]  # (K',) their rows of the body mask
    sw: NDArray[np.float64]  # (K', 1) √w
    targets: NDArray[np.float64]  # (K', 3) [m]
    T: NDArray[np.float64]  # (K', 3, 6) work array
    present: NDArray[np.bool_]  # (K,)


class OptIkProblem:
    """The inspectable least-squares problem: residuals, Jacobian and limits (build step).

    Built by :func:`build_problem`; :func:`tsmc.solvers.ik_opt.solve_frame` and
    :func:`tsmc.solvers.ik_opt.solve_trajectory` solve it. Call :meth:`residual` to evaluate
    the problem at a configuration.

    Attributes:
        model: The MuJoCo model.
        site_ids: ``(K,)`` marker site ids.
        marker_weights: ``(K,)`` ``w_i`` ≥ 0.
        coordinate_terms: The coordinate terms.
        independent: ``(n,)`` DoF indices of the independent coordinates (columns of G).
        lower, upper: ``(n,)`` limits of the independent coordinates [rad or m] (±inf
            when not limited).
        has_loops: Whether the model has active ``connect``/``weld`` equalities.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site_ids: NDArray[np.int64],
        marker_weights: NDArray[np.float64],
        coordinate_terms: tuple[CoordinateTerm, ...],
    ) -> None:
        self.model = model
        self.site_ids = site_ids
        self.marker_weights = marker_weights
        self.coordinate_terms = coordinate_terms
        self._data = mujoco.MjData(model)
        # views of the data's arrays, taken once (each attribute access makes a new view)
        self._qpos_view = self._data.qpos
        self._site_xpos = self._data.site_xpos
        self._subtree_com = self._data.subtree_com
        self._cdof = self._data.cdof
        self._coupling = Coupling(model)
        self.independent = self._coupling.independent
        self._coupled = bool(joint_equalities(model))  # else G is constant
        self._G = self._coupling.matrix(model.qpos0)
        self._independent_adr = model.jnt_qposadr[model.dof_jntid[self.independent]]
        self._step_buffer = np.zeros(model.nv)
        n = self.independent.size
        self.lower = np.full(n, -np.inf)
        self.upper = np.full(n, np.inf)
        for col, dof in enumerate(self.independent):
            jid = int(model.dof_jntid[dof])
            scalar = int(model.jnt_type[jid]) in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            )
            if scalar and model.jnt_limited[jid]:
                bounds = model.jnt_range[jid] / self._coupling.scale[col]
                self.lower[col], self.upper[col] = np.sort(bounds)
        self.limited = bool(np.any(np.isfinite(self.lower)) or np.any(np.isfinite(self.upper)))
        # DoFs that move each site's body: ancestor mask (B, nv) of the B distinct bodies
        bodies = model.site_bodyid[site_ids]
        distinct, self._site_body = np.unique(bodies, return_inverse=True)
        self._body_mask = np.zeros((distinct.size, model.nv))
        for k, body in enumerate(distinct):
            b = int(body)
            while b > 0:
                start, count = int(model.body_dofadr[b]), int(model.body_dofnum[b])
                self._body_mask[k, start : start + count] = 1.0
                b = int(model.body_parentid[b])
        self._mask = self._body_mask[self._site_body]  # (K, nv)
        self._last_terms: FrameTerms | None = None  # reused while the same markers are present
        self._body_mask_3 = np.ascontiguousarray(self._body_mask[:, None, :])  # (B, 1, nv)
        self._masked_cdof = np.empty((distinct.size, 6, model.nv))
        self._cdof_t = self._cdof.T  # (6, nv) view
        self._root = model.body_rootid[bodies]
        # coordinate rows √ω (q[adr] / scale − θ̄): qpos addresses, DoFs, 1 / scale, √ω, θ̄
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, t.joint)
                  for t in coordinate_terms]
        self._coord_adr = np.array([model.jnt_qposadr[j] for j in joints], dtype=np.int64)
        self._coord_dof = np.array([model.jnt_dofadr[j] for j in joints], dtype=np.int64)
        self._coord_inv_scale = np.array(
            [1.0 / coordinate_scale(model, t.joint) for t in coordinate_terms])
        self._coord_sw = np.sqrt([float(t.weight) for t in coordinate_terms])
        self._coord_target = np.array([float(t.target) for t in coordinate_terms])
        self._coord_gain = (self._coord_sw * self._coord_inv_scale)[:, None]
        self.has_loops = any(
            int(model.eq_type[e]) in _LOOP_EQUALITIES and model.eq_active0[e]
            for e in range(model.neq)
        )
        self._plant = Plant(model) if self.has_loops else None
        self._no_loop = (np.zeros(0), np.zeros((0, self.n)))
        self._loop_rows = None
        if self._plant is not None:
            self._plant.set_state(model.qpos0, np.zeros(model.nv))
            labels = self._plant.constraint_labels
            self._loop_rows = np.array(
                [i for i, label in enumerate(labels) if not label.endswith(":f")], dtype=int
            )

    @property
    def data(self) -> mujoco.MjData:
        """The problem's own ``MjData`` (kinematics of the last evaluated configuration)."""
        return self._data

    @property
    def n(self) -> int:
        """Number of independent coordinates."""
        return int(self.independent.size)

    def coordinates(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """Independent coordinate values ``u`` (n,) of ``qpos`` (scalar joints only)."""
        qpos = np.asarray(qpos, dtype=np.float64)
        return qpos[self._independent_adr] / self._coupling.scale

    def difference(
        self, qpos_a: NDArray[np.float64], qpos_b: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Independent step ``Δu`` (n,) from ``qpos_a`` to ``qpos_b`` (``mj_differentiatePos``)."""
        dv = np.empty(self.model.nv)
        mujoco.mj_differentiatePos(self.model, dv, 1.0, qpos_a, qpos_b)
        return dv[self.independent] / self._coupling.scale

    def assemble(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """``qpos`` (nq,) with every joint-equality-dependent joint recomputed."""
        return self._coupling.complete(qpos)

    def step(self, qpos: NDArray[np.float64], du: NDArray[np.float64]) -> NDArray[np.float64]:
        """The configuration reached from ``qpos`` by the independent step ``du`` (n,)."""
        dv = self._step_buffer  # zero but for the independent DoFs
        dv[self.independent] = self._coupling.scale * du
        out = qpos.copy()
        mujoco.mj_integratePos(self.model, out, dv, 1.0)
        return self._coupling.complete(out)

    def kinematics(self, qpos: NDArray[np.float64]) -> None:
        """Run forward kinematics (``mj_kinematics``, ``mj_comPos``) at ``qpos``."""
        self._qpos_view[:] = qpos
        mujoco.mj_kinematics(self.model, self._data)
        mujoco.mj_comPos(self.model, self._data)

    def site_positions(self, qpos: ArrayLike) -> NDArray[np.float64]:
        """``(K, 3)`` [m] ground positions of the marker sites at ``qpos``."""
        self.kinematics(np.asarray(qpos, dtype=np.float64))
        return self._data.site_xpos[self.site_ids].copy()

    def site_jacobians(self) -> NDArray[np.float64]:
        """``(K, 3, nv)`` translational Jacobians of the sites at the last kinematics.

        ``J[:, :, k] = cdof_lin[k] + cdof_ang[k] × (p − c_root)`` on the DoFs ``k`` that
        move the site's body, zero elsewhere (``c_root`` is the subtree centre of mass of
        the body's root, where MuJoCo's ``cdof`` are expressed).
        """
        d = self._data
        offset = d.site_xpos[self.site_ids] - d.subtree_com[self._root]  # (K, 3)
        ang, lin = d.cdof[:, :3], d.cdof[:, 3:]
        cross = np.cross(ang[None, :, :], offset[:, None, :])  # (K, nv, 3)
        jac = (lin[None, :, :] + cross) * self._mask[:, :, None]
        return jac.transpose(0, 2, 1)

    def frame_terms(self, targets: NDArray[np.float64]) -> FrameTerms:
        """What :meth:`evaluate` needs for one frame's targets (K, 3), computed once.

        ``T`` (K', 3, 6) holds ``√w [−[o]×, I]`` per present marker (see
        :meth:`evaluate`); its identity block is set here, the rest per evaluation.
        """
        present = ~np.isnan(targets).any(axis=1)
        last = self._last_terms
        if last is not None and np.array_equal(last.present, present):  # same markers
            return last._replace(targets=targets[present])
        sw = np.sqrt(self.marker_weights[present])[:, None]
        T = np.zeros((sw.size, 3, 6))
        T[:, [0, 1, 2], [3, 4, 5]] = sw
        self._last_terms = FrameTerms(self.site_ids[present], self._root[present],
                                       self._site_body[present], sw, targets[present], T,
                                       present)
        return self._last_terms

    def evaluate(
        self, qpos: NDArray[np.float64], terms: FrameTerms
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """r and ∂r/∂u at ``qpos`` (see :meth:`residual`) for prepared frame terms.

        A marker row block is ``√w (lin + ang × o) G`` over the DoFs that move the site's
        body (``o = p − c_root``), i.e. ``T X_b`` with ``T = √w [−[o]×, I]`` (3, 6) and
        ``X_b = (cdofᵀ ∘ mask_b) G`` (6, n) computed once per body: two batched products
        instead of per-DoF cross products.
        """
        ids, root, body, sw, targets, T, _ = terms
        self.kinematics(qpos)
        G = self._coupling.matrix(qpos) if self._coupled else self._G
        p = self._site_xpos[ids]
        r_markers = (sw * (p - targets)).ravel()
        o = sw * (p - self._subtree_com[root])
        T.reshape(-1, 18)[:, _SKEW_SLOTS] = o[:, _SKEW_AXES] * _SKEW_SIGNS
        np.multiply(self._cdof_t, self._body_mask_3, out=self._masked_cdof)  # (B, 6, nv)
        X = (self._masked_cdof.reshape(-1, self.model.nv) @ G).reshape(-1, 6, self.n)
        J_markers = (T @ X[body]).reshape(-1, self.n)
        if not self._coord_adr.size:
            return r_markers, J_markers
        r_coord = self._coord_sw * (qpos[self._coord_adr] * self._coord_inv_scale
                                    - self._coord_target)
        return (np.concatenate([r_markers, r_coord]),
                np.concatenate([J_markers, self._coord_gain * G[self._coord_dof]]))

    def residual(
        self, qpos: ArrayLike, targets: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Weighted residual r and its Jacobian ∂r/∂u at ``qpos``, E = ‖r‖².

        Args:
            qpos: ``(nq,)`` assembled configuration.
            targets: ``(K, 3)`` [m] marker positions; rows with NaN are left out.

        Returns:
            ``(r (3 K' + C,), J (3 K' + C, n))`` with K' present markers and C coordinate
            terms: rows ``√w_i (p_i − m_i)`` then ``√ω_j (θ_j − θ̄_j)``.
        """
        qpos = np.asarray(qpos, dtype=np.float64)
        targets = np.asarray(targets, dtype=np.float64)
        return self.evaluate(qpos, self.frame_terms(targets))

    def loop_constraints(
        self, qpos: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Loop violation φ (c,) [m, rad] and ``J_c G`` (c, n); empty without loops."""
        if self._plant is None:
            return self._no_loop
        self._plant.set_state(qpos, np.zeros(self.model.nv))
        rows = self._loop_rows
        G = self._coupling.matrix(qpos)
        return self._plant.phi[rows].copy(), self._plant.J_c[rows] @ G

    def project(self, qpos: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """Project ``qpos`` onto the loop constraints (minimum-norm Gauss–Newton).

        Returns:
            ``(qpos, max |φ|)`` after the projection.
        """
        if self._plant is None:
            return qpos, 0.0
        for _ in range(_PROJECTION_ITERATIONS):
            phi, C = self.loop_constraints(qpos)
            violation = float(np.max(np.abs(phi), initial=0.0))
            if violation < _PROJECTION_TOLERANCE:
                return qpos, violation
            du = -np.linalg.lstsq(C, phi, rcond=None)[0]
            qpos = self.step(qpos, du)
        phi, _ = self.loop_constraints(qpos)
        return qpos, float(np.max(np.abs(phi), initial=0.0))


def build_problem(
    model: mujoco.MjModel,
    *,
    sites: Sequence[str],
    weights: ArrayLike,
    coordinate_terms: Sequence[CoordinateTerm] = (),
) -> OptIkProblem:
    """Build the optimisation IK problem.

    Args:
        model: The MuJoCo model (markers are sites).
        sites: K marker site names, in the column order of the targets.
        weights: ``(K,)`` marker weights ≥ 0.
        coordinate_terms: Coordinate terms (joints must exist).

    Raises:
        InputError: No sites, weights of the wrong shape or negative, a coordinate term on
            a joint that is not a hinge or slide.
        UnknownNameError: A site or joint that is not in the model.
    """
    if not sites:
        raise InputError("optimisation IK needs at least one marker site")
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (len(sites),) or not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise InputError(
            f"marker weights must be {len(sites)} finite numbers >= 0, got shape {w.shape}"
        )
    ids = np.array([mujoco_compat.object_id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites])
    for term in coordinate_terms:
        jid = mujoco_compat.object_id(model, mujoco.mjtObj.mjOBJ_JOINT, term.joint)
        if int(model.jnt_type[jid]) not in (
            int(mujoco.mjtJoint.mjJNT_HINGE),
            int(mujoco.mjtJoint.mjJNT_SLIDE),
        ):
            raise InputError(f"coordinate term '{term.joint}': the joint is not a hinge or slide")
        if not (np.isfinite(term.weight) and term.weight >= 0.0 and np.isfinite(term.target)):
            raise InputError(
                f"coordinate term '{term.joint}': weight must be >= 0 and target finite"
            )
    return OptIkProblem(model, ids.astype(np.int64), w, tuple(coordinate_terms))
