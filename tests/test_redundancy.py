"""Muscle redundancy (Eq. 43): the built QP, its KKT conditions, scipy, MuJoCo, fallback."""

from __future__ import annotations

import functools
from importlib import resources

import mujoco
import numpy as np
import pytest
import scipy.optimize

from tsmc.defaults import DEFAULT_BETA_MAX, DEFAULT_GAMMA
from tsmc.errors import InputError
from tsmc.plant.muscles import moment_arm_support, muscle_ids, muscle_state
from tsmc.solvers.redundancy import (
    RedundancyError,
    RedundancySettings,
    beta_max_for_optimal_force,
    build_redundancy_problem,
    solve,
)

BACKENDS = ["newton", "clarabel", "cvxpy"]


def _synthetic(seed: int = 0, nv: int = 20, m: int = 50, load: float = 0.3):
    """Sparse moment arms, gains and biases of muscle-like sizes; τ from activations ~ load."""
    rng = np.random.default_rng(seed)
    R = rng.normal(0.0, 0.03, (nv, m)) * (rng.random((nv, m)) < 0.3)  # noqa: N806
    gain = rng.uniform(200.0, 1500.0, m)
    bias = rng.uniform(0.0, 50.0, m)
    a_ref = rng.uniform(0.0, 2.0 * load, m)
    tau = R @ (gain * a_ref + bias) + rng.normal(0.0, 1.0, nv)
    return tau, R, gain, bias


def _kkt_check(sol, tau, R, gain, bias, dofs, beta_max, *, gamma, a_min=0.0):  # noqa: N803
    """Independent KKT check in the physical variables x = (a, β).

    Stationarity ∇f + Eᵀλ − μ_lo + μ_hi = 0 with E = [R diag(gain), S]; λ from a least-squares
    fit over the variables strictly inside their bounds (where μ must vanish: complementary
    slackness), then the sign of the implied μ on the variables at a bound.
    """
    nv, m = R.shape
    k = len(dofs)
    S = np.zeros((nv, k))  # noqa: N806
    S[dofs, np.arange(k)] = 1.0
    E = np.hstack([R * gain, S])  # noqa: N806
    x = np.concatenate([sol.activations, sol.reserves])
    grad = np.concatenate([2.0 * sol.activations / m,
                           2.0 * gamma * sol.reserves / (k * beta_max**2)])
    lo = np.concatenate([np.full(m, a_min), -sol.beta_max])
    hi = np.concatenate([np.ones(m), sol.beta_max])
    span = hi - lo
    at_lo = x - lo <= 1e-7 * span
    at_hi = hi - x <= 1e-7 * span
    free = ~(at_lo | at_hi)
    lam, *_ = np.linalg.lstsq(E[:, free].T, -grad[free], rcond=None)
    g = grad + E.T @ lam
    scale = np.abs(grad).max()
    # stationarity (μ = 0) on the free variables
    np.testing.assert_allclose(g[free], 0.0, atol=1e-6 * scale)
    # dual feasibility on the active ones: μ_lo = g ≥ 0, μ_hi = −g ≥ 0
    assert np.all(g[at_lo] >= -1e-6 * scale)
    assert np.all(g[at_hi] <= 1e-6 * scale)
    # primal feasibility
    np.testing.assert_allclose(E @ x, tau - R @ bias, atol=1e-6)
    return at_lo, at_hi


@functools.cache
def _scipy_synthetic(seed: int, load: float, beta_max: float, gamma: float, a_min: float):
    tau, R, gain, bias = _synthetic(seed=seed, load=load)  # noqa: N806
    nv = R.shape[0]
    return _scipy_reference(tau, R, gain, bias, np.arange(nv), np.full(nv, beta_max),
                            gamma=gamma, a_min=a_min)


def _scipy_reference(tau, R, gain, bias, dofs, beta_max, *, gamma, a_min=0.0):  # noqa: N803
    """SLSQP on Eq. (43) in (a, β/βᵐᵃˣ), returning (a, β)."""
    nv, m = R.shape
    k = len(dofs)
    S = np.zeros((nv, k))  # noqa: N806
    S[dofs, np.arange(k)] = beta_max
    E = np.hstack([R * gain, S])  # noqa: N806
    c = tau - R @ bias
    w = np.concatenate([np.full(m, 1.0 / m), np.full(k, gamma / k)])
    res = scipy.optimize.minimize(
        lambda x: float(w @ x**2),
        np.concatenate([np.full(m, 0.1), np.zeros(k)]),
        jac=lambda x: 2.0 * w * x,
        method="SLSQP",
        bounds=[(a_min, 1.0)] * m + [(-1.0, 1.0)] * k,
        constraints=[{"type": "eq", "fun": lambda x: E @ x - c, "jac": lambda x: E}],
        options={"ftol": 1e-12, "maxiter": 1000},
    )
    assert res.success, res.message
    return res.x[:m], beta_max * res.x[m:]


# ---------------------------------------------------------------------- the built problem


def test_built_problem_is_inspectable_and_dpp() -> None:
    tau, R, gain, bias = _synthetic()
    nv, m = R.shape
    dofs = np.array([0, 3, 3, 7])
    bmax = np.array([10.0, 20.0, 30.0, 40.0])
    p = build_redundancy_problem(nv, m, reserve_dofs=dofs, beta_max=bmax,
                                 settings=RedundancySettings(gamma=5.0))
    assert p.cvxpy_problem.is_dpp()
    assert p.cvxpy_problem.is_dcp()
    assert set(p.cvxpy_parameters) == {"A_m", "S_beta", "a_high", "a_low", "rhs", "s_max"}
    p.set_data(tau=tau, R_m=R, gain=gain, bias=bias)
    P, q, A, b, n_eq = p.qp_matrices()  # noqa: N806
    n = m + 4
    assert n_eq == nv and A.shape == (nv + 2 * n, n) and P.shape == (n, n)
    np.testing.assert_allclose(P.diagonal(), np.r_[np.full(m, 2.0 / m), np.full(4, 2 * 5.0 / 4)])
    assert P.nnz == n and not q.any()
    S = np.zeros((nv, 4))  # noqa: N806
    S[dofs, np.arange(4)] = 1.0
    # equilibrium rows, each scaled by its largest coefficient
    E = np.hstack([R @ np.diag(gain), S * bmax])  # noqa: N806
    D = 1.0 / np.abs(E).max(axis=1)  # noqa: N806
    dense = A.toarray()
    np.testing.assert_allclose(dense[:nv], D[:, None] * E, rtol=1e-14)
    np.testing.assert_allclose(np.abs(dense[:nv]).max(axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(b[:nv], D * (tau - R @ bias), rtol=1e-14)
    np.testing.assert_array_equal(dense[nv:nv + n], np.eye(n))
    np.testing.assert_array_equal(dense[nv + n:], -np.eye(n))
    np.testing.assert_array_equal(b[nv:nv + n], 1.0)
    np.testing.assert_array_equal(b[nv + n:], np.r_[np.zeros(m), np.ones(4)])
    params = p.cvxpy_parameters
    np.testing.assert_allclose(params["A_m"].value, dense[:nv, :m], rtol=1e-14)
    np.testing.assert_allclose(params["S_beta"].value, dense[:nv, m:], rtol=1e-14)
    np.testing.assert_allclose(params["rhs"].value, b[:nv], rtol=1e-14)


def test_defaults_are_documented_values() -> None:
    s = RedundancySettings()
    assert s.gamma == DEFAULT_GAMMA == 1e4
    assert DEFAULT_BETA_MAX == 100.0
    p = build_redundancy_problem(3, 4, reserve_dofs=[0, 1, 2])
    np.testing.assert_array_equal(p.beta_max, [100.0, 100.0, 100.0])


def test_beta_max_from_opensim_optimal_forces() -> None:
    """m × the cost of Eq. (43) equals OpenSim's Σ a² + Σ (β / F_opt)² for any (a, β)."""
    rng = np.random.default_rng(4)
    f_opt = np.array([4.0, 8.0, 4.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0])
    m, gamma = 54, 300.0
    bmax = beta_max_for_optimal_force(f_opt, n_muscles=m, gamma=gamma)
    for _ in range(5):
        a = rng.uniform(0.0, 1.0, m)
        beta = rng.normal(0.0, 20.0, f_opt.size)
        ours = a @ a / m + gamma / f_opt.size * np.sum((beta / bmax) ** 2)
        np.testing.assert_allclose(m * ours, a @ a + np.sum((beta / f_opt) ** 2), rtol=1e-12)
    with pytest.raises(InputError, match="optimal force"):
        beta_max_for_optimal_force([1.0, 0.0], n_muscles=m)


# ---------------------------------------------------------------------- optimality


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("load", [0.2, 1.5])
def test_synthetic_kkt_and_scipy(backend: str, load: float) -> None:
    """nv=20, m=50: KKT, SLSQP agreement, residual and bounds; load 1.5 saturates muscles."""
    tau, R, gain, bias = _synthetic(seed=3, load=load)
    nv, m = R.shape
    dofs = np.arange(nv)
    bmax = np.full(nv, 200.0)
    gamma, a_min = 50.0, 0.01
    p = build_redundancy_problem(nv, m, reserve_dofs=dofs, beta_max=bmax,
                                 settings=RedundancySettings(gamma=gamma, a_min=a_min,
                                                             backend=backend))
    sol = solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
    assert sol.status == "solved" and sol.widenings == 0 and sol.iterations > 0
    assert sol.residual <= 1e-6
    assert np.all(sol.activations >= a_min) and np.all(sol.activations <= 1.0)
    assert np.all(np.abs(sol.reserves) <= bmax)
    assert np.all(np.isfinite(sol.activations)) and np.all(np.isfinite(sol.reserves))
    np.testing.assert_allclose(sol.muscle_forces, gain * sol.activations + bias, rtol=1e-14)
    at_lo, at_hi = _kkt_check(sol, tau, R, gain, bias, dofs, bmax, gamma=gamma, a_min=a_min)
    assert at_lo[:m].any()  # the lower bound is active for some muscles
    if load > 1.0:
        assert at_hi[:m].any()  # and the upper one when the load saturates them
    a_ref, beta_ref = _scipy_synthetic(3, load, 200.0, gamma, a_min)
    np.testing.assert_allclose(sol.activations, a_ref, atol=1e-5)
    np.testing.assert_allclose(sol.reserves / bmax, beta_ref / bmax, atol=1e-5)
    cost = sol.activations @ sol.activations / m + gamma / nv * np.sum((sol.reserves / bmax)**2)
    np.testing.assert_allclose(sol.cost, cost, rtol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sparse_support_gives_the_dense_solution(backend: str) -> None:
    tau, R, gain, bias = _synthetic(seed=9, load=0.5)
    nv, m = R.shape
    support = R != 0.0
    settings = RedundancySettings(backend=backend)
    sparse = build_redundancy_problem(nv, m, reserve_dofs=np.arange(nv), support=support,
                                      settings=settings)
    dense = build_redundancy_problem(nv, m, reserve_dofs=np.arange(nv), settings=settings)
    assert sparse.qp_matrices()[2].nnz == support.sum() + nv + 2 * (m + nv)
    assert sparse.cvxpy_problem.is_dpp()
    for scale in (1.0, 0.5, 1.2):
        a = solve(sparse, tau=scale * tau, R_m=R, gain=gain, bias=bias)
        b = solve(dense, tau=scale * tau, R_m=R, gain=gain, bias=bias)
        np.testing.assert_allclose(a.activations, b.activations, atol=1e-8)
        np.testing.assert_allclose(a.reserves, b.reserves, atol=1e-6)
        assert a.residual <= 1e-6
    R_out = R.copy()  # noqa: N806
    R_out[np.nonzero(~support)[0][0], np.nonzero(~support)[1][0]] = 0.01
    with pytest.raises(InputError, match="outside the support"):
        solve(sparse, tau=tau, R_m=R_out, gain=gain, bias=bias)


def test_kkt_check_rejects_a_suboptimal_point() -> None:
    """The independent KKT check fails on the optimum of a different γ (it can fail)."""
    tau, R, gain, bias = _synthetic(seed=3, load=0.2)
    nv, m = R.shape
    bmax = np.full(nv, 200.0)
    p = build_redundancy_problem(nv, m, reserve_dofs=np.arange(nv), beta_max=bmax,
                                 settings=RedundancySettings(gamma=5.0))
    sol = solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
    _kkt_check(sol, tau, R, gain, bias, np.arange(nv), bmax, gamma=5.0)
    with pytest.raises(AssertionError):
        _kkt_check(sol, tau, R, gain, bias, np.arange(nv), bmax, gamma=50.0)


def test_backends_agree() -> None:
    tau, R, gain, bias = _synthetic(seed=5, load=0.4)
    nv, m = R.shape
    sols = [
        solve(build_redundancy_problem(nv, m, reserve_dofs=np.arange(0, nv, 2), beta_max=300.0,
                                       settings=RedundancySettings(backend=b)),
              tau=tau, R_m=R, gain=gain, bias=bias)
        for b in BACKENDS
    ]
    assert [s.solver for s in sols] == ["newton", "clarabel", "clarabel"]
    np.testing.assert_allclose(sols[1].activations, sols[2].activations, atol=1e-7)
    np.testing.assert_allclose(sols[1].reserves, sols[2].reserves, atol=1e-5)
    # The interior point stops 8e-5 short of a lower bound here, the dual Newton method
    # lands on it: the same optimum to Clarabel's accuracy, and a cost no higher.
    for other in sols[1:]:
        np.testing.assert_allclose(sols[0].activations, other.activations, atol=2e-4)
        np.testing.assert_allclose(sols[0].cost, other.cost, rtol=1e-8)
        assert sols[0].cost <= other.cost + 1e-14


@pytest.mark.parametrize("backend", BACKENDS)
def test_compiled_once_and_reused(backend: str) -> None:
    """Re-solving one problem with new data matches fresh problems; nothing is rebuilt."""
    nv, m = 20, 50
    p = build_redundancy_problem(nv, m, reserve_dofs=np.arange(nv),
                                 settings=RedundancySettings(backend=backend))
    handles = []
    for seed in range(4):
        tau, R, gain, bias = _synthetic(seed=seed, load=0.4)
        sol = solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
        fresh = solve(build_redundancy_problem(nv, m, reserve_dofs=np.arange(nv),
                                               settings=RedundancySettings(backend=backend)),
                      tau=tau, R_m=R, gain=gain, bias=bias)
        np.testing.assert_allclose(sol.activations, fresh.activations, atol=1e-12)
        np.testing.assert_allclose(sol.reserves, fresh.reserves, atol=1e-10)
        if backend == "newton":  # warm-started: the same data again need no Newton step
            assert sol.solver == "newton" and sol.iterations > 0
            again = solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
            assert again.iterations == 0
            np.testing.assert_allclose(again.activations, sol.activations, atol=1e-14)
            handles.append(p._A_eq)
        elif backend == "clarabel":
            handles.append(p._clarabel_solver)
        else:
            handles.append(p.cvxpy_problem._cache.param_prog)
    assert handles[0] is not None
    assert all(h is handles[0] for h in handles)


# ---------------------------------------------------------------------- fallback


def _capacity_problem(backend: str, max_widenings: int = 3):
    tau, R, gain, bias = _synthetic(seed=7, nv=6, m=12, load=0.3)
    p = build_redundancy_problem(6, 12, reserve_dofs=np.arange(6), beta_max=100.0,
                                 settings=RedundancySettings(backend=backend,
                                                             max_widenings=max_widenings))
    # Largest DoF-0 force the muscles can give, then 500 N m more than that.
    capacity = np.sum(np.maximum(R[0] * gain, 0.0)) + R[0] @ bias
    return p, R, gain, bias, capacity


@pytest.mark.parametrize("backend", BACKENDS)
def test_out_of_reach_tau_widens_reserves(backend: str) -> None:
    p, R, gain, bias, capacity = _capacity_problem(backend)
    tau = np.zeros(6)
    tau[0] = capacity + 500.0  # needs β₀ ≥ 500 > β^max = 100: one widening (×10)
    sol = solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
    assert sol.status == "solved"
    assert sol.widenings == 1
    np.testing.assert_allclose(sol.beta_max, 1000.0)
    assert sol.reserves[0] >= 500.0 - 1e-6
    assert np.all(np.abs(sol.reserves) <= sol.beta_max)
    assert sol.residual <= 1e-6
    # the fallback is per call: a reachable τ on the same problem needs no widening again
    again = solve(p, tau=0.1 * tau, R_m=R, gain=gain, bias=bias)
    assert again.widenings == 0 and np.all(again.beta_max == 100.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_unreachable_tau_raises_with_status(backend: str) -> None:
    p, R, gain, bias, capacity = _capacity_problem(backend, max_widenings=2)
    tau = np.zeros(6)
    tau[0] = capacity + 1e5  # beyond 100 · 10² N m
    with pytest.raises(RedundancyError, match="infeasible") as info:
        solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
    assert info.value.widenings == 2
    assert "infeasible" in info.value.status
    assert info.value.solve_time_s > 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_failed_solve_is_reported(backend: str) -> None:
    """An iteration limit is a failure too: widened, then raised with its status."""
    tau, R, gain, bias = _synthetic(seed=2)
    p = build_redundancy_problem(20, 50, reserve_dofs=np.arange(20),
                                 settings=RedundancySettings(backend=backend, max_iter=2,
                                                             max_widenings=1))
    with pytest.raises(RedundancyError, match="max_iter") as info:
        solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
    assert info.value.widenings == 1


def test_dof_without_actuation_raises_without_widening() -> None:
    tau, R, gain, bias = _synthetic(seed=1, nv=4, m=8)
    R[3] = 0.0
    tau[3] = 1.0
    p = build_redundancy_problem(4, 8, reserve_dofs=[0, 1, 2],
                                 settings=RedundancySettings(max_widenings=0))
    with pytest.raises(RedundancyError) as info:
        solve(p, tau=tau, R_m=R, gain=gain, bias=bias)
    assert info.value.widenings == 0


# ---------------------------------------------------------------------- MuJoCo arm


def _arm26() -> mujoco.MjModel:
    path = resources.files("tsmc.models").joinpath("arm26.xml")
    if not path.is_file():
        pytest.skip("models/arm26.xml is not there")
    return mujoco.MjModel.from_xml_path(str(path))


@pytest.mark.parametrize("backend", BACKENDS)
def test_arm26_activations_reproduce_tau_in_mujoco(backend: str) -> None:
    """τ from random activations; the solved activations fed back to MuJoCo give τ − Sβ."""
    m = _arm26()
    d = mujoco.MjData(m)
    ids = muscle_ids(m)
    rng = np.random.default_rng(11)
    gamma = DEFAULT_GAMMA
    mujoco.mj_forward(m, d)
    support = moment_arm_support(m, d, ids=ids)
    p = build_redundancy_problem(m.nv, ids.size, reserve_dofs=np.arange(m.nv), support=support,
                                 settings=RedundancySettings(backend=backend, gamma=gamma))
    for _ in range(5):
        d.qpos[:] = m.jnt_range[:, 0] + np.diff(m.jnt_range).ravel() * rng.uniform(0.1, 0.9, 2)
        d.qvel[:] = rng.uniform(-2.0, 2.0, m.nv)
        d.act[:] = rng.uniform(0.0, 0.6, m.na)
        mujoco.mj_forward(m, d)
        tau = d.qfrc_actuator.copy()
        state = muscle_state(m, d, ids=ids)
        sol = solve(p, tau=tau, R_m=state.R_m, gain=state.gain, bias=state.bias)
        assert sol.status == "solved" and sol.residual <= 1e-6
        _kkt_check(sol, tau, state.R_m, state.gain, state.bias, np.arange(m.nv),
                   p.beta_max, gamma=gamma)
        d.act[m.actuator_actadr[ids]] = sol.activations
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qfrc_actuator + sol.reserves, tau, atol=1e-6)
        np.testing.assert_allclose(-d.actuator_force[ids], sol.muscle_forces, rtol=1e-10)
        # muscles reach this τ: reserves stay a small share of it
        assert np.all(np.abs(sol.reserves) <= 0.05 * np.abs(tau) + 0.05)


# ---------------------------------------------------------------------- bad input


def test_bad_input() -> None:
    with pytest.raises(InputError, match="out of range"):
        build_redundancy_problem(3, 4, reserve_dofs=[0, 3])
    with pytest.raises(InputError, match="beta_max"):
        build_redundancy_problem(3, 4, reserve_dofs=[0], beta_max=0.0)
    with pytest.raises(InputError, match="backend"):
        RedundancySettings(backend="osqp")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="a_min"):
        RedundancySettings(a_min=1.0)
    with pytest.raises(InputError, match="widen_factor"):
        RedundancySettings(widen_factor=1.0)
    p = build_redundancy_problem(3, 4, reserve_dofs=[0, 1, 2])
    good = dict(tau=np.zeros(3), R_m=np.zeros((3, 4)), gain=np.ones(4), bias=np.zeros(4))
    with pytest.raises(InputError, match="R_m"):
        solve(p, **{**good, "R_m": np.zeros((4, 3))})
    with pytest.raises(InputError, match="tau"):
        solve(p, **{**good, "tau": np.array([0.0, np.nan, 0.0])})


@pytest.mark.parametrize("backend", ["clarabel", "cvxpy"])
def test_activation_bounds_are_honoured_by_both_backends(backend):
    rng = np.random.default_rng(11)
    nv, m = 4, 10
    R = rng.normal(scale=0.03, size=(nv, m))
    gain = rng.uniform(200.0, 800.0, m)
    bias = np.zeros(m)
    tau = R @ (gain * rng.uniform(0.2, 0.6, m))
    problem = build_redundancy_problem(
        nv, m, reserve_dofs=np.arange(nv), settings=RedundancySettings(backend=backend)
    )
    low, high = np.full(m, 0.3), np.full(m, 0.35)
    problem.set_activation_bounds(low, high)
    sol = solve(problem, tau=tau, R_m=R, gain=gain, bias=bias)
    assert np.all(sol.activations >= low - 1e-7) and np.all(sol.activations <= high + 1e-7)
    with pytest.raises(InputError):
        problem.set_activation_bounds(high, low)
