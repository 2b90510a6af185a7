"""The muscle redundancy QP of Eq. (43) as a parametrized cvxpy problem (the ``"cvxpy"`` back end).

:class:`CvxpyRedundancy` writes the rows of
:meth:`tsmc.solvers.redundancy.RedundancyProblem.qp_matrices` with cvxpy: variables
``a`` (m,) and the scaled reserves ``s`` (k,), cost ``(1/m)‖a‖² + (γ/k)‖s‖²``, the scaled
equilibrium rows ``A_m a + S_beta s = rhs`` and the boxes ``a_low ≤ a ≤ a_high``,
``|s| ≤ s_max``. Every datum is a :class:`cvxpy.Parameter`, so the problem is disciplined
parametrized (DPP): cvxpy canonicalises it once and later solves (with Clarabel) only
change the parameter values. :class:`~tsmc.solvers.redundancy.RedundancyProblem` builds it
on first use and keeps its parameters in step with its own data.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["CvxpyRedundancy"]


class CvxpyRedundancy:
    """Eq. (43) as a DPP cvxpy problem with its parameters.

    Parameters (:attr:`parameters`): ``A_m`` (nv, m), D R_m diag(gain) on the moment-arm
    support; ``rhs`` (nv,), D (τ − R_m bias); ``a_low``, ``a_high`` (m,), the activation
    box; with reserves (k > 0) ``S_beta`` (nv, k), D S diag(βᵐᵃˣ), and ``s_max`` (k,), the
    reserve box in units of βᵐᵃˣ. D scales each equilibrium row by its largest coefficient.

    Args:
        nv: Number of DoFs.
        m: Number of muscles.
        k: Number of reserves.
        gamma: Reserve penalty γ ≥ 0.
        sup_rows, sup_cols: DoF and muscle indices of the moment arms that may be nonzero,
            column by column.
        dense: Whether the support is every moment arm (``A_m`` is then a dense parameter).
        a_low, a_high: ``(m,)`` activation bounds.
        s_max: ``(k,)`` reserve bounds in units of βᵐᵃˣ.
        S_beta: ``(nv, k)`` scaled reserve columns D S diag(βᵐᵃˣ).
        A_m_values: ``A_m`` on the support, in ``(sup_rows, sup_cols)`` order.
        rhs: ``(nv,)`` scaled right-hand side.

    Attributes:
        problem: The :class:`cvxpy.Problem`.
        parameters: Its parameters, by name.
    """

    def __init__(
        self,
        *,
        nv: int,
        m: int,
        k: int,
        gamma: float,
        sup_rows: NDArray[np.int64],
        sup_cols: NDArray[np.int64],
        dense: bool,
        a_low: NDArray[np.float64],
        a_high: NDArray[np.float64],
        s_max: NDArray[np.float64],
        S_beta: NDArray[np.float64],  # noqa: N803 - the paper's symbol
        A_m_values: NDArray[np.float64],  # noqa: N803
        rhs: NDArray[np.float64],
    ) -> None:
        self._nv, self._m, self._k = nv, m, k
        self._sup_rows, self._sup_cols, self._dense = sup_rows, sup_cols, dense
        a = cp.Variable(m, name="a")
        if dense:
            A_m = cp.Parameter((nv, m), name="A_m")  # noqa: N806
        else:
            A_m = cp.Parameter(  # noqa: N806
                (nv, m), name="A_m", sparsity=(sup_rows, sup_cols)
            )
        rhs_param = cp.Parameter(nv, name="rhs")
        cost = cp.sum_squares(a) / m
        lhs = A_m @ a
        a_low_param = cp.Parameter(m, name="a_low")
        a_high_param = cp.Parameter(m, name="a_high")
        a_high_param.value = a_high
        a_low_param.value = a_low
        constraints = [a >= a_low_param, a <= a_high_param]
        params = {"A_m": A_m, "rhs": rhs_param, "a_low": a_low_param, "a_high": a_high_param}
        r: cp.Variable | None = None
        if k:
            r = cp.Variable(k, name="s")
            s_max_param = cp.Parameter(k, nonneg=True, name="s_max")
            S_beta_param = cp.Parameter((nv, k), name="S_beta")  # noqa: N806
            cost = cost + (gamma / k) * cp.sum_squares(r)
            lhs = lhs + S_beta_param @ r
            constraints += [r <= s_max_param, r >= -s_max_param]
            params["s_max"] = s_max_param
            params["S_beta"] = S_beta_param
            s_max_param.value = s_max
            S_beta_param.value = S_beta
        constraints.insert(0, lhs == rhs_param)
        self.problem = cp.Problem(cp.Minimize(cost), constraints)
        self._variables = (a, r)
        self.parameters: dict[str, cp.Parameter] = params
        self.set_A_m(A_m_values)
        rhs_param.value = rhs

    def set_A_m(self, values: NDArray[np.float64]) -> None:  # noqa: N802
        """Muscle-block values on the support, in ``(sup_rows, sup_cols)`` order."""
        param = self.parameters["A_m"]
        if self._dense:
            dense = np.zeros((self._nv, self._m))
            dense[self._sup_rows, self._sup_cols] = values
            param.value = dense
        else:
            param.value_sparse = sp.coo_array(
                (values, (self._sup_rows, self._sup_cols)), shape=(self._nv, self._m)
            )

    def solve(self, *, max_iter: int, tolerance: float) -> tuple[str, NDArray[np.float64], int]:
        """Solve with Clarabel at the current parameter values.

        Args:
            max_iter: Clarabel's iteration limit.
            tolerance: Clarabel's feasibility and duality-gap tolerances.

        Returns:
            ``(status, x = [a; s] (m + k,), iterations)``; ``status`` in Clarabel's names
            (``'solved'``, ``'almost_solved'``, ``'primal_infeasible'``, ...), x NaN unless
            solved.
        """
        problem = self.problem
        n = self._m + self._k
        try:
            with warnings.catch_warnings():
                # cvxpy checks that every parameter has a value by reading ``.value``, which
                # warns for a sparse parameter; the values are set through value_sparse.
                warnings.filterwarnings("ignore", "Reading from a sparse CVXPY", RuntimeWarning)
                # The status below reports inaccurate solves; cvxpy's warning would repeat it.
                warnings.filterwarnings("ignore", "Solution may be inaccurate", UserWarning)
                problem.solve(
                    solver=cp.CLARABEL,
                    warm_start=True,
                    max_iter=max_iter,
                    tol_feas=tolerance,
                    tol_gap_abs=tolerance,
                    tol_gap_rel=tolerance,
                    presolve_enable=False,
                    equilibrate_enable=False,
                )
        except cp.error.SolverError:
            return "numerical_error", np.full(n, np.nan), 0
        status = {
            cp.OPTIMAL: "solved",
            cp.OPTIMAL_INACCURATE: "almost_solved",
            cp.INFEASIBLE: "primal_infeasible",
            cp.INFEASIBLE_INACCURATE: "almost_primal_infeasible",
            cp.USER_LIMIT: "max_iterations",  # no time limit is set
        }.get(problem.status, str(problem.status))
        stats = problem.solver_stats
        iterations = int(stats.num_iters) if stats and stats.num_iters is not None else 0
        if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return status, np.full(n, np.nan), iterations
        a, r = self._variables
        x = np.concatenate([a.value, r.value if r is not None else np.zeros(0)])
        return status, x, iterations
