"""Muscle redundancy with reserve actuators: the static optimisation of Eq. (43).

At one control interval, given the required generalized forces τ (from the controller),
the moment arms R_m and the affine muscle tension map f(a) = gain ∘ a + bias of
:mod:`tsmc.plant.muscles`, find activations a and reserve (residual) forces β that solve

    minimise    (1/m) Σᵢ aᵢ² + γ (1/k) Σⱼ (βⱼ / βⱼᵐᵃˣ)²
    subject to  R_m (gain ∘ a + bias) + S β = τ          (equilibrium, nv rows)
                a_min ≤ a ≤ 1
                |βⱼ| ≤ βⱼᵐᵃˣ

with m muscles and k reserves. S (nv × k) puts reserve j on DoF ``reserve_dofs[j]`` with a
unit coefficient, so β are generalized forces [N m for hinge DoFs, N for slides]: residual
actuators on the pelvis (root) DoFs and reserve actuators on the others. The paper writes k
= n (one reserve per DoF); any subset is allowed here.

Build, then solve. :func:`build_redundancy_problem` fixes the sizes, the reserve layout,
βᵐᵃˣ and γ and returns a :class:`RedundancyProblem`; :func:`solve` writes the state data (τ,
R_m, gain, bias) into it and solves. Internally the reserves are scaled, β = βᵐᵃˣ ∘ s, so
that every variable is O(1) and the cost is (1/m)‖a‖² + (γ/k)‖s‖². Three interchangeable
back ends solve the same quadratic programme:

* ``"newton"`` (default): Newton's method on the QP's dual
  (:mod:`tsmc.solvers.dual_newton`), warm-started from the previous solve's multipliers;
  when it does not converge (e.g. τ is out of reach within the bounds) the same solve is
  handed to Clarabel, and the solution records which solver produced it.
* ``"clarabel"``: Clarabel's interior-point solver on the QP written directly in
  its ``P, q, A, b, cones`` form; the solver object is created once and later solves only
  update the numerical values of A and b (same sparsity pattern).
* ``"cvxpy"``: a cvxpy :class:`cvxpy.Problem` whose data are :class:`cvxpy.Parameter` s,
  disciplined parametrized (DPP), so that it is canonicalised once and re-solved with
  Clarabel (:class:`tsmc.solvers.redundancy_cvxpy.CvxpyRedundancy`).

The QP is strictly convex, so all three give the same solution, to their tolerances. An
interior-point method cannot start from a previous solution, so for Clarabel "warm" means
that the problem is compiled and allocated once and only its numbers change between
intervals. The equilibrium rows are scaled by their largest coefficient at every state and
Clarabel's own equilibration (which it computes once, at the first solve) and presolve are
turned off, so that a re-solved problem gives the same answer as a freshly built one. Giving
the moment-arm ``support`` (sparsity) at build time makes each Clarabel solve several times
faster on gait models.

Fallback (explicit, recorded): when the solve does not end ``solved`` (e.g. τ is out of
reach with |β| ≤ βᵐᵃˣ), the reserve bounds are widened by ``widen_factor`` and the QP is
solved again, at most ``max_widenings`` times. The cost keeps the original βᵐᵃˣ (only the
box grows), and the solution records the number of widenings and the bounds used. If every
attempt fails, :class:`RedundancyError` is raised with the last status and the time spent.

Defaults: γ = :data:`DEFAULT_GAMMA` = 1e4 and βᵐᵃˣ = :data:`DEFAULT_BETA_MAX` = 100 (N m or
N). With m/k ≈ 2 (gait2354: 54 muscles, 23 DoFs) a reserve then costs as much as an
actuator of optimal force βᵐᵃˣ / √(γ m / k) ≈ 0.7 N m in OpenSim's static optimisation
(cost Σ u², force = u · F_opt), close to the 1 N m reserves of OpenSim's CMC set-ups (see
:func:`beta_max_for_optimal_force` to carry such a set over exactly), while
a muscle gives tens of N m per unit activation. The paper (Sec. II-I) picks βᵐᵃˣ as the
peak reserve over the trial and then samples γ; it solves to 1e-5, here the tolerances are
1e-9 (Clarabel's gaps and feasibility; the largest equilibrium residual of a scaled row for
the dual Newton method).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from tsmc.defaults import DEFAULT_BETA_MAX, DEFAULT_GAMMA
from tsmc.errors import InputError, SolverError, checked_array
from tsmc.solvers.dual_newton import DualNewtonResult, solve_dual_newton
from tsmc.solvers.muscle_solution import MuscleSolution

if TYPE_CHECKING:
    import cvxpy as cp

    from tsmc.solvers.redundancy_cvxpy import CvxpyRedundancy

__all__ = [
    "RedundancyError",
    "RedundancyProblem",
    "RedundancySettings",
    "beta_max_for_optimal_force",
    "build_redundancy_problem",
    "solve",
]

Backend = Literal["newton", "clarabel", "cvxpy"]

_SUCCESS = {"solved", "almost_solved"}

_NEWTON_STEPS = 30
"""Dual Newton steps before a solve is handed to Clarabel (a warm solve needs far fewer)."""


@dataclass(frozen=True)
class RedundancySettings:
    """Settings of the muscle redundancy solve.

    Attributes:
        gamma: Reserve penalty γ ≥ 0 of Eq. (43).
        a_min: Lower activation bound in [0, 1) (MuJoCo muscles: 0).
        widen_factor: Factor > 1 applied to the reserve bounds at each fallback.
        max_widenings: Number of fallback re-solves (0 disables the fallback).
        backend: ``"newton"`` (dual Newton, Clarabel when it does not converge),
            ``"clarabel"`` (direct) or ``"cvxpy"`` (DPP problem, Clarabel inside).
        tolerance: Clarabel's feasibility and duality-gap tolerances (absolute and
            relative); for the dual Newton method, the largest equilibrium residual of a
            scaled row.
        max_iter: Clarabel's iteration limit (the dual Newton method's too).
    """

    gamma: float = DEFAULT_GAMMA
    a_min: float = 0.0
    widen_factor: float = 10.0
    max_widenings: int = 3
    backend: Backend = "newton"
    tolerance: float = 1e-9
    max_iter: int = 100

    def __post_init__(self) -> None:
        if not (np.isfinite(self.gamma) and self.gamma >= 0.0):
            raise InputError(f"gamma must be finite and >= 0, got {self.gamma}")
        if not 0.0 <= self.a_min < 1.0:
            raise InputError(f"a_min must be in [0, 1), got {self.a_min}")
        if not self.widen_factor > 1.0:
            raise InputError(f"widen_factor must be > 1, got {self.widen_factor}")
        if self.max_widenings < 0:
            raise InputError(f"max_widenings must be >= 0, got {self.max_widenings}")
        if self.backend not in ("newton", "clarabel", "cvxpy"):
            raise InputError(
                f"backend '{self.backend}' is unknown; valid: newton, clarabel, cvxpy"
            )
        if not self.tolerance > 0.0:
            raise InputError(f"tolerance must be > 0, got {self.tolerance}")


class RedundancyError(SolverError):
    """Every attempt of a muscle redundancy solve failed, fallback included.

    Attributes:
        status: Status of the last attempt (e.g. ``"primal_infeasible"``).
        solve_time_s: Wall time of all attempts [s].
        widenings: Fallback re-solves tried.
    """

    def __init__(self, status: str, solve_time_s: float, widenings: int) -> None:
        self.status = status
        self.solve_time_s = solve_time_s
        self.widenings = widenings
        super().__init__(
            f"muscle redundancy solve failed: status '{status}' after {widenings} widening(s) "
            f"of the reserve bounds, {solve_time_s * 1e3:.2f} ms"
        )


def _status_name(status: object) -> str:
    """'PrimalInfeasible' -> 'primal_infeasible'."""
    text = str(status).split(".")[-1]
    return "".join("_" + c.lower() if c.isupper() else c for c in text).lstrip("_")


class RedundancyProblem:
    """The QP of Eq. (43) for fixed sizes and reserves, built once and re-solved.

    Created by :func:`build_redundancy_problem`. :meth:`set_data` writes one state's data;
    :meth:`qp_matrices` returns the QP in Clarabel's form and :attr:`cvxpy_problem` the
    parametrized cvxpy problem, both for inspection without solving.

    Attributes:
        nv: Number of DoFs n.
        m: Number of muscles.
        reserve_dofs: ``(k,)`` DoF index of each reserve.
        beta_max: ``(k,)`` reserve bounds βᵐᵃˣ [N m or N].
        support: ``(nv, m)`` bool, the moment arms that may be nonzero (the sparsity
            pattern of the muscle block of the QP).
        settings: The :class:`RedundancySettings`.
    """

    def __init__(
        self,
        nv: int,
        m: int,
        reserve_dofs: NDArray[np.int64],
        beta_max: NDArray[np.float64],
        support: NDArray[np.bool_],
        settings: RedundancySettings,
    ) -> None:
        self.nv = nv
        self.m = m
        self.reserve_dofs = reserve_dofs
        self.beta_max = beta_max
        self.support = support
        self.settings = settings
        # Coordinates of the moment arms that may be nonzero, column by column.
        self._sup_cols, self._sup_rows = np.nonzero(support.T)
        k = reserve_dofs.size
        self.k = k
        self._S_beta = np.zeros((nv, k))  # S diag(βᵐᵃˣ)
        self._S_beta[reserve_dofs, np.arange(k)] = beta_max
        self._R = np.zeros((nv, m))
        self._gain = np.zeros(m)
        self._bias = np.zeros(m)
        self._tau = np.zeros(nv)
        self._build_clarabel()
        self._cvx: CvxpyRedundancy | None = None
        self._clarabel_solver: clarabel.DefaultSolver | None = None
        self._A_eq = np.zeros((nv, m + k))  # the scaled equilibrium rows, dense
        self._multipliers = np.zeros(nv)  # of the unscaled rows, the dual Newton warm start

    # ------------------------------------------------------------------ data

    def set_data(
        self,
        *,
        tau: ArrayLike,
        R_m: ArrayLike,  # noqa: N803 - the paper's symbol
        gain: ArrayLike,
        bias: ArrayLike,
    ) -> None:
        """Write the data of one state.

        Args:
            tau: ``(nv,)`` required generalized forces [N m or N].
            R_m: ``(nv, m)`` moment arms [m or 1].
            gain: ``(m,)`` tension per unit activation [N], ≥ 0.
            bias: ``(m,)`` passive tension [N].

        Raises:
            InputError: An array has the wrong shape or is not finite, or a moment arm
                outside :attr:`support` is nonzero.
        """
        tau = checked_array(tau, (self.nv,), "tau")
        R = checked_array(R_m, (self.nv, self.m), "R_m")  # noqa: N806
        gain = checked_array(gain, (self.m,), "gain")
        bias = checked_array(bias, (self.m,), "bias")
        outside = (R != 0.0) & ~self.support
        if outside.any():
            dof, muscle = (int(v[0]) for v in np.nonzero(outside))
            raise InputError(
                f"moment arm of muscle {muscle} about DoF {dof} is nonzero but outside the "
                "support the problem was built with"
            )
        self._tau, self._R, self._gain, self._bias = tau, R, gain, bias
        # Equilibrium rows [R_m diag(gain), S diag(βᵐᵃˣ)] x = τ − R_m bias, each row scaled by
        # its largest coefficient, so that the QP is well scaled at every state without
        # relying on the solver's equilibration (which it would compute at the first state
        # only and keep for the data updates).
        A_m = self._R * self._gain  # noqa: N806 - R_m diag(gain), (nv, m)
        row_max = np.maximum(
            np.abs(A_m).max(axis=1), np.abs(self._S_beta).max(axis=1, initial=0.0)
        )
        row_scale = 1.0 / np.where(row_max > 0.0, row_max, 1.0)
        A_m *= row_scale[:, None]
        rhs = row_scale * (self._tau - self._R @ self._bias)
        S_beta = row_scale[:, None] * self._S_beta  # noqa: N806
        values = A_m[self._sup_rows, self._sup_cols]
        self._A.data[self._eq_index] = values
        self._A.data[self._reserve_index] = S_beta[self.reserve_dofs, np.arange(self.k)]
        self._A_eq[:, : self.m] = A_m
        self._A_eq[:, self.m :] = S_beta
        self._b[: self.nv] = rhs
        self._row_scale = row_scale
        if self._cvx is not None:
            self._cvx.set_A_m(values)
            self._cvx.parameters["rhs"].value = rhs
            if self.k:
                self._cvx.parameters["S_beta"].value = S_beta

    def set_activation_bounds(self, low: ArrayLike, high: ArrayLike) -> None:
        """Bound each activation: low ≤ a ≤ high (default: a_min ≤ a ≤ 1).

        TSCMC bounds the activations by what the activation dynamics can reach within a
        control interval.

        Args:
            low: ``(m,)`` lower bounds, in [0, 1].
            high: ``(m,)`` upper bounds, in [low, 1].

        Raises:
            InputError: Wrong shape, non-finite, or not 0 ≤ low ≤ high ≤ 1.
        """
        low = checked_array(low, (self.m,), "low")
        high = checked_array(high, (self.m,), "high")
        if np.any(low < 0.0) or np.any(high > 1.0) or np.any(low > high):
            raise InputError("activation bounds must satisfy 0 <= low <= high <= 1")
        n = self.m + self.k
        self._b[self.nv : self.nv + self.m] = high
        self._b[self.nv + n : self.nv + n + self.m] = -low
        if self._cvx is not None:
            self._cvx.parameters["a_low"].value = low
            self._cvx.parameters["a_high"].value = high

    def _set_reserve_scale(self, scale: float) -> None:
        """Reserve box |s| ≤ scale (β bound βᵐᵃˣ · scale)."""
        n, k = self.m + self.k, self.k
        self._b[self.nv + self.m : self.nv + n] = scale
        self._b[self.nv + n + self.m : self.nv + n + n] = scale
        if self._cvx is not None and k:
            self._cvx.parameters["s_max"].value = np.full(k, scale)

    # ------------------------------------------------------------------ Clarabel form

    def _build_clarabel(self) -> None:
        """x = [a; s]; rows: equilibrium (zero cone), then x ≤ ub and −x ≤ −lb (nonneg)."""
        nv, m, k = self.nv, self.m, self.k
        n = m + k
        s = self.settings
        p_diag = np.concatenate([np.full(m, 2.0 / m), np.full(k, 2.0 * s.gamma / max(k, 1))])
        self._P = sp.diags(p_diag, format="csc")
        self._weights = 0.5 * p_diag  # the cost Σ wᵢ xᵢ² of the dual Newton method
        self._q = np.zeros(n)
        rows, cols, vals = [], [], []
        # muscle block on the support (explicit zeros kept): its values change with the state
        rows.append(self._sup_rows)
        cols.append(self._sup_cols)
        vals.append(np.zeros(self._sup_rows.size))
        for j in range(k):
            rows.append(np.array([self.reserve_dofs[j]]))
            cols.append(np.array([m + j]))
            vals.append(np.array([self.beta_max[j]]))
        rows.append(nv + np.arange(n))
        cols.append(np.arange(n))
        vals.append(np.ones(n))
        rows.append(nv + n + np.arange(n))
        cols.append(np.arange(n))
        vals.append(-np.ones(n))
        A = sp.coo_matrix(  # noqa: N806
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(nv + 2 * n, n),
        ).tocsc()
        A.sort_indices()
        self._A = A
        # Positions in A.data of the muscle block: CSC order is column by column, rows
        # increasing, i.e. the order of (_sup_cols, _sup_rows).
        data_cols = np.repeat(np.arange(n), np.diff(A.indptr))
        self._eq_index = np.flatnonzero((A.indices < nv) & (data_cols < m))
        if self._eq_index.size != self._sup_rows.size:
            raise AssertionError("zero entries of the muscle block were dropped")
        # Position of each reserve's equilibrium coefficient (first entry of its column).
        self._reserve_index = A.indptr[m : m + k].copy()
        self._row_scale = np.ones(nv)
        ub = np.concatenate([np.ones(m), np.ones(k)])
        lb = np.concatenate([np.full(m, s.a_min), -np.ones(k)])
        self._b = np.concatenate([np.zeros(nv), ub, -lb])
        self._cones = [clarabel.ZeroConeT(nv), clarabel.NonnegativeConeT(2 * n)]

    def qp_matrices(
        self,
    ) -> tuple[sp.csc_matrix, NDArray[np.float64], sp.csc_matrix, NDArray[np.float64], int]:
        """The QP min ½xᵀPx + qᵀx s.t. A x + s = b, s ∈ {0}^nv × ℝ₊^(2(m+k)), x = [a; s].

        The nv equilibrium rows are D [R_m diag(gain), S diag(βᵐᵃˣ)] x = D (τ − R_m bias),
        D = diag(1 / largest |coefficient| of each row); then x ≤ ub and −x ≤ −lb.

        Returns:
            Copies of ``(P, q, A, b, n_eq)``: P ``(m+k, m+k)`` diagonal, A ``(nv + 2(m+k),
            m+k)``, b, and n_eq = nv, the number of equality (zero-cone) rows first in A.
        """
        return self._P.copy(), self._q.copy(), self._A.copy(), self._b.copy(), self.nv

    # ------------------------------------------------------------------ cvxpy form

    @property
    def cvxpy_problem(self) -> cp.Problem:
        """The parametrized (DPP) cvxpy problem, same rows as :meth:`qp_matrices`.

        Parameters: ``A_m`` (D R_m diag(gain)), ``S_beta`` (D S diag(βᵐᵃˣ)), ``rhs``
        (D (τ − R_m bias)) and ``s_max`` (reserve box in units of βᵐᵃˣ)
        (:class:`~tsmc.solvers.redundancy_cvxpy.CvxpyRedundancy`).
        """
        return self._cvxpy_form().problem

    @property
    def cvxpy_parameters(self) -> dict[str, cp.Parameter]:
        """The parameters of :attr:`cvxpy_problem`, by name."""
        return dict(self._cvxpy_form().parameters)

    def _cvxpy_form(self) -> CvxpyRedundancy:
        """The cvxpy form, built on first use with the current data and bounds."""
        if self._cvx is None:
            from tsmc.solvers.redundancy_cvxpy import CvxpyRedundancy  # deferred: cvxpy

            nv, m, k = self.nv, self.m, self.k
            A_scaled = self._row_scale[:, None] * (self._R * self._gain)  # noqa: N806
            self._cvx = CvxpyRedundancy(
                nv=nv, m=m, k=k, gamma=self.settings.gamma,
                sup_rows=self._sup_rows, sup_cols=self._sup_cols, dense=bool(self.support.all()),
                a_low=-self._b[nv + m + k : nv + m + k + m],
                a_high=self._b[nv : nv + m].copy(),
                s_max=self._b[nv + m : nv + m + k].copy(),
                S_beta=self._row_scale[:, None] * self._S_beta,
                A_m_values=A_scaled[self._sup_rows, self._sup_cols],
                rhs=self._row_scale * (self._tau - self._R @ self._bias),
            )
        return self._cvx

    # ------------------------------------------------------------------ solving

    def _solve_once(self) -> tuple[str, NDArray[np.float64], int, str]:
        """(status, x, iterations, solver) of one attempt at the current bounds."""
        backend = self.settings.backend
        if backend == "newton" and self.settings.gamma > 0.0:
            result = self._solve_newton()
            if result.converged:
                return "solved", result.x, result.iterations, "newton"
        if backend == "cvxpy":
            return (*self._solve_cvxpy(), "clarabel")
        return (*self._solve_clarabel(), "clarabel")

    def _solve_newton(self) -> DualNewtonResult:
        nv, n = self.nv, self.m + self.k
        upper = self._b[nv : nv + n]
        lower = -self._b[nv + n : nv + 2 * n]
        result = solve_dual_newton(
            self._A_eq, self._b[:nv], self._weights, lower, upper,
            multipliers=self._multipliers / self._row_scale,
            tolerance=self.settings.tolerance, max_iter=min(self.settings.max_iter, _NEWTON_STEPS),
        )
        if result.converged:
            self._multipliers = result.multipliers * self._row_scale
        return result

    def _clarabel_settings(self) -> clarabel.DefaultSettings:
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.max_iter = self.settings.max_iter
        tol = self.settings.tolerance
        st.tol_feas = tol
        st.tol_gap_abs = tol
        st.tol_gap_rel = tol
        st.presolve_enable = False  # keep every row so that data updates stay allowed
        st.equilibrate_enable = False  # rows are scaled in set_data, at every state
        return st

    def _solve_clarabel(self) -> tuple[str, NDArray[np.float64], int]:
        if self._clarabel_solver is None:
            self._clarabel_solver = clarabel.DefaultSolver(
                self._P, self._q, self._A, self._b, self._cones, self._clarabel_settings()
            )
        else:
            self._clarabel_solver.update(A=self._A.data, b=self._b)
        result = self._clarabel_solver.solve()
        return _status_name(result.status), np.asarray(result.x), int(result.iterations)

    def _solve_cvxpy(self) -> tuple[str, NDArray[np.float64], int]:
        return self._cvxpy_form().solve(max_iter=self.settings.max_iter,
                                        tolerance=self.settings.tolerance)


def beta_max_for_optimal_force(
    optimal_force: ArrayLike, *, n_muscles: int, gamma: float = DEFAULT_GAMMA
) -> NDArray[np.float64]:
    """Reserve bounds that weight each reserve as OpenSim's static optimisation does.

    OpenSim (SO, CMC) minimises Σ aᵢ² + Σ uⱼ² with reserve force βⱼ = uⱼ F_opt,ⱼ. Scaled by
    m, the cost of Eq. (43) is Σ aᵢ² + (γ m / k) Σ (βⱼ / βⱼᵐᵃˣ)², the same cost when
    βⱼᵐᵃˣ = F_opt,ⱼ √(γ m / k). OpenSim leaves the controls unbounded (±infinity); here
    βᵐᵃˣ is also the bound, so the reserves of a CMC actuator set become bounded.

    Args:
        optimal_force: ``(k,)`` optimal forces of the k reserve/residual actuators > 0
            [N m or N] (e.g. 1 N m for the reserves of gait2354_CMC_Actuators.xml).
        n_muscles: Number of muscles m.
        gamma: Reserve penalty γ > 0 of the problem.

    Returns:
        ``(k,)`` βᵐᵃˣ [N m or N].

    Raises:
        InputError: A non-positive optimal force, m < 1 or γ ≤ 0.
    """
    f_opt = np.asarray(optimal_force, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(f_opt) & (f_opt > 0.0)):
        raise InputError("every optimal force must be finite and > 0")
    if n_muscles < 1 or not gamma > 0.0:
        raise InputError(f"need n_muscles >= 1 and gamma > 0, got {n_muscles} and {gamma}")
    return f_opt * np.sqrt(gamma * n_muscles / f_opt.size)


def build_redundancy_problem(
    nv: int,
    n_muscles: int,
    *,
    reserve_dofs: ArrayLike,
    beta_max: float | ArrayLike = DEFAULT_BETA_MAX,
    support: ArrayLike | None = None,
    settings: RedundancySettings | None = None,
) -> RedundancyProblem:
    """Build the QP of Eq. (43) once for a model.

    Args:
        nv: Number of DoFs n.
        n_muscles: Number of muscles m ≥ 1.
        reserve_dofs: ``(k,)`` DoF index of each reserve/residual actuator (k ≥ 0).
        beta_max: Reserve bound βᵐᵃˣ > 0 [N m or N], one for all or ``(k,)``.
        support: Optional ``(nv, m)`` bool, the moment arms that can be nonzero (e.g.
            :func:`tsmc.plant.muscles.moment_arm_support`); the QP then stores only those,
            which makes each solve several times faster on a lower-limb model. Default: all.
        settings: Solver settings (defaults: :class:`RedundancySettings`).

    Returns:
        The problem; call :func:`solve` (or :meth:`RedundancyProblem.set_data` to inspect).

    Raises:
        InputError: Sizes, DoF indices or bounds out of range.
    """
    settings = RedundancySettings() if settings is None else settings
    if nv < 1 or n_muscles < 1:
        raise InputError(f"need nv >= 1 and at least one muscle, got nv={nv}, m={n_muscles}")
    dofs = np.asarray(reserve_dofs, dtype=np.int64).reshape(-1)
    bad = dofs[(dofs < 0) | (dofs >= nv)]
    if bad.size:
        raise InputError(f"reserve DoF {int(bad[0])} is out of range; valid: 0..{nv - 1}")
    bmax = np.broadcast_to(np.asarray(beta_max, dtype=np.float64), dofs.shape).copy()
    if not np.all(np.isfinite(bmax) & (bmax > 0.0)):
        raise InputError("beta_max must be finite and > 0 for every reserve")
    if support is None:
        mask = np.ones((nv, n_muscles), dtype=bool)
    else:
        mask = np.asarray(support, dtype=bool)
        if mask.shape != (nv, n_muscles):
            raise InputError(f"support must have shape ({nv}, {n_muscles}), got {mask.shape}")
    return RedundancyProblem(nv, n_muscles, dofs, bmax, mask, settings)


def solve(
    problem: RedundancyProblem,
    *,
    tau: ArrayLike,
    R_m: ArrayLike,  # noqa: N803 - the paper's symbol
    gain: ArrayLike,
    bias: ArrayLike,
) -> MuscleSolution:
    """Solve Eq. (43) at one state, with the explicit reserve-widening fallback.

    Args:
        problem: From :func:`build_redundancy_problem`.
        tau: ``(nv,)`` required generalized forces [N m or N].
        R_m: ``(nv, m)`` moment arms [m or 1] (:class:`tsmc.plant.muscles.MuscleState`).
        gain: ``(m,)`` tension per unit activation [N].
        bias: ``(m,)`` passive tension [N].

    Returns:
        The :class:`MuscleSolution`; activations and reserves are clipped to their bounds
        (by at most the solver tolerance) and the residual is evaluated after clipping.

    Raises:
        InputError: Data of the wrong shape or not finite.
        RedundancyError: The first solve and every widening failed.
    """
    start = time.perf_counter()
    problem.set_data(tau=tau, R_m=R_m, gain=gain, bias=bias)
    st = problem.settings
    m = problem.m
    widenings = 0
    while True:
        scale = st.widen_factor**widenings
        problem._set_reserve_scale(scale)
        status, x, iterations, solver = problem._solve_once()
        if status in _SUCCESS and np.all(np.isfinite(x)):
            break
        if widenings >= st.max_widenings or problem.k == 0:
            raise RedundancyError(status, time.perf_counter() - start, widenings)
        widenings += 1
    a = np.clip(x[:m], st.a_min, 1.0)
    s_scaled = np.clip(x[m:], -scale, scale)
    reserves = problem.beta_max * s_scaled
    forces = problem._gain * a + problem._bias
    residual = float(
        np.linalg.norm(problem._tau - problem._R @ forces - problem._S_beta @ s_scaled)
    )
    cost = float(a @ a / m + (st.gamma / max(problem.k, 1)) * s_scaled @ s_scaled)
    return MuscleSolution(
        activations=a,
        muscle_forces=forces,
        reserves=reserves,
        residual=residual,
        status=status,
        solve_time_s=time.perf_counter() - start,
        iterations=iterations,
        solver=solver,
        widenings=widenings,
        beta_max=problem.beta_max * scale,
        cost=cost,
    )


