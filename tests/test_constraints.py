"""Constraint projections (Model-A, Model-B) against SVD constructions and the KKT system."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from itsc_models import (
    CHAIN_POLY,
    CLOSED_CHAIN,
    CONSTRAINED_MODELS,
    TWO_LINK_ABSOLUTE,
    WELD_FREE,
    absolute_state,
    hard_forward_dynamics,
    random_state,
)

from tsmc.errors import InputError, UnknownNameError
from tsmc.plant import ConstraintModel, Plant, pinv, project
from tsmc.plant.constraints import constraint_inertia, pivoted_cholesky_pinv
from tsmc.plant.stepping import hard_accelerations, project_state, rk4_step

MODELS = CONSTRAINED_MODELS


def _states(name: str, plant: Plant, count: int, seed: int):
    """States consistent with the constraints' redundancy (manifold states where needed)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        if name == "two_link_absolute":
            yield absolute_state(rng.uniform(-2, 2, 2), rng.normal(size=2))
        elif name == "closed_chain":
            t, w = rng.uniform(-1, 1), rng.normal()
            yield np.array([t, -t, t]), np.array([w, -w, w])  # q1, q3, q2 (parallelogram)
        else:
            yield random_state(plant.model, rng)


@pytest.fixture(params=sorted(MODELS))
def case(request):
    plant = Plant.from_xml_string(MODELS[request.param])
    return request.param, plant


def test_closed_chain_states_lie_on_the_manifold():
    plant = Plant.from_xml_string(CLOSED_CHAIN)
    for q, qd in _states("closed_chain", plant, 3, 0):
        plant.set_state(q, qd)
        np.testing.assert_allclose(plant.phi, 0.0, atol=1e-12)
        np.testing.assert_allclose(plant.J_c @ qd, 0.0, atol=1e-12)


def test_hard_accelerations_solve_the_kkt_system(case):
    """The stepping's q̈ (without N_cᵀ) against a KKT solve and Model-A's projection."""
    name, plant = case
    rng = np.random.default_rng(11)
    for q, qd in _states(name, plant, 3, 4):
        plant.set_state(q, qd)
        tau = rng.normal(size=plant.nv)
        qdd = hard_accelerations(plant, tau)
        qdd_ref, _ = hard_forward_dynamics(plant.M, plant.f, plant.J_c, plant.b, tau)
        np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(qdd, project(plant, "A").accelerations(tau), rtol=1e-10,
                                   atol=1e-10)
        np.testing.assert_allclose(plant.J_c @ qdd, plant.b, atol=1e-8)


def test_rk4_step_from_the_projected_state_needs_no_second_set_state(case):
    """A step that starts where :func:`project_state` left the plant (``at_start``) equals,
    to the last digit, the step that sets that state again."""
    name, plant = case
    rng = np.random.default_rng(3)
    for q, qd in _states(name, plant, 2, 9):
        tau = rng.normal(size=plant.nv)
        q0, v0, _, _ = project_state(plant, q, qd, tolerance=1e-12)
        placed = rk4_step(plant, q0, v0, tau, 1e-3, at_start=True)
        again = rk4_step(plant, q0, v0, tau, 1e-3)
        for got, expected in zip(placed, again, strict=True):
            np.testing.assert_array_equal(got, expected)


def test_projectors_against_svd_null_space(case):
    name, plant = case
    for q, qd in _states(name, plant, 3, 1):
        plant.set_state(q, qd)
        J, M = plant.J_c, plant.M
        Z = scipy.linalg.null_space(J, rcond=1e-9)  # orthonormal basis of N(J_c)
        a = project(plant, "A")
        bb = project(plant, "B")
        eye = np.eye(plant.nv)
        for proj in (a, bb):
            N_T = proj.N_c_T
            np.testing.assert_allclose(N_T @ N_T, N_T, atol=1e-9)  # idempotent
            np.testing.assert_allclose(J @ N_T.T, 0.0, atol=1e-9)  # J_c N_c = 0
            assert np.isfinite(N_T).all() and np.isfinite(proj.b_c).all()
        # Model-A: J_c M⁻¹ N_cᵀ = 0 and N_cᵀ = M Z (Zᵀ M Z)⁻¹ Zᵀ (M-orthogonal projector)
        np.testing.assert_allclose(J @ np.linalg.solve(M, a.N_c_T), 0.0, atol=1e-9)
        expected_a = M @ Z @ np.linalg.solve(Z.T @ M @ Z, Z.T)
        np.testing.assert_allclose(a.N_c_T, expected_a, atol=1e-8)
        # Model-B: N'_c = Z Zᵀ, symmetric
        np.testing.assert_allclose(bb.N_c_T, Z @ Z.T, atol=1e-9)
        # Λ_c against numpy's pseudo-inverse of J M⁻¹ Jᵀ
        A_c = J @ np.linalg.solve(M, J.T)
        np.testing.assert_allclose(a.Lambda_c, np.linalg.pinv(A_c, rcond=1e-9, hermitian=True),
                                   rtol=1e-7, atol=1e-7 * np.abs(a.Lambda_c).max())
        assert a.rank == bb.rank == np.linalg.matrix_rank(J, tol=1e-9)
        # M' = M + N M − (N M)ᵀ is invertible
        np.testing.assert_allclose(bb.M, M + bb.N_c_T @ M - (bb.N_c_T @ M).T, atol=1e-12)
        np.testing.assert_allclose(bb.solve(bb.M @ eye[0]), eye[0], atol=1e-9)
        np.testing.assert_allclose(bb.solve(bb.M.T @ eye[1], transpose=True), eye[1], atol=1e-9)


@pytest.mark.parametrize("model", ["A", "B"])
def test_projected_dynamics_match_kkt(case, model):
    name, plant = case
    rng = np.random.default_rng(2)
    for q, qd in _states(name, plant, 3, 2):
        plant.set_state(q, qd)
        proj = project(plant, model)
        tau = rng.normal(size=plant.nv) * 3
        qdd_ref, lam_ref = hard_forward_dynamics(plant.M, plant.f, plant.J_c, plant.b, tau)
        qdd = proj.accelerations(tau)
        np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(plant.J_c @ qdd, plant.b, atol=1e-8)
        tau_c, lam = proj.constraint_forces(tau)
        # τ_c = J_cᵀ λ, unique even when λ is not; closes M q̈ + f = τ − τ_c
        np.testing.assert_allclose(tau_c, plant.J_c.T @ lam_ref, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(plant.J_c.T @ lam, tau_c, atol=1e-8)
        np.testing.assert_allclose(plant.M @ qdd + plant.f, tau - tau_c, atol=1e-7)
        # τ_c in the range of J_cᵀ
        coeffs = np.linalg.lstsq(plant.J_c.T, tau_c, rcond=None)[0]
        np.testing.assert_allclose(plant.J_c.T @ coeffs, tau_c, atol=1e-8)


def test_model_a_and_b_give_the_same_constraint_forces(case):
    name, plant = case
    rng = np.random.default_rng(3)
    for q, qd in _states(name, plant, 3, 3):
        plant.set_state(q, qd)
        tau = rng.normal(size=plant.nv)
        a, b = project(plant, "A"), project(plant, "B")
        np.testing.assert_allclose(a.accelerations(tau), b.accelerations(tau), atol=1e-8)
        np.testing.assert_allclose(a.constraint_forces(tau)[0], b.constraint_forces(tau)[0],
                                   atol=1e-7)
        # both models share the constrained inverse inertia M⁻¹ N_cᵀ = M'⁻¹ N'_c, which is
        # symmetric (what lets the task recursion use symmetric pseudo-inverses)
        G_a, G_b = a.solve(a.N_c_T), b.solve(b.N_c_T)
        np.testing.assert_allclose(G_a, G_b, atol=1e-9)
        np.testing.assert_allclose(G_b, G_b.T, atol=1e-9)


def test_redundant_connects_give_minimum_norm_multipliers():
    plant = Plant.from_xml_string(TWO_LINK_ABSOLUTE)
    plant.set_state(*absolute_state(np.array([0.3, 0.8]), np.array([0.5, 1.0])))
    tau = np.random.default_rng(4).normal(size=plant.nv)
    for model in ("A", "B"):
        proj = project(plant, model)
        assert proj.rank == 10 and proj.nc == 12
        tau_c, lam = proj.constraint_forces(tau)
        # λ ⟂ N(J_cᵀ): the minimum-norm multipliers
        null = scipy.linalg.null_space(plant.J_c.T, rcond=1e-9)
        assert null.shape[1] == 2
        np.testing.assert_allclose(null.T @ lam, 0.0, atol=1e-8)


def test_unconstrained_model_ignores_constraints():
    plant = Plant.from_xml_string(CHAIN_POLY)
    rng = np.random.default_rng(5)
    plant.set_state(*random_state(plant.model, rng))
    proj = project(plant, "none")
    tau = rng.normal(size=plant.nv)
    np.testing.assert_allclose(proj.accelerations(tau), np.linalg.solve(plant.M, tau - plant.f),
                               atol=1e-10)
    tau_c, lam = proj.constraint_forces(tau)
    assert lam.shape == (0,) and not tau_c.any()
    np.testing.assert_array_equal(proj.N_c_T, np.eye(plant.nv))


@pytest.mark.parametrize("model", ["A", "B"])
def test_baumgarte_terms_enter_the_constraint_acceleration(model):
    plant = Plant.from_xml_string(WELD_FREE)
    rng = np.random.default_rng(6)
    plant.set_state(*random_state(plant.model, rng))
    alpha, beta = 5.0, 7.0
    proj = project(plant, model, alpha=alpha, beta=beta)
    target = plant.b - 2 * alpha * plant.J_c @ plant.qd - beta**2 * plant.phi
    np.testing.assert_allclose(proj.b, target, atol=1e-12)
    tau = rng.normal(size=plant.nv)
    qdd_ref, _ = hard_forward_dynamics(plant.M, plant.f, plant.J_c, target, tau)
    np.testing.assert_allclose(proj.accelerations(tau), qdd_ref, rtol=1e-8, atol=1e-8)


def test_pinv_matches_numpy_and_handles_degenerate_input():
    rng = np.random.default_rng(7)
    a = rng.normal(size=(5, 3)) @ rng.normal(size=(3, 7))  # rank 3
    inv, rank = pinv(a)
    assert rank == 3
    np.testing.assert_allclose(inv, np.linalg.pinv(a, rcond=1e-9), atol=1e-10)
    assert pinv(np.zeros((0, 4)))[0].shape == (4, 0)
    psd = a @ a.T  # 5×5 of rank 3
    sym_inv, sym_rank = pinv(psd, hermitian=True)
    assert sym_rank == 3
    np.testing.assert_allclose(sym_inv, np.linalg.pinv(psd, rcond=1e-9, hermitian=True),
                               atol=1e-10)
    spd = psd + np.eye(5)  # full rank: the Cholesky path, a⁺ = a⁻¹
    spd_inv, spd_rank = pinv(spd, hermitian=True)
    assert spd_rank == 5
    np.testing.assert_allclose(spd_inv, np.linalg.inv(spd), rtol=1e-10, atol=1e-12)
    # a reference scale turns round-off into rank 0
    noise = 1e-14 * rng.normal(size=(3, 3))
    assert pinv(noise @ noise.T, hermitian=True)[1] == 3
    assert pinv(noise @ noise.T, hermitian=True, scale=1.0)[1] == 0
    zero_inv, zero_rank = pinv(np.zeros((2, 2)))
    assert zero_rank == 0 and not zero_inv.any()


@pytest.mark.parametrize("seed", range(4))
def test_low_rank_psd_pinv_by_pivoted_cholesky_matches_the_eigen_cut(seed: int):
    """Over-determined task levels (72 rows of rank 23): the pivoted-Cholesky path gives the
    eigen-decomposition's rank and pseudo-inverse; an unclear rank falls back to it."""
    rng = np.random.default_rng(seed)
    factor = rng.normal(size=(72, 23)) @ rng.normal(size=(23, 29)) * 10.0 ** rng.uniform(-3, 3)
    a = factor @ factor.T
    fast = pivoted_cholesky_pinv(a, rtol=1e-9, scale=0.0)
    assert fast is not None and fast[1] == 23
    w, v = np.linalg.eigh(a)
    kept = w > 1e-9 * w[-1]
    reference = (v[:, kept] / w[kept]) @ v[:, kept].T
    np.testing.assert_allclose(fast[0], reference, rtol=0, atol=1e-11 * np.abs(reference).max())
    inv, rank = pinv(a, hermitian=True)
    assert rank == 23
    np.testing.assert_array_equal(inv, fast[0])
    # eigenvalues spread across the cut-off (1e-6 ... 1e-12 of the largest): no clear rank
    basis, _ = np.linalg.qr(rng.normal(size=(12, 12)))
    spread = (basis * np.logspace(0, -12, 12)) @ basis.T
    assert pivoted_cholesky_pinv(spread, rtol=1e-9, scale=0.0) is None
    assert pinv(spread, hermitian=True)[1] == int(np.sum(np.logspace(0, -12, 12) > 1e-9))


def test_constraint_model_parsing():
    assert ConstraintModel.parse("a") is ConstraintModel.A
    assert ConstraintModel.parse(" NONE ") is ConstraintModel.NONE
    with pytest.raises(UnknownNameError, match="model 'C' is unknown; valid: none, A, B"):
        ConstraintModel.parse("C")
    plant = Plant.from_xml_string(CHAIN_POLY)
    plant.set_state(plant.model.qpos0, np.zeros(plant.nv))
    with pytest.raises(InputError, match="alpha=-1"):
        project(plant, "A", alpha=-1.0)


def test_constraint_inertia_keeps_constraints_of_very_different_inertias():
    """A row through a body 1e12 times lighter than the rest: cond(J M⁻¹ Jᵀ) > 1e10 is above
    the plain pseudo-inverse's 1/rtol, which drops the heavy rows; the equilibrated inverse
    keeps them all and equals the inverse; on a redundant set it is a symmetric reflexive
    generalized inverse whose correction is the least M-norm one, as the SVD's."""
    rng = np.random.default_rng(3)
    masses = np.array([1.0, 2.0, 1e-12, 3.0, 1.5])
    J = rng.normal(size=(3, 5))
    J[2] = [0.0, 0.0, 1.0, 0.0, 0.0]  # a row on the light coordinate alone
    J[1, 2] = 0.0
    J[0, 2] = 0.0
    A = (J / masses) @ J.T
    assert np.linalg.cond(A) > 1e10
    _, plain_rank = pinv(A, hermitian=True)
    Lambda, rank = constraint_inertia(A)
    assert plain_rank < 3 and rank == 3
    np.testing.assert_allclose(Lambda @ A, np.eye(3), atol=1e-6)
    redundant = np.vstack([J, J[0] + J[1]])  # four rows of rank 3
    A4 = (redundant / masses) @ redundant.T
    G, rank4 = constraint_inertia(A4)
    assert rank4 == 3
    np.testing.assert_allclose(G, G.T, atol=0)
    scale = np.abs(A4).max()
    np.testing.assert_allclose(A4 @ G @ A4, A4, atol=1e-7 * scale)
    residual = redundant @ rng.normal(size=5)  # consistent: in the range of the rows
    delta = (redundant.T / masses[:, None]) @ (G @ residual)
    np.testing.assert_allclose(redundant @ delta, residual, atol=1e-8 * np.abs(residual).max())
    # least M-norm solution of redundant @ x = residual, independently: x = M^-1/2 (J M^-1/2)^+ r
    root = 1.0 / np.sqrt(masses)
    least = root * (np.linalg.pinv(redundant * root, rcond=1e-14) @ residual)
    np.testing.assert_allclose(delta, least, rtol=1e-6, atol=1e-9 * np.abs(least).max())
