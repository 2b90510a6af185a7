"""Optimisation inverse kinematics: per-frame weighted marker least squares.

For every frame the solver minimises the weighted marker and coordinate objective
``E(u) = ‖r(u)‖²`` of an :class:`tsmc.solvers.ik_opt_problem.OptIkProblem` (built by
:func:`tsmc.solvers.ik_opt_problem.build_problem`) over the independent coordinates ``u``.

**Constraints exactly.** Joint (polycoef) equalities are eliminated by the problem (``q(u)``
and ``J G``). Closed loops (``connect``/``weld`` equalities): each step solves the
linearised problem subject to ``J_c G Δu = −φ`` (KKT system), and every accepted iterate
is projected back onto φ(q) = 0 (:meth:`~tsmc.solvers.ik_opt_problem.OptIkProblem.project`).
Joint limits of independent coordinates (``jnt_limited``) are enforced by an active set:
coordinates that a step would push through a limit are fixed at it and the step is solved
again for the others.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve, lapack

from tsmc.errors import InputError, SolverError
from tsmc.model.coupling import default_qpos
from tsmc.solvers.ik_opt_problem import OptIkProblem

__all__ = [
    "FrameSolution",
    "Linearisation",
    "OptIkConfig",
    "OptIkResult",
    "constraint_violation",
    "solve_frame",
    "solve_trajectory",
]

_RELATIVE_DECREASE = 1e-12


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
        problem: From :func:`~tsmc.solvers.ik_opt_problem.build_problem`.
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
    terms = problem.frame_terms(targets)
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
        r, J = problem.evaluate(qpos, terms)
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
            r_new, J_new = problem.evaluate(trial, terms)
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
        problem: From :func:`~tsmc.solvers.ik_opt_problem.build_problem`.
        targets: ``(T, K, 3)`` [m] marker positions (NaN: missing).
        qpos_start: Start of the first frame (default:
            :func:`tsmc.model.coupling.default_qpos`).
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
