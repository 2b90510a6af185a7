"""Dual Newton method for min Σ w x² s.t. A x = b, l ≤ x ≤ u: against Clarabel and SLSQP."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.optimize
import scipy.sparse as sp

from tsmc.solvers.dual_newton import exact_line_step, solve_dual_newton


def _problem(seed: int, r: int = 8, n: int = 30, load: float = 0.4):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(r, n)) * (rng.random((r, n)) < 0.5)  # noqa: N806
    A[:, :r] += np.eye(r)  # every row reaches some variable
    w = rng.uniform(0.05, 5.0, n)
    lower = rng.uniform(-1.0, 0.0, n)
    upper = lower + rng.uniform(0.2, 2.0, n)
    x_feasible = lower + load * (upper - lower) * rng.random(n)
    return A, A @ x_feasible, w, lower, upper


def _clarabel(A, b, w, lower, upper):  # noqa: N803
    r, n = A.shape
    rows = sp.vstack([sp.csc_matrix(A), sp.eye(n), -sp.eye(n)]).tocsc()
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_feas = settings.tol_gap_abs = settings.tol_gap_rel = 1e-12
    settings.max_iter = 200
    solution = clarabel.DefaultSolver(
        sp.diags(2.0 * w, format="csc"), np.zeros(n), rows, np.concatenate([b, upper, -lower]),
        [clarabel.ZeroConeT(r), clarabel.NonnegativeConeT(2 * n)], settings,
    ).solve()
    assert str(solution.status).endswith("Solved")
    return np.asarray(solution.x)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("load", [0.1, 0.5, 0.95])
def test_matches_clarabel_and_kkt(seed: int, load: float) -> None:
    A, b, w, lower, upper = _problem(seed, load=load)  # noqa: N806
    result = solve_dual_newton(A, b, w, lower, upper, tolerance=1e-11)
    assert result.converged and result.residual <= 1e-11
    x = result.x
    assert np.all(x >= lower) and np.all(x <= upper)
    np.testing.assert_allclose(x, _clarabel(A, b, w, lower, upper), atol=1e-6)
    # KKT in the primal: 2 w x − Aᵀλ is zero on free variables, ≥ 0 at a lower bound
    # and ≤ 0 at an upper bound.
    g = 2.0 * w * x - A.T @ result.multipliers
    at_lower, at_upper = x <= lower + 1e-12, x >= upper - 1e-12
    free = ~(at_lower | at_upper)
    np.testing.assert_allclose(g[free], 0.0, atol=1e-9)
    assert np.all(g[at_lower] >= -1e-9) and np.all(g[at_upper] <= 1e-9)
    assert (at_lower | at_upper).any()  # the bounds matter in these problems


def test_matches_slsqp() -> None:
    A, b, w, lower, upper = _problem(11, r=5, n=12)  # noqa: N806
    reference = scipy.optimize.minimize(
        lambda x: float(w @ x**2), np.clip(np.zeros(12), lower, upper),
        jac=lambda x: 2.0 * w * x, method="SLSQP", bounds=list(zip(lower, upper, strict=True)),
        constraints=[{"type": "eq", "fun": lambda x: A @ x - b, "jac": lambda x: A}],
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert reference.success
    result = solve_dual_newton(A, b, w, lower, upper)
    np.testing.assert_allclose(result.x, reference.x, atol=1e-6)


def test_warm_start_from_the_solution_takes_no_step() -> None:
    A, b, w, lower, upper = _problem(3)  # noqa: N806
    cold = solve_dual_newton(A, b, w, lower, upper)
    warm = solve_dual_newton(A, b, w, lower, upper, multipliers=cold.multipliers)
    assert cold.iterations > 1 and warm.iterations == 0
    near = solve_dual_newton(A, 1.01 * b, w, lower, upper, multipliers=cold.multipliers)
    assert near.converged and near.iterations < cold.iterations


def test_rows_out_of_reach_do_not_converge() -> None:
    A, b, w, lower, upper = _problem(4)  # noqa: N806
    reach = np.sum(np.maximum(A[0] * upper, A[0] * lower))  # largest value of row 0
    b = b.copy()
    b[0] = reach + 1.0
    result = solve_dual_newton(A, b, w, lower, upper, max_iter=50)
    assert not result.converged and result.residual > 0.5
    assert np.all(result.x >= lower) and np.all(result.x <= upper)


@pytest.mark.parametrize("seed", range(5))
def test_exact_step_maximises_the_dual_along_the_direction(seed: int) -> None:
    """The line-search step against a dense evaluation of d(λ + tΔ)."""
    A, b, w, lower, upper = _problem(seed)  # noqa: N806
    rng = np.random.default_rng(100 + seed)
    lam = rng.normal(size=b.size)
    half_inv_w = 0.5 / w

    def dual(m):
        g = A.T @ m
        x = np.clip(g * half_inv_w, lower, upper)
        return m @ b + x @ (w * x - g)

    gradient = b - A @ np.clip(A.T @ lam * half_inv_w, lower, upper)
    step = gradient + 0.3 * rng.normal(size=b.size)  # an ascent direction, not Newton's
    slope = float(gradient @ step)
    assert slope > 0.0
    t = exact_line_step(A.T @ lam * half_inv_w, A.T @ step, slope, half_inv_w, lower, upper)
    grid = np.linspace(0.0, 3.0 * t, 3001)
    values = np.array([dual(lam + s * step) for s in grid])
    assert abs(grid[np.argmax(values)] - t) <= 3.0 * t / 3000 + 1e-12
    h = 1e-7 * t  # φ'(t) = 0 by central differences
    derivative = (dual(lam + (t + h) * step) - dual(lam + (t - h) * step)) / (2 * h)
    assert abs(derivative) <= 1e-5 * slope
