"""RRA's tracking loop: :func:`simulate_rra` (OpenSim's CMC with the non-fast target).

Every control interval [t_k, t_k + Δ] (Δ = ``cmc_time_window``), at the state (q_k, q̇_k):

1. the tracking law gives the desired accelerations of the tracked coordinates for the
   end of the interval, q̈*_j = q̈_d,j(t_k + Δ) + k_v,j (q̇_d,j − q̇_j) + k_p,j (q_d,j − q_j)
   with the errors at t_k (OpenSim's ``CMC_Joint``);
2. the accelerations are an affine function of the actuator forces, q̈ = A f + a₀, with
   the external loads at the interval's midpoint
   (:func:`~tsmc.pipelines.rra.dynamics.affine_dynamics`);
3. the forces minimise Σ (f / F_opt)² + Σ w (q̈ − q̈*)² within their bounds
   (:func:`~tsmc.pipelines.rra.target.solve_target`): unlike joint-space CMC, where the
   root's residuals are whatever the tracked accelerations need, weak residuals (small
   F_opt) are expensive, so the kinematics deviate a little from the motion instead;
4. the state advances by ``steps`` steps of h = Δ / steps with the generalized forces of
   step 2 held, B f + τ_e (as the CMC loop holds the loads: re-evaluated at each step, a
   ground reaction whose point stays fixed in the ground acts as a spring on the light
   foot segments): q ← q ⊕ h (q̇ + h q̈ / 2), then q̇ ← q̇ + h q̈, with q̈(q, q̇)
   re-evaluated at each later step's state
   (:func:`~tsmc.pipelines.rra.dynamics.accelerations`; Baumgarte's stabilisation keeps
   it on the constraints). OpenSim integrates with an error-controlled Runge–Kutta–Merson
   method; the measured effect of ``steps`` is in ``examples/benchmarks/README.md``.

OpenSim evaluates step 2 at a state predicted for t_k + Δ and ramps the controls linearly
over the interval; with RRA's Δ = 1 ms both are O(Δ) differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control.divergence import check_coordinate_errors, check_forces, check_state
from tsmc.pipelines.rra.dynamics import ActuatorMatrix, accelerations, affine_dynamics
from tsmc.pipelines.rra.problem import RraProblem
from tsmc.pipelines.rra.target import ForceTarget, solve_target
from tsmc.plant import Plant

__all__ = ["TrackedRun", "simulate_rra"]


@dataclass(frozen=True, eq=False)
class TrackedRun:
    """The tracking loop sampled at the control times t_k (K intervals, K + 1 samples).

    Attributes:
        time: ``(T,)`` [s].
        q: ``(T, nq)``; u: ``(T, nv)`` generalized positions and velocities.
        force: ``(T, k)`` actuator forces applied over [t_k, t_k + Δ] [N, N m] (the last
            computed, not applied).
        position_error: ``(T, n)`` q_d − q of the tracked coordinates [m, rad].
        bounded: ``(T,)`` True where a force bound was active.
        constraint_violation: ``(T,)`` max |φ| [m, rad].
    """

    time: NDArray[np.float64]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    force: NDArray[np.float64]
    position_error: NDArray[np.float64]
    bounded: NDArray[np.bool_]
    constraint_violation: NDArray[np.float64]


def simulate_rra(problem: RraProblem, plant: Plant) -> TrackedRun:
    """Track the motion over the problem's K intervals (module docstring).

    Args:
        problem: From :func:`~tsmc.pipelines.rra.problem.prepare_rra`.
        plant: The plant to track on (the adjusted model; its state is overwritten).

    Raises:
        DivergenceError: A non-finite or runaway state, or a coordinate error beyond
            :data:`~tsmc.control.divergence.ERROR_LIMITS`
            (:mod:`tsmc.control.divergence`).
    """
    cmc = problem.cmc
    acts, loads = cmc.actuators, cmc.loads
    dt = problem.config.time_window
    steps = problem.config.steps
    h = dt / steps
    K = cmc.intervals  # noqa: N806
    times = cmc.t0 + dt * np.arange(K + 1)
    x, v, _ = problem.spline(times)
    # the motion's end bounds the look-ahead of the last interval
    ahead = np.minimum(times + dt, problem.spline.end)
    _, _, a_ahead = problem.spline(ahead)
    rec_q, rec_u = np.zeros((K + 1, plant.nq)), np.zeros((K + 1, plant.nv))
    rec_f = np.zeros((K + 1, acts.dofs.size))
    rec_e = np.zeros((K + 1, problem.tracked.size))
    bounded = np.zeros(K + 1, dtype=bool)
    violation = np.zeros(K + 1)
    matrix = ActuatorMatrix(plant, acts)
    t_loads = np.append(times[:-1] + 0.5 * dt, times[-1])  # interval midpoints
    sampled = None if loads is None else loads.samples(t_loads)
    q, qd = cmc.q0.copy(), cmc.v0.copy()
    for k in range(K + 1):
        check_state(plant.model, float(times[k]), q, qd)
        plant.set_state(q, qd)
        B = matrix(plant)  # noqa: N806
        external = np.zeros(plant.nv) if loads is None else loads.generalized_force(
            plant, float(t_loads[k]), sampled=sampled[k])
        dyn = affine_dynamics(plant, B, external, cmc.dependent, cmc.independent, h)
        error = x[k] - q[problem.tracked_qpos]
        check_coordinate_errors(plant.model, float(times[k]), error, problem.tracked)
        desired = a_ahead[k] + problem.kv * (v[k] - qd[problem.tracked]) + problem.kp * error
        solution = solve_target(ForceTarget(
            dyn.A[problem.tracked], dyn.a0[problem.tracked], desired, problem.weight,
            acts.optimal_force, problem.lower, problem.upper))
        rec_q[k], rec_u[k], rec_f[k], rec_e[k] = q, qd, solution.force, error
        bounded[k] = solution.bounded
        violation[k] = float(np.max(np.abs(plant.phi), initial=0.0))
        if k == K:
            break
        qdd = dyn.A @ solution.force + dyn.a0
        applied = B @ solution.force + external
        for i in range(steps):
            if i:
                plant.set_state(q, qd)
                qdd = accelerations(plant, applied, cmc.dependent, cmc.independent, h)
            check_forces(plant.model, float(times[k]) + i * h, qdd, "the acceleration")
            q = q.copy()
            mujoco.mj_integratePos(plant.model, q, qd + 0.5 * h * qdd, h)
            qd = qd + h * qdd
    return TrackedRun(times, rec_q, rec_u, rec_f, rec_e, bounded, violation)
