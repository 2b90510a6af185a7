"""Optimisation inverse kinematics: per-frame weighted marker least squares.

For every frame the solver minimises

    E(u) = Σ_i w_i ‖p_i(q(u)) − m_i‖² + Σ_j ω_j (θ_j(q(u)) − θ̄_j)²

over the independent coordinates ``u`` (OpenSim's coordinates that no joint equality
sets), where ``p_i`` are model marker sites, ``m_i`` the measured markers (missing ones
drop out of that frame), and ``θ_j`` coordinates with targets ``θ̄_j`` (the setup's
coordinate tasks). This is the objective of OpenSim's IK tool.

**Constraints exactly.** Joint (polycoef) equalities are eliminated: ``q(u)`` sets every
dependent joint from its driver, and the chain rule goes through the coupling matrix
``G = ∂q̇/∂u̇``, so the marker Jacobian is ``J_p G`` (both from one
:class:`tsmc.osim.assemble.Coupling`, resolved once per problem). Closed
loops (``connect``/``weld`` equalities) cannot be eliminated: each step solves the
linearised problem subject to ``J_c G Δu = −φ`` (KKT system), and every accepted iterate
is projected back onto φ(q) = 0 by minimum-norm Gauss–Newton steps. Joint limits of
independent coordinates (``jnt_limited``) are enforced by an active set: coordinates
that a step would push through a limit are fixed at it and the step is solved again for
the others.

**Method.** Levenberg–Marquardt on ``(JᵀJ + S + λ I) Δu = −Jᵀr`` with the analytic
Jacobian; a step is kept when it lowers E (λ shrinks), otherwise λ grows and the step is
solved again. A frame ends when the largest component of the next step is below
``tolerance`` (that step is then taken without evaluating the kinematics: close to the
minimum the iteration converges superlinearly, so the result is much closer to the minimum
than ``tolerance``; the reported cost is the Gauss–Newton model's ``‖r + J Δu‖²``) or E stops
decreasing (relative change below ``1e-12``). Each frame starts from the previous frame's
last *evaluated* iterate with its r and J (:class:`Linearisation`): J does not depend on the
targets and r changes by ``√w (m − m')``, so the first step of a frame needs no evaluation
(the set of present markers must be the same; otherwise it evaluates there).

``S`` approximates the second-order term ``Σ rₖ ∇²rₖ`` that Gauss–Newton drops. Real
markers leave residuals of centimetres (soft tissue, model mismatch), and without ``S``
Gauss–Newton converges only linearly (the error shrinks by a constant factor per
iteration). ``S`` is the structured secant update of NL2SOL (Dennis, Gay and
Welsch 1981): with the step ``s``, ``y = g₊ − g`` (gradients ``g = Jᵀr``) and
``y# = (J₊ − J)ᵀ r₊``, ``S`` is first sized by ``min(1, |sᵀy#| / |sᵀSs|)`` and then gets
the symmetric rank-two correction that makes ``S s = y#``. It starts at zero for the
first frame and is carried from frame to frame, so later frames start with the curvature
learnt on earlier ones. Every step is still accepted only if it lowers E, so an indefinite
``S`` costs at most a larger λ.

**Kinematics.** The problem owns a private ``MjData`` and calls only ``mj_kinematics``
and ``mj_comPos`` (no inertia, no constraint solver), the two stages r and J depend on.
The marker Jacobians of all sites come from MuJoCo's
own formula, ``J_p[:, k] = cdof_lin[k] + cdof_ang[k] × (p − c_root)`` for the DoFs ``k``
that move the site's body (the same quantity ``mj_jacSite`` returns; tested against it and
against finite differences), evaluated once per body and then per site as a (3, 6) block
(:meth:`OptIkProblem._evaluate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve, lapack

from tsmc.errors import InputError, SolverError
from tsmc.osim.assemble import Coupling, coordinate_scale, default_qpos, joint_equalities
from tsmc.plant import Plant, _mujoco

__all__ = [
    "CoordinateTerm",
    "FrameSolution",
    "Linearisation",
    "OptIkConfig",
    "OptIkProblem",
    "OptIkResult",
    "build_problem",
    "constraint_violation",
    "solve_frame",
    "solve_trajectory",
]

_LOOP_EQUALITIES = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD))
_RELATIVE_DECREASE = 1e-12
_PROJECTION_TOLERANCE = 1e-10
_PROJECTION_ITERATIONS = 30
# −[o]× in the row-major (3, 6) block T of OptIkProblem._evaluate: slots, axes of o, signs
_SKEW_SLOTS = np.array([1, 2, 6, 8, 12, 13])
_SKEW_AXES = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGNS = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


@dataclass(frozen=True)
class OptIkConfig:
    """Settings of the per-frame solve.

    Attributes:
        tolerance: A frame has converged when the next step has ``max |Δu| <`` this [rad or
            m]; that step is taken without an evaluation (:func:`solve_frame`).
        max_iterations: Iterations per frame (warm-started frames).
        first_iterations: Iterations for the first frame (started from the default pose).
        damping: Initial Levenberg–Marquardt λ, relative to the largest diagonal of JᵀJ.
        limits: Enforce the joint limits of independent coordinates.
    """

    tolerance: float = 1e-4
    max_iterations: int = 50
    first_iterations: int = 500
    damping: float = 1e-8
    limits: bool = True

    def __post_init__(self) -> None:
        if not self.tolerance > 0.0 or self.max_iterations < 1 or self.first_iterations < 1:
            raise InputError(
                "optimisation IK: tolerance must be > 0 and the iteration limits >= 1, got "
                f"tolerance={self.tolerance}, max_iterations={self.max_iterations}, "
                f"first_iterations={self.first_iterations}"
            )
        if not self.damping >= 0.0:
            raise InputError(f"optimisation IK: damping must be >= 0, got {self.damping}")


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


@dataclass(frozen=True, eq=False)
class Linearisation:
    """An evaluated configuration: r and ∂r/∂u there, reusable for other marker targets.

    The Jacobian does not depend on the targets and ``r`` changes by ``√w (m − m')`` when
    the targets move from ``m`` to ``m'``, so a frame can start from the previous frame's
    last evaluation without a kinematics evaluation (:func:`solve_frame`).

    Attributes:
        qpos: ``(nq,)`` assembled (and projected) configuration.
        present: ``(K,)`` markers with data in the targets the residual was evaluated for.
        targets: ``(K', 3)`` [m] those targets (present markers).
        residual: ``(3 K' + C,)`` r at ``qpos`` (:meth:`OptIkProblem.residual`).
        jacobian: ``(3 K' + C, n)`` ∂r/∂u at ``qpos``.
        loops: ``(φ (c,), J_c G (c, n))`` at ``qpos`` (:meth:`OptIkProblem.loop_constraints`).
        constraint_violation: ``max |φ|`` at ``qpos`` [m, rad].
    """

    qpos: NDArray[np.float64]
    present: NDArray[np.bool_]
    targets: NDArray[np.float64]
    residual: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    loops: tuple[NDArray[np.float64], NDArray[np.float64]]
    constraint_violation: float


@dataclass(frozen=True, eq=False)
class FrameSolution:
    """The solution of one frame.

    Attributes:
        qpos: ``(nq,)`` assembled configuration.
        cost: E at ``qpos`` [m², weighted]; when the last step was taken without an
            evaluation (:func:`solve_frame`), the Gauss–Newton model's ``‖r + J Δu‖²``.
        iterations: Iterations taken (each solves for one step).
        converged: Whether the step tolerance (or a stalled decrease) was reached.
        constraint_violation: ``max |φ|`` of the loop equalities [m, rad] (0 without loops).
        secant: ``(n, n)`` the second-order term ``S`` at the end (:func:`solve_frame`), to
            start the next frame with.
        linearisation: The last evaluated iterate, to start the next frame from.
    """

    qpos: NDArray[np.float64]
    cost: float
    iterations: int
    converged: bool
    constraint_violation: float
    secant: NDArray[np.float64] | None = None
    linearisation: Linearisation | None = None


class _FrameTerms(NamedTuple):
    """One frame's prepared targets (:meth:`OptIkProblem._frame_terms`)."""

    ids: NDArray[np.int64]  # (K',) site ids of the present markers
    root: NDArray[np.int64]  # (K',) their root bodies
    body: NDArray[np.int64]  # (K',) their rows of the body mask
    sw: NDArray[np.float64]  # (K', 1) √w
    targets: NDArray[np.float64]  # (K', 3) [m]
    T: NDArray[np.float64]  # (K', 3, 6) work array
    present: NDArray[np.bool_]  # (K,)


@dataclass(frozen=True, eq=False)
class OptIkResult:
    """Optimisation IK over a trajectory.

    Attributes:
        qpos: ``(T, nq)`` assembled configurations.
        cost: ``(T,)`` objective per frame.
        iterations: ``(T,)`` iterations per frame.
        converged: ``(T,)`` per-frame convergence flags.
        constraint_violation_max: Largest ``|φ|`` over every frame and every equality
            (joint equalities included) [m, rad].
    """

    qpos: NDArray[np.float64]
    cost: NDArray[np.float64]
    iterations: NDArray[np.int64]
    converged: NDArray[np.bool_]
    constraint_violation_max: float


class OptIkProblem:
    """The inspectable least-squares problem: residuals, Jacobian and limits (build step).

    Built by :func:`build_problem`; :func:`solve_frame` and :func:`solve_trajectory` solve
    it. Call :meth:`residual` to evaluate the problem at a configuration.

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
        self._last_terms: _FrameTerms | None = None  # reused while the same markers are present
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

    def _frame_terms(self, targets: NDArray[np.float64]) -> _FrameTerms:
        """What :meth:`_evaluate` needs for one frame's targets (K, 3), computed once.

        ``T`` (K', 3, 6) holds ``√w [−[o]×, I]`` per present marker (see
        :meth:`_evaluate`); its identity block is set here, the rest per evaluation.
        """
        present = ~np.isnan(targets).any(axis=1)
        last = self._last_terms
        if last is not None and np.array_equal(last.present, present):  # same markers
            return last._replace(targets=targets[present])
        sw = np.sqrt(self.marker_weights[present])[:, None]
        T = np.zeros((sw.size, 3, 6))
        T[:, [0, 1, 2], [3, 4, 5]] = sw
        self._last_terms = _FrameTerms(self.site_ids[present], self._root[present],
                                       self._site_body[present], sw, targets[present], T,
                                       present)
        return self._last_terms

    def _evaluate(
        self, qpos: NDArray[np.float64], terms: _FrameTerms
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
        return self._evaluate(qpos, self._frame_terms(targets))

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
    ids = np.array([_mujoco.object_id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites])
    for term in coordinate_terms:
        jid = _mujoco.object_id(model, mujoco.mjtObj.mjOBJ_JOINT, term.joint)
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


def _limited_step(
    problem: OptIkProblem,
    H: NDArray[np.float64],
    g: NDArray[np.float64],
    u: NDArray[np.float64] | None,
    C: NDArray[np.float64],
    phi: NDArray[np.float64],
    limits: bool,
) -> NDArray[np.float64]:
    """Minimise ``½ Δᵀ H Δ + gᵀ Δ`` (s.t. ``C Δ = −φ``) within the limits (active set).

    Coordinates that the unconstrained step pushes through a limit are held at that limit
    and the step is solved again for the others, until no free coordinate crosses one.
    ``u`` (n,) are the current coordinate values (``None`` when no coordinate is limited).
    """
    n = problem.n
    if not C.shape[0]:
        du, info = lapack.dposv(H, -g)[1:]
        if info == 0 and (not limits or not problem.limited or (
            np.all(u + du >= problem.lower) and np.all(u + du <= problem.upper)
        )):
            return du
    if u is None:  # no limits: the values do not matter
        u = np.zeros(n)
    fixed = np.zeros(n, dtype=bool)
    held = np.zeros(n)
    du = np.zeros(n)
    for _ in range(n + 1):
        free = ~fixed
        du = np.where(fixed, held, 0.0)
        if np.any(free):
            Hf = H[np.ix_(free, free)]
            gf = g[free] + H[np.ix_(free, fixed)] @ held[fixed]
            if C.shape[0]:
                Cf = C[:, free]
                rhs_phi = phi + C[:, fixed] @ held[fixed]
                m = C.shape[0]
                kkt = np.block([[Hf, Cf.T], [Cf, np.zeros((m, m))]])
                sol = np.linalg.lstsq(kkt, np.concatenate([-gf, -rhs_phi]), rcond=None)[0]
                du[free] = sol[: Hf.shape[0]]
            else:
                try:
                    du[free] = cho_solve(cho_factor(Hf), -gf)
                except np.linalg.LinAlgError:
                    du[free] = np.linalg.lstsq(Hf, -gf, rcond=None)[0]
        if not limits:
            return du
        new = u + du
        crossing = free & ((new < problem.lower) | (new > problem.upper))
        if not np.any(crossing):
            return du
        held[crossing] = np.clip(new, problem.lower, problem.upper)[crossing] - u[crossing]
        fixed |= crossing
    return du


def solve_frame(
    problem: OptIkProblem,
    targets: ArrayLike,
    qpos_start: ArrayLike | Linearisation,
    *,
    max_iterations: int | None = None,
    config: OptIkConfig = OptIkConfig(),
    secant: NDArray[np.float64] | None = None,
) -> FrameSolution:
    """Solve one frame from ``qpos_start``.

    Method (:mod:`tsmc.solvers.ik_opt`): Levenberg–Marquardt on
    ``(JᵀJ + S + λ I) Δu = −Jᵀr``, the structured secant ``S`` updated after every accepted
    step, and the last step (``max |Δu| < tolerance``) taken without an evaluation.

    Args:
        problem: From :func:`build_problem`.
        targets: ``(K, 3)`` [m] marker positions (NaN rows are left out).
        qpos_start: ``(nq,)`` start configuration (assembled and, with loops, projected
            first; coordinates outside their limits are moved onto them), or the
            :class:`Linearisation` of an evaluated configuration (e.g. the previous frame's
            :attr:`FrameSolution.linearisation`): the solve starts there with its r and J
            moved to these targets, without evaluating the kinematics (evaluated again when
            other markers are present).
        max_iterations: Iteration limit (default ``config.max_iterations``).
        config: Solver settings.
        secant: ``(n, n)`` start of the second-order term ``S`` (default zero: plain
            Levenberg–Marquardt at the first iteration), e.g. the previous frame's.

    Returns:
        The frame's solution.

    Raises:
        SolverError: The residual is not finite (a diverged step).
    """
    iterations = config.max_iterations if max_iterations is None else max_iterations
    targets = np.asarray(targets, dtype=np.float64)
    terms = problem._frame_terms(targets)
    start = qpos_start if isinstance(qpos_start, Linearisation) else None
    if start is not None and np.array_equal(start.present, terms.present):
        qpos, violation, (phi, C) = start.qpos, start.constraint_violation, start.loops
        r = start.residual.copy()
        r[: terms.targets.size] += (terms.sw * (start.targets - terms.targets)).ravel()
        J = start.jacobian
    else:
        qpos = start.qpos if start is not None else problem.assemble(
            np.asarray(qpos_start, dtype=np.float64))
        if config.limits:
            u = problem.coordinates(qpos)
            clipped = np.clip(u, problem.lower, problem.upper)
            if np.any(clipped != u):
                qpos = problem.step(qpos, clipped - u)
        qpos, violation = problem.project(qpos)
        r, J = problem._evaluate(qpos, terms)
        phi, C = problem.loop_constraints(qpos)
    evaluated = (qpos, r, J, (phi, C), violation)
    cost = float(r @ r)
    lam = -1.0
    converged = False
    done = 0
    n = problem.n
    diagonal = np.diag_indices(n)
    u = problem.coordinates(qpos) if problem.limited else None
    S = np.zeros((n, n)) if secant is None else secant.copy()  # updated in place
    g = J.T @ r
    for done in range(1, iterations + 1):  # noqa: B007 - the count is returned
        H = J.T @ J
        H += S
        if lam < 0.0:
            lam = config.damping * max(float(H[diagonal].max(initial=0.0)), 1e-12)
        accepted = False
        for _ in range(30):
            A = H.copy()
            A[diagonal] += lam
            du = _limited_step(problem, A, g, u, C, phi, config.limits)
            step_size = float(np.abs(du).max(initial=0.0))
            if step_size < config.tolerance:
                break
            trial, trial_violation = problem.project(problem.step(qpos, du))
            r_new, J_new = problem._evaluate(trial, terms)
            new_cost = float(r_new @ r_new)
            if not math.isfinite(new_cost):
                raise SolverError("optimisation IK: the marker residual is not finite")
            if new_cost <= cost:
                accepted = True
                break
            lam = max(lam * 10.0, 1e-12)
        if not accepted:
            if step_size < config.tolerance:
                converged = True
                if step_size > 0.0:  # the last step, taken without evaluating
                    predicted = r + J @ du
                    qpos, violation = problem.project(problem.step(qpos, du))
                    cost = float(predicted @ predicted)
            else:  # 30 rejections: E no longer decreases along the steps
                converged = step_size < config.tolerance * 10.0
            break
        decrease = cost - new_cost
        g_new = J_new.T @ r_new
        y = g_new - g
        y_sharp = g_new - J.T @ r_new  # (J₊ − J)ᵀ r₊
        ys = float(y @ du)
        if ys > 1e-300:
            Ss = S @ du
            sSs = float(du @ Ss)
            if sSs != 0.0:  # NL2SOL's sizing: shrink S when it overestimates the curvature
                shrink = min(1.0, abs(float(du @ y_sharp)) / abs(sSs))
                S *= shrink
                Ss *= shrink
            # S + (v yᵀ + y vᵀ) / ys − (v·s) y yᵀ / ys², written as S + w yᵀ + y wᵀ
            v = y_sharp - Ss
            w = v / ys - (0.5 * float(v @ du) / ys**2) * y
            outer = w[:, None] * y
            S += outer
            S += outer.T
        g = g_new
        qpos, r, J, violation = trial, r_new, J_new, trial_violation
        cost = new_cost
        lam *= 0.3
        if problem.has_loops:
            phi, C = problem.loop_constraints(qpos)
        evaluated = (qpos, r, J, (phi, C), violation)
        if decrease <= _RELATIVE_DECREASE * max(cost, 1e-30):
            converged = True
            break
        if problem.limited:
            u = problem.coordinates(qpos)
    last = Linearisation(evaluated[0], terms.present, terms.targets, *evaluated[1:])
    return FrameSolution(qpos, cost, done, converged, violation, S, last)


def solve_trajectory(
    problem: OptIkProblem,
    targets: ArrayLike,
    *,
    qpos_start: ArrayLike | None = None,
    config: OptIkConfig = OptIkConfig(),
    progress=None,  # noqa: ANN001 - callable(done: int, total: int) or None
) -> OptIkResult:
    """Solve every frame, each started from the previous frame's last evaluated iterate.

    Args:
        problem: From :func:`build_problem`.
        targets: ``(T, K, 3)`` [m] marker positions (NaN: missing).
        qpos_start: Start of the first frame (default:
            :func:`tsmc.osim.assemble.default_qpos`).
        config: Solver settings.
        progress: Optional ``progress(done, total)`` called after each frame.

    Returns:
        The per-frame configurations and solver statistics.

    Raises:
        InputError: ``targets`` has the wrong shape, or a frame has no marker at all.
        SolverError: A frame diverged.
    """
    targets = np.asarray(targets, dtype=np.float64)
    K = problem.site_ids.size
    if targets.ndim != 3 or targets.shape[1:] != (K, 3):
        raise InputError(f"marker targets must have shape (T, {K}, 3), got {targets.shape}")
    T = targets.shape[0]
    present = np.all(np.isfinite(targets), axis=2) & (problem.marker_weights > 0.0)
    empty = np.flatnonzero(~np.any(present, axis=1))
    if empty.size:
        raise InputError(f"frame {int(empty[0])} has no weighted marker with data")
    start: ArrayLike | Linearisation = (
        default_qpos(problem.model) if qpos_start is None else np.asarray(qpos_start, float)
    )
    qpos = np.empty((T, problem.model.nq))
    cost = np.empty(T)
    iterations = np.empty(T, dtype=np.int64)
    converged = np.empty(T, dtype=bool)
    secant = None
    for k in range(T):
        limit = config.first_iterations if k == 0 else config.max_iterations
        sol = solve_frame(problem, targets[k], start, max_iterations=limit, config=config,
                          secant=secant)
        start, secant = sol.linearisation, sol.secant
        qpos[k], cost[k], iterations[k], converged[k] = (
            sol.qpos, sol.cost, sol.iterations, sol.converged,
        )
        if progress is not None:
            progress(k + 1, T)
    return OptIkResult(qpos, cost, iterations, converged, constraint_violation(problem, qpos))


def constraint_violation(problem: OptIkProblem, qpos: NDArray[np.float64]) -> float:
    """Largest ``|φ|`` over the frames ``qpos`` (T, nq) and every active equality.

    Joint equalities: ``|q₁ − q₁(q₂)|``, the change :meth:`OptIkProblem.assemble` would make
    (φ of the joint rows, Eq. 9); loops: φ of the ``connect``/``weld`` rows.
    """
    worst = 0.0
    for q in qpos:
        worst = max(worst, float(np.max(np.abs(problem.assemble(q) - q), initial=0.0)))
        if problem.has_loops:
            phi, _ = problem.loop_constraints(q)
            worst = max(worst, float(np.max(np.abs(phi), initial=0.0)))
    return worst
