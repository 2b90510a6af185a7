"""Constraint projections of the equations of motion (section II-C, Eqs. 13–20).

The constrained equations of motion M q̈ + f + J_cᵀ λ = τ, J_c q̈ = b (Eqs. 13–14) are
projected into the constraint null space by one of three models:

* ``'none'`` (unconstrained): N_c = I, b_c = 0, the constraints are ignored.
* ``'A'`` (De Sapio, Eqs. 15–16): Λ_c = (J_c M⁻¹ J_cᵀ)⁺ (:func:`constraint_inertia`),
  J̄_cᵀ = Λ_c J_c M⁻¹, N_cᵀ = I − J_cᵀ J̄_cᵀ, b_c = −J_cᵀ Λ_c b, and M q̈ + N_cᵀ f + b_c = N_cᵀ τ;
  λ = J̄_cᵀ (τ − f) − Λ_c b.
* ``'B'`` (Aghili, Eqs. 17–20): N'_c = I − J_c⁺ J_c (orthogonal), M' = M + N'_c M − (N'_c M)ᵀ,
  f⊥ = N'_c f, b'_c = −M J_c⁺ b, and M' q̈ + f⊥ + b'_c = N'_c τ;
  τ_c = τ∥ − f∥ − μ (τ⊥ − f⊥ − b'_c) with μ = (I − N'_c) M M'⁻¹, λ = (J_c⁺)ᵀ τ_c.

:func:`project` returns a :class:`ConstraintProjection` holding the chosen model's M, N_cᵀ,
b_c and f⊥ (the quantities the task equations of :mod:`tsmc.control.priority` use) together
with a factorisation of its M for solves.

Pseudo-inverses (:func:`pinv`) discard singular values below ``rtol`` times the largest one:
redundant constraint sets (e.g. two ``connect`` points on one hinge axis give 6 rows of rank
5) make J_c and J_c M⁻¹ J_cᵀ rank deficient. General matrices go through an SVD; positive
semi-definite ones through Cholesky (full rank), pivoted Cholesky (a clear-cut low rank) or
else an eigen-decomposition.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from tsmc.errors import InputError, SolverError, UnknownNameError
from tsmc.plant.plant import Plant

__all__ = [
    "PINV_RTOL",
    "ConstraintModel",
    "ConstraintProjection",
    "constraint_inertia",
    "pinv",
    "pivoted_cholesky_pinv",
    "project",
]

PINV_RTOL = 1e-9
"""Default relative tolerance of the SVD pseudo-inverses: singular values below
``PINV_RTOL * σ_max`` are treated as zero."""


def pinv(
    a: NDArray[np.float64],
    *,
    rtol: float = PINV_RTOL,
    scale: float = 0.0,
    hermitian: bool = False,
) -> tuple[NDArray[np.float64], int]:
    """Moore–Penrose pseudo-inverse with a relative cut-off, and the rank it used.

    Singular values ``<= rtol * max(σ_max, scale)`` are treated as zero. ``scale`` gives the
    magnitude the matrix would have without projection, so that a matrix that is zero up to
    round-off (e.g. a task in an exhausted null space) gets rank 0 instead of inverting noise.

    Args:
        a: ``(m, n)`` matrix.
        rtol: Relative tolerance.
        scale: Reference magnitude (same units as ``a``); 0 makes the cut-off relative to
            σ_max alone.
        hermitian: ``a`` is symmetric positive semi-definite (up to round-off): use its
            eigen-decomposition, which is cheaper; eigenvalues below the cut-off,
            including round-off negatives, are treated as zero.

    Returns:
        ``(a⁺ (n, m), rank)``; zeros and rank 0 when ``a`` is empty or zero.
    """
    m, n = a.shape
    if m == 0 or n == 0:
        return np.zeros((n, m)), 0
    if hermitian:
        # LAPACK reads the lower triangle only, which also discards round-off asymmetry.
        # Fast path: with a = L Lᵀ, every eigenvalue is ≥ 1/‖a⁻¹‖_F and ≤ ‖a‖_F, so when
        # 1/‖a⁻¹‖_F clears the cut-off computed from ‖a‖_F all are kept and a⁺ = a⁻¹.
        chol, info = lapack.dpotrf(a, lower=1, clean=1)
        if info == 0:
            inv, info = lapack.dpotri(chol, lower=1)  # lower triangle of a⁻¹
            if info == 0:
                inv = inv + inv.T
                inv.flat[:: n + 1] *= 0.5
                if np.vdot(inv, inv) * (rtol * max(np.sqrt(np.vdot(a, a)), scale)) ** 2 < 1.0:
                    return inv, n
        low_rank = pivoted_cholesky_pinv(a, rtol=rtol, scale=scale)
        if low_rank is not None:
            return low_rank
        # eigenvalues come in ascending order, so the kept ones are a trailing block
        w, v, _ = lapack.dsyevd(a, compute_v=1, lower=1)
        cut = rtol * max(float(w[-1]), scale)
        first = int(np.count_nonzero(w <= cut))
        if first == n:
            return np.zeros((n, m)), 0
        kept = v[:, first:]
        return (kept / w[first:]) @ kept.T, n - first
    a_pinv, rank, _ = _svd_pinv(a, rtol=rtol, scale=scale)
    return a_pinv, rank


def constraint_inertia(
    A_c: NDArray[np.float64], *, rtol: float = PINV_RTOL  # noqa: N803
) -> tuple[NDArray[np.float64], int]:
    """Λ_c, a symmetric generalized inverse of A_c = J_c M⁻¹ J_cᵀ (Eq. 15), and its rank.

    Λ_c = D (D A_c D)⁺ D with D = diag(A_c)^(-1/2) (Jacobi equilibration; rows with a zero
    diagonal keep scale 1). Scaling the constraint rows does not change the constraint set,
    so every use of Λ_c is unchanged: A_c Λ_c A_c = A_c and Λ_c A_c Λ_c = Λ_c, and
    W Λ_c r with W = M⁻¹ J_cᵀ is the least M-norm Δ with J_c Δ = r for every consistent r;
    Λ_c = A_c⁻¹ when A_c is regular. The cut-off of :func:`pinv` then judges the rank of the
    constraint geometry instead of the spread of the inertias: rows through a body of 1e-9 kg
    beside rows through the trunk make cond(A_c) exceed 1/``rtol`` while D A_c D stays well
    conditioned, and the plain cut-off would drop a constraint direction that is there.
    """
    diagonal = np.diagonal(A_c)
    d = np.ones(diagonal.shape)
    positive = diagonal > 0.0
    d[positive] = 1.0 / np.sqrt(diagonal[positive])
    scaled_inverse, rank = pinv(A_c * d[:, None] * d[None, :], rtol=rtol, hermitian=True)
    return scaled_inverse * d[:, None] * d[None, :], rank


def pivoted_cholesky_pinv(
    a: NDArray[np.float64], *, rtol: float, scale: float
) -> tuple[NDArray[np.float64], int] | None:
    """:func:`pinv` of a positive semi-definite ``a`` of low rank by pivoted Cholesky, or
    ``None`` when its rank is not clear-cut.

    a = B Bᵀ + R with B ``(n, r)`` the first r columns of the pivoted factor and R ⪰ 0 the
    rest. By Weyl's inequality a has r eigenvalues ≥ λ_min(BᵀB) ≥ 1/‖(BᵀB)⁻¹‖_F − ‖R‖_F
    and n − r eigenvalues ≤ ‖R‖_F; when the first bound clears the cut-off computed from
    ‖a‖_F (≥ σ_max) and the second is below the one computed from max diag(a) (≤ σ_max), the
    rank is the one the eigen-decomposition would give, and a⁺ = B (BᵀB)⁻² Bᵀ up to the
    discarded R (its eigenvalues are below the cut-off). Several times cheaper than the
    eigen-decomposition for the over-determined task levels (72 rows of rank 23 in gait).
    """
    diagonal = np.diagonal(a)
    low_cut = rtol * max(float(diagonal.max()), scale)
    high_cut = rtol * max(float(np.sqrt(np.vdot(a, a))), scale)
    factor, piv, rank, info = lapack.dpstrf(a, tol=low_cut, lower=1)
    if info < 0 or rank == 0:
        return None
    B = np.zeros((a.shape[0], rank))  # noqa: N806
    B[piv - 1] = np.tril(factor[:, :rank])
    remainder = a - B @ B.T
    dropped = float(np.sqrt(np.vdot(remainder, remainder)))
    if dropped > low_cut:
        return None
    gram, info = lapack.dpotrf(B.T @ B, lower=1, clean=1)
    if info != 0:
        return None
    gram_inv, info = lapack.dpotri(gram, lower=1)  # lower triangle of (BᵀB)⁻¹
    if info != 0:
        return None
    gram_inv = gram_inv + gram_inv.T
    gram_inv.flat[:: rank + 1] *= 0.5
    if 1.0 / np.sqrt(np.vdot(gram_inv, gram_inv)) - dropped <= high_cut:
        return None
    K = B @ gram_inv  # noqa: N806 - B (BᵀB)⁻¹
    return K @ K.T, rank


def _svd_pinv(
    a: NDArray[np.float64], *, rtol: float, scale: float
) -> tuple[NDArray[np.float64], int, NDArray[np.float64]]:
    """:func:`pinv` of a non-empty (m, n) matrix by SVD, and ``(rank, n)`` its row-space basis
    (the kept right singular vectors, orthonormal rows)."""
    n, m = a.shape[1], a.shape[0]
    u, s, vt, _ = lapack.dgesdd(a, compute_uv=1, full_matrices=0)
    cut = rtol * max(float(s[0]), scale)
    rank = int(np.count_nonzero(s > cut))
    if rank == 0:
        return np.zeros((n, m)), 0, vt[:0]
    return (vt[:rank].T / s[:rank]) @ u[:, :rank].T, rank, vt[:rank]


class ConstraintModel(StrEnum):
    """Which projection of the constrained equations of motion to use (section II-C)."""

    NONE = "none"
    A = "A"
    B = "B"

    @classmethod
    def parse(cls, value: str | ConstraintModel, *, where: str = "") -> ConstraintModel:
        """Convert ``'none'``, ``'A'`` or ``'B'`` (case-insensitive).

        Raises:
            UnknownNameError: Any other value; the message lists the valid ones.
        """
        if isinstance(value, ConstraintModel):
            return value
        if isinstance(value, str) and value in _BY_VALUE:
            return _BY_VALUE[value]
        for member in cls:
            if str(value).strip().lower() == member.value.lower():
                return member
        raise UnknownNameError("constraint model", str(value), [m.value for m in cls],
                               where=where)


_BY_VALUE = {member.value: member for member in ConstraintModel}


@dataclass(frozen=True)
class ConstraintProjection:
    """The constraint-projected equations of motion M q̈ + f⊥ + b_c = N_cᵀ τ at one state.

    For Model-B, ``M`` is M' (not symmetric) and ``N_c_T`` is N'_c (symmetric).

    Attributes:
        model: The constraint model.
        M: ``(nv, nv)`` the model's inertia matrix (M, or M' for Model-B).
        M_plant: ``(nv, nv)`` the plant's M (Eq. 8), the same array as ``M`` unless Model-B.
        N_c_T: ``(nv, nv)`` N_cᵀ: projects generalized forces onto the constraint null space.
        b_c: ``(nv,)`` [N, N m] force induced by the constraint bias (Eq. 16 or 19).
        f_perp: ``(nv,)`` [N, N m] f⊥ = N_cᵀ f.
        f: ``(nv,)`` [N, N m] the plant's f (Eq. 8).
        J_c: ``(c, nv)`` constraint Jacobian.
        b: ``(c,)`` the constraint acceleration bias used: −J̇_c q̇ plus Baumgarte terms.
        Lambda_c: ``(c, c)`` Λ_c = (J_c M⁻¹ J_cᵀ)⁺ (Model-A), else ``None``.
        J_c_pinv: ``(nv, c)`` J_c⁺ (Model-B), else ``None``.
        rank: Rank of J_c seen by the pseudo-inverse (0 for ``'none'``).
    """

    model: ConstraintModel
    M: NDArray[np.float64]
    M_plant: NDArray[np.float64]
    N_c_T: NDArray[np.float64]
    b_c: NDArray[np.float64]
    f_perp: NDArray[np.float64]
    f: NDArray[np.float64]
    J_c: NDArray[np.float64]
    b: NDArray[np.float64]
    Lambda_c: NDArray[np.float64] | None
    J_c_pinv: NDArray[np.float64] | None
    rank: int
    _solver: Callable[[NDArray[np.float64], bool], NDArray[np.float64]] = field(
        repr=False, compare=False
    )

    @property
    def nv(self) -> int:
        """Number of DoFs n."""
        return int(self.M.shape[0])

    @property
    def nc(self) -> int:
        """Number of constraint rows c."""
        return int(self.J_c.shape[0])

    def solve(self, rhs: ArrayLike, *, transpose: bool = False) -> NDArray[np.float64]:
        """M⁻¹ rhs (or M⁻ᵀ rhs) with the model's M, through its cached factorisation.

        Args:
            rhs: ``(nv,)`` or ``(nv, k)``.
            transpose: Solve with Mᵀ (differs from M only for Model-B).
        """
        return self._solver(np.asarray(rhs, dtype=np.float64), transpose)

    def accelerations(self, tau: ArrayLike) -> NDArray[np.float64]:
        """q̈ [m/s², rad/s²] that τ produces: M⁻¹ (N_cᵀ τ − f⊥ − b_c) (Eq. 16 or 19).

        Args:
            tau: ``(nv,)`` [N, N m] applied generalized forces.
        """
        tau = np.asarray(tau, dtype=np.float64)
        return self.solve(self.N_c_T @ tau - self.f_perp - self.b_c)

    def constraint_forces(
        self, tau: ArrayLike, *, qdd: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Constraint generalized forces τ_c and multipliers λ for an applied τ.

        Model-A: λ = J̄_cᵀ (τ − f) − Λ_c b (Eq. 15), τ_c = J_cᵀ λ (Eq. 12).
        Model-B: τ_c = τ∥ − f∥ − μ (τ⊥ − f⊥ − b'_c) (Eq. 20), computed as
        (I − N'_c)(τ − f − M q̈) since μ (τ⊥ − f⊥ − b'_c) = (I − N'_c) M q̈; λ = (J_c⁺)ᵀ τ_c.
        With redundant constraints τ_c is unique and λ is the minimum-norm choice.

        Args:
            tau: ``(nv,)`` [N, N m] applied generalized forces.
            qdd: Optional ``(nv,)`` :meth:`accelerations` of ``tau`` when already computed
                (saves a solve for Model-B).

        Returns:
            ``(tau_c (nv,), lam (c,))``; zeros for ``'none'``.
        """
        tau = np.asarray(tau, dtype=np.float64)
        if self.model is ConstraintModel.NONE or self.nc == 0:
            return np.zeros(self.nv), np.zeros(self.nc)
        if self.model is ConstraintModel.A:
            assert self.Lambda_c is not None
            lam = self.Lambda_c @ (self.J_c @ self.solve(tau - self.f) - self.b)
            return self.J_c.T @ lam, lam
        assert self.J_c_pinv is not None
        qdd = self.accelerations(tau) if qdd is None else np.asarray(qdd, dtype=np.float64)
        residual = tau - self.f - self.M_plant @ qdd
        tau_c = residual - self.N_c_T @ residual
        return tau_c, self.J_c_pinv.T @ tau_c


def project(
    plant: Plant,
    model: ConstraintModel | str,
    *,
    alpha: float = 0.0,
    beta: float = 0.0,
    rtol: float = PINV_RTOL,
) -> ConstraintProjection:
    """Project the plant's equations of motion with a constraint model (section II-C).

    Args:
        plant: A plant with a state set.
        model: ``'none'``, ``'A'`` or ``'B'``.
        alpha: Baumgarte velocity gain α [1/s] (≥ 0): b ← b − 2 α J_c q̇.
        beta: Baumgarte position gain β [1/s] (≥ 0): b ← b − β² φ.
        rtol: Relative tolerance of the pseudo-inverses (see :func:`pinv`).

    Returns:
        The projection at the plant's current state.

    Raises:
        UnknownNameError: Unknown constraint model.
        InputError: Negative Baumgarte gains or tolerance.
        SolverError: M' of Model-B is singular (cannot happen while M is positive definite).
    """
    model = ConstraintModel.parse(model)
    if alpha < 0 or beta < 0 or rtol < 0:
        raise InputError(
            f"Baumgarte gains and rtol must be >= 0, got alpha={alpha}, beta={beta}, rtol={rtol}"
        )
    nv = plant.nv
    M = plant.M
    f = plant.f
    eye = np.eye(nv)

    def cholesky_solve(rhs: NDArray[np.float64], transpose: bool) -> NDArray[np.float64]:
        return plant.solve_M(rhs)  # M symmetric: M⁻ᵀ = M⁻¹

    if model is ConstraintModel.NONE or plant.nc == 0:
        J_c = plant.J_c if model is not ConstraintModel.NONE else np.zeros((0, nv))
        return ConstraintProjection(
            model, M, M, eye, np.zeros(nv), f.copy(), f, J_c, np.zeros(J_c.shape[0]),
            np.zeros((0, 0)) if model is ConstraintModel.A else None,
            np.zeros((nv, 0)) if model is ConstraintModel.B else None,
            0, cholesky_solve,
        )

    J_c = plant.J_c
    b = plant.b
    if alpha > 0.0 or beta > 0.0:
        b = b - 2.0 * alpha * (J_c @ plant.qd) - beta**2 * plant.phi
    if model is ConstraintModel.A:
        Mi_JcT = plant.solve_M(J_c.T)  # (nv, c) M⁻¹ J_cᵀ
        A_c = J_c @ Mi_JcT
        Lambda_c, rank = constraint_inertia(A_c, rtol=rtol)
        Jbar_c_T = Lambda_c @ Mi_JcT.T  # (c, nv) Λ_c J_c M⁻¹ (M symmetric)
        N_c_T = eye - J_c.T @ Jbar_c_T
        b_c = -J_c.T @ (Lambda_c @ b)
        return ConstraintProjection(
            model, M, M, N_c_T, b_c, N_c_T @ f, f, J_c, b, Lambda_c, None, rank,
            cholesky_solve,
        )

    J_c_pinv, rank, rows = _svd_pinv(J_c, rtol=rtol, scale=0.0)
    N = eye - rows.T @ rows  # I − J_c⁺ J_c, the orthogonal projector onto N(J_c)
    NM = N @ M
    M_prime = M + NM - NM.T
    lu, piv, info = lapack.dgetrf(M_prime)
    if info != 0:
        raise SolverError(f"M' of Model-B is singular (pivot {info}) at this state")

    def lu_solve(rhs: NDArray[np.float64], transpose: bool) -> NDArray[np.float64]:
        x, _ = lapack.dgetrs(lu, piv, rhs.reshape(rhs.shape[0], -1), trans=1 if transpose else 0)
        return x.reshape(rhs.shape)

    b_c = -M @ (J_c_pinv @ b)
    return ConstraintProjection(
        model, M_prime, M, N, b_c, N @ f, f, J_c, b, None, J_c_pinv, rank, lu_solve
    )
