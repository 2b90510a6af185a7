"""The TSCMC and joint-space CMC control loop: :func:`simulate_cmc`.

Every control interval Δ (default 10 ms) starting at t_k, on a
:class:`~tsmc.pipelines.cmc.problem.CmcProblem`:

1. the plant is set to (q_k, q̇_k) with the external loads of t_k in f (Eq. 8), and the
   tracking law, Eq. (35), with the prioritized constrained controller (Algorithm 1,
   Eqs. 31–33; tasks of equal priority stacked into one level,
   :func:`~tsmc.control.priority.solve_priority`) gives the tracking errors of t_k and
   the accelerations q̈_k (:func:`~tsmc.control.loop.control_step`);
2. **look-ahead**: the plant is set to the state predicted for the interval's midpoint,
   (q̂, q̂̇) = (q_k ⊕ (q̇_k Δ/2 + q̈_k Δ²/8), q̇_k + q̈_k Δ/2) (:func:`predicted_state`),
   with the external loads of t_k + Δ/2, and the controller evaluated there at
   t_k + Δ/2 (the desired accelerations of that time, with the tracking errors of t_k)
   gives the generalized forces τ of the interval on every DoF, the root (pelvis)
   included. τ and the loads are held over the interval, so the interval's accelerations
   are those of its midpoint, which equal their mean over the interval to O(Δ²): the
   desired motion's jerk leaves no bias. Planned for the interval's end t_k + Δ (OpenSim
   CMC's target time, whose controls then ramp between nodes), a held τ runs ahead of the
   desired accelerations by the jerk × Δ/2 throughout the interval, the feedback settles
   on a tracking error that undoes it, and the residuals carry m × jerk × Δ/2 (at heel
   strike about 8 N on the pelvis of a 73 kg model at Δ = 10 ms);
3. *muscles*: the redundancy problem, Eq. (43), splits τ into muscle activations a* and
   reserve/residual forces β (:mod:`tsmc.solvers.redundancy`, built once, warm-started),
   written in independent coordinates, Zᵀ (R_m f + S β) = Zᵀ τ
   (:mod:`tsmc.plant.reduction`); each activation is bounded by the range the activation
   dynamics can reach from its current value by t_k + Δ
   (:meth:`~tsmc.plant.activation.ActivationDynamics.reachable`: with [0, 1] instead the
   plan asks for activations that are not delivered and the model drifts from its goals),
   and the muscles' gains, biases and moment arms are taken at the state predicted for the
   interval's midpoint (step 2's state) with the fibre state of t_k;
   *torque*: τ is applied as ideal generalized forces;
4. the excitations that take the activations to a* by t_k + Δ are found by inverting
   MuJoCo's activation dynamics (:mod:`tsmc.plant.activation`);
5. the plant is stepped ``steps_per_interval`` times from (q_k, q̇_k) with the
   hard-constrained RK4 stepper (:mod:`tsmc.plant.stepping`): muscle forces
   R_m(q) (gain(L, V) ∘ a + bias(L)) are re-evaluated at every stage with the step's
   activation (MuJoCo's convention, :class:`StageForces`); the reserves add, at every
   stage, what the muscles fall short of their plan (:class:`ReserveFeedback`;
   ``reserve_feedback=False`` holds β* instead); τ (torque actuation) and the generalized
   force of the external loads are held over the interval; the activation advances by
   MuJoCo's Euler step after each step. OpenSim's muscles instead hold the tendon force
   of each step's start over its stages (:mod:`tsmc.pipelines.cmc.fibers`) and take
   steps of up to 10 ms (one per interval of 10 ms), within which the activation takes
   Euler steps no longer than its shortest time constant, 0.5 t_act
   (:meth:`~tsmc.plant.activation.ActivationDynamics.euler_steps`; 5 ms for Thelen's
   t_act = 10 ms); the inversion of step 4 is of those Euler steps.

Records. The state, tracking errors, activations and excitations are those of t_k. The
forces (τ, reserves, residuals) of t_k are the mean of the two intervals around it (each
interval's plan, with the mean of the reserves applied under feedback: values of its
midpoint), :func:`centred_to_grid`; those of t_0 are the controller's at the initial
state, where the run starts in the activations that meet them, and those of the last
time extrapolate the last two intervals' linearly.

Reserve feedback. Over an interval the muscles do not deliver the generalized force that
Eq. (43) planned: their activations move from a(t_k) towards a* with the activation
dynamics (deactivation takes tens of ms), and with MuJoCo's rigid tendons the whole path
velocity reaches the fibres, so the force–velocity curve changes the force as soon as the
joints accelerate. Holding β* then lets the tracking errors grow although every solve
meets Zᵀ τ exactly. Per stage the shortfall Zᵀ (R_m f_planned − R_m f(a(t), x(t))) on each
reserve DoF is therefore added to β* (clipped to βᵐᵃˣ, or to the widened bound): muscles
stay the prime movers and the reserves take only the within-interval shortfall, which the
report gives (``reserve_feedback_max_Nm``: largest interval mean of applied − planned).
Held loads. Measured loads are data, sampled once per interval like the goals: their
generalized force Jᵀ(q) [M; F] is taken from the data at the interval's midpoint, with
the point and Jacobian at the predicted state (q̂, q̂̇), the loads the interval's forces
were planned with, and held over the interval. Re-evaluated at every stage, a ground reaction
whose point stays fixed in the ground acts as a spring on the light foot segments, and
with held actuation the stance foot diverges.

Failures: when Eq. (43) fails even after widening the reserve bounds, the interval is
counted in ``so_failures`` with its time, the activations are kept and the reserves take
Zᵀ τ − R f (projected onto the reserve DoFs): never silently.

The measurements behind these choices are in ``examples/benchmarks/README.md``
(TSCMC design measurements).
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control.divergence import check_errors, check_forces
from tsmc.control.levels import LevelRows, error_layout
from tsmc.control.loop import StepLoop, control_step
from tsmc.model.coordinates import qpos_labels
from tsmc.pipelines.cmc.actuators import residuals_as_actuators
from tsmc.pipelines.cmc.config import PROJECTION_TOLERANCE
from tsmc.pipelines.cmc.fibers import FiberMuscles
from tsmc.pipelines.cmc.problem import CmcProblem
from tsmc.pipelines.cmc.result import CmcResult
from tsmc.plant import ConstraintModel, Plant
from tsmc.plant.activation import ActivationDynamics
from tsmc.plant.mujoco_compat import object_names
from tsmc.plant.muscles import (
    moment_arm_support,
    muscle_generalized_force,
    muscle_state,
)
from tsmc.plant.reduction import constraint_columns, null_basis
from tsmc.solvers.redundancy import (
    RedundancyError,
    RedundancySettings,
    build_redundancy_problem,
    solve,
)

__all__ = [
    "ReserveFeedback",
    "StageForces",
    "default_steps",
    "simulate_cmc",
]


def simulate_cmc(problem: CmcProblem) -> CmcResult:
    """Simulate a prepared problem over its K control intervals: per interval the tracking
    law and prioritized controller (τ), with muscles Eq. (43) (a*, β*) and the excitations
    reaching a*, then ``steps_per_interval`` hard-constrained RK4 steps.

    Args:
        problem: From :func:`~tsmc.pipelines.cmc.problem.prepare_cmc` (its plant's state
            is overwritten).

    Returns:
        The run sampled at the K + 1 control times t0 + k Δ.

    Raises:
        SolverError: The state cannot be projected onto the constraints.
        DivergenceError: A non-finite or runaway state, or a task error beyond
            :data:`~tsmc.control.divergence.ERROR_LIMITS`.
        InputError: A time outside the data of the external loads.
    """
    cfg = problem.config
    plant = problem.plant
    model = plant.model
    nq, nv = plant.nq, plant.nv
    c_model = ConstraintModel.parse(cfg.constraint_model)
    acts = problem.actuators
    loads = problem.loads
    muscles_on = cfg.actuation == "muscles"
    ids = problem.muscles if muscles_on else np.zeros(0, dtype=np.int64)
    m = int(ids.size)
    dyn = ActivationDynamics.from_model(model, ids) if muscles_on else None
    fibers = problem.fibers if muscles_on else None
    n_steps = cfg.steps_per_interval or default_steps(cfg.control_interval, dyn,
                                                      fibers=fibers is not None)
    h = cfg.control_interval / n_steps
    # the activation's Euler steps: MuJoCo's muscles take one per integration step (their
    # force uses the activation of the step's start); OpenSim's muscles hold the tendon
    # force over a step, so their activation takes as many as its time constants need
    substeps = dyn.euler_steps(h) if fibers is not None else 1
    h_act, n_act = h / substeps, n_steps * substeps
    K = problem.intervals  # noqa: N806
    T = K + 1  # noqa: N806
    times = problem.t0 + cfg.control_interval * np.arange(T)
    ind, dep = problem.independent, problem.dependent
    reduced = {int(d): i for i, d in enumerate(ind)}
    reserve_rows = np.array([reduced[int(d)] for d in acts.dofs], dtype=np.int64)
    S = np.zeros((nv, acts.dofs.size))  # noqa: N806
    independent_basis = np.eye(nv)[:, ind]  # Z without constraints
    S[acts.dofs, np.arange(acts.dofs.size)] = 1.0

    plant.set_state(problem.q0, problem.v0)
    if muscles_on:
        support = moment_arm_support(model, plant.data, ids=ids)
        if dep.size:
            # Zᵀ R_m: an independent DoF also collects the moment arms about the dependent
            # DoFs when a constraint row involves it
            coupling = np.zeros((nv, ind.size), dtype=bool)
            coupling[ind, np.arange(ind.size)] = True
            coupling[dep] = constraint_columns(plant)[ind][None, :]
            support = (coupling.T.astype(float) @ support.astype(float)) > 0.0
        qp = build_redundancy_problem(
            ind.size, m, reserve_dofs=reserve_rows, beta_max=acts.beta_max, support=support,
            settings=RedundancySettings(gamma=cfg.gamma))

    labels, parts = error_layout(problem.levels)
    level_rows = [LevelRows(plant, level) for level in problem.levels]
    # the goals and loads of every control time and interval midpoint, evaluated at once
    midpoints = times[:-1] + cfg.control_interval / 2
    for rows in level_rows:
        rows.prefetch(np.concatenate([times, midpoints]))
    if loads is not None:
        sampled_at, sampled_mid = loads.samples(times), loads.samples(midpoints)
    rec_q, rec_u = np.zeros((T, nq)), np.zeros((T, nv))
    rec_act, rec_exc, rec_fm = np.zeros((T, m)), np.zeros((T, m)), np.zeros((T, m))
    rec_beta, rec_tau = np.zeros((T, acts.dofs.size)), np.zeros((T, nv))
    rec_plan = np.zeros_like(rec_beta)
    rec_err = np.zeros((T, len(labels)))
    violation = np.zeros(T)
    widenings = np.zeros(T, dtype=np.int64)
    interior_point_solves = 0
    failures: list[float] = []
    timing = dict.fromkeys(("controller", "redundancy", "activation", "integration"), 0.0)

    act = np.zeros(m)
    plant.set_state(problem.q0, problem.v0)
    violation[0] = float(np.max(np.abs(plant.phi), initial=0.0))
    loop = StepLoop(plant, times, problem.q0.copy(), problem.v0.copy(),
                    durations=np.full(K, cfg.control_interval), tolerance=PROJECTION_TOLERANCE)
    stage: StageForces | None = None  # the forces of the interval just integrated

    def plan(tau_r, R_r, state, activation):  # noqa: N803
        """Eq. (43) for the reduced forces ``tau_r``: (a*, β*, failed, widenings); a failed
        solve keeps ``activation`` and gives the reserves the remainder."""
        nonlocal interior_point_solves
        try:
            solution = solve(qp, tau=tau_r, R_m=R_r, gain=state.gain, bias=state.bias)
        except RedundancyError:
            remainder = tau_r - R_r @ state.forces(activation)
            return activation.copy(), remainder[reserve_rows], True, 0
        interior_point_solves += solution.solver == "clarabel"
        return solution.activations, solution.reserves, False, solution.widenings

    dt = cfg.control_interval
    for step in loop:
        k, t, q, v = step.k, step.t, step.q, step.v
        if stage is not None:
            act = stage.activation
            if stage.applied:  # interval k - 1, planned for t_k
                rec_beta[k] = np.mean(stage.applied, axis=0)
        clock = _time.perf_counter()
        # the state of t_k: its tracking errors, and q̈ to predict the state of t_k + Δ/2
        ext = None if loads is None else loads.generalized_force(plant, t, sampled=sampled_at[k])
        if ext is not None:
            plant.set_external_load(ext)
        control = control_step(plant, level_rows, c_model, t, tau0=cfg.tau0)
        rec_q[k], rec_u[k] = q, v
        rec_err[k] = np.concatenate(control.errors)
        check_errors(t, rec_err[k], parts)
        check_forces(model, t, control.result.qdd, "the planned acceleration")
        if k == 0:
            rec_tau[0] = control.result.tau
            rec_beta[0] = rec_plan[0] = control.result.tau[acts.dofs]
        timing["controller"] += _time.perf_counter() - clock
        if step.last:
            if muscles_on:
                rec_act[k], rec_exc[k] = act, rec_exc[k - 1]
                rec_fm[k] = _muscle_tension(plant, ids, act, fibers)
            continue

        clock = _time.perf_counter()
        q_mid, v_mid = predicted_state(plant, q, v, control.result.qdd, dt / 2)
        plant.set_state(q_mid, v_mid)
        ext = None if loads is None else loads.generalized_force(
            plant, t + dt / 2, sampled=sampled_mid[k])
        if ext is not None:
            plant.set_external_load(ext)
        result = control_step(plant, level_rows, c_model, t + dt / 2, tau0=cfg.tau0,
                              feedback=control.feedback).result
        tau = result.tau
        check_forces(model, t + dt, tau, "the planned generalized force")
        if muscles_on:  # Eq. (43)'s gains, biases and moment arms of the midpoint
            state = muscle_state(model, plant.data, ids=ids, affine=fibers is None)
        plant.set_state(q, v)
        rec_tau[k + 1] = tau
        timing["controller"] += _time.perf_counter() - clock

        if muscles_on:
            clock = _time.perf_counter()
            Z = null_basis(np.array(plant.J_c), dep, ind) if dep.size else None  # noqa: N806
            R_r = state.R_m[ind] if Z is None else Z.T @ state.R_m  # noqa: N806

            floor = 0.0 if fibers is None else fibers.minimum_activation
            if k == 0:
                # the start: OpenSim's muscles at the equilibrium of the first solution's
                # activations (a few passes of equilibrium → plan → solve); the run starts
                # in the activations that meet τ of t_0
                if fibers is not None:
                    qp.set_activation_bounds(floor, np.ones(m))
                guess = np.full(m, START_ACTIVATION)
                for _ in range(START_PASSES if fibers is not None else 1):
                    start_state = state
                    if fibers is not None:
                        fibers.equilibrate(plant, guess)
                        gain, bias, _ = fibers.affine(plant, guess)
                        start_state = dataclasses.replace(state, gain=gain, bias=bias)
                    guess, beta0, failed0, _ = plan(_reduced(control.result.tau, Z, ind), R_r,
                                                    start_state, np.zeros(m))
                if failed0:
                    failures.append(t)
                if fibers is not None:
                    fibers.equilibrate(plant, guess)
                act = guess.copy()
                rec_beta[0] = rec_plan[0] = beta0
            reachable = dyn.reachable(act, h=h_act, steps=n_act)
            lower, upper = np.clip(reachable, 0.0, 1.0)
            qp.set_activation_bounds(np.maximum(lower, floor), np.maximum(upper, floor))
            if fibers is not None:
                gain, bias, _ = fibers.affine(plant, act)
                state = dataclasses.replace(state, gain=gain, bias=bias)
            target, beta, failed, widenings[k + 1] = plan(_reduced(tau, Z, ind), R_r, state, act)
            if failed:
                failures.append(t)
            timing["redundancy"] += _time.perf_counter() - clock
            clock = _time.perf_counter()
            excitation = dyn.invert(act, target, h=h_act, steps=n_act, tolerance=1e-10,
                                    reachable=reachable).excitation
            timing["activation"] += _time.perf_counter() - clock
            rec_act[k], rec_exc[k] = act, excitation
            rec_fm[k] = _muscle_tension(plant, ids, act, fibers)
            rec_beta[k + 1] = rec_plan[k + 1] = beta
        else:
            rec_beta[k + 1] = rec_plan[k + 1] = tau[acts.dofs]

        ext_force = np.zeros(nv) if ext is None else ext
        stage = None
        if muscles_on:
            shortfall = None
            if cfg.reserve_feedback:
                planned = _reduced(tau, Z, ind)  # the muscles' share of Zᵀ τ (Eq. 43's equality)
                planned[reserve_rows] -= beta
                bound = np.maximum(acts.beta_max, np.abs(beta))  # widened bounds stay widened
                shortfall = ReserveFeedback(independent_basis if Z is None else Z, planned,
                                            beta, bound, reserve_rows, S)
            held_forces = ext_force if shortfall is not None else S @ beta + ext_force
            stage = StageForces(ids, held_forces, activation=act, excitation=excitation,
                                dynamics=dyn, feedback=shortfall, fibers=fibers,
                                activation_substeps=substeps)
            step.drive(stage, substeps=n_steps, placed=True)
        else:
            step.drive(tau + ext_force, substeps=n_steps, placed=True)
    violation[1:] = loop.violation[1:]
    drift_max = float(np.max(loop.drift))
    timing["integration"] = loop.timings["integration"] + loop.timings["projection"]

    rec_beta, rec_plan, rec_tau = (centred_to_grid(r) for r in (rec_beta, rec_plan, rec_tau))
    coordinate_labels = qpos_labels(model)
    as_actuators = residuals_as_actuators(model, acts, rec_q, rec_beta)
    muscle_names = tuple(object_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR)[i] for i in ids)
    metadata = {
        "tsmc_mode": problem.mode,
        "actuation": cfg.actuation,
        "constraint_model": c_model.value,
        "control_interval": repr(cfg.control_interval),
        "steps_per_interval": str(n_steps),
        "activation_steps_per_interval": str(n_act),
        "gamma": repr(cfg.gamma),
        "reserve_feedback": str(bool(muscles_on and cfg.reserve_feedback)).lower(),
        "muscle_model": "none" if not muscles_on else (
            "opensim" if fibers is not None else "mujoco"),
        "goals": problem.source,
    }
    if problem.kinematics_filter.cutoff_hz is not None:
        metadata["filter_hz"] = repr(problem.kinematics_filter.cutoff_hz)
    return CmcResult(
        mode=problem.mode, actuation=cfg.actuation, time=times, qpos_labels=coordinate_labels,
        dof_labels=problem.dof_labels, q=rec_q, u=rec_u, muscle_names=muscle_names,
        activation=rec_act, excitation=rec_exc, muscle_force=rec_fm, actuators=acts,
        actuator_force=rec_beta, reserve_plan=rec_plan, residual_actuators=as_actuators,
        tau=rec_tau, task_labels=labels,
        task_errors=rec_err,
        task_parts=parts, constraint_violation=violation, constraint_drift_max=drift_max,
        so_failures=tuple(failures), widenings=widenings,
        interior_point_solves=interior_point_solves, timings=timing, metadata=metadata,
        kinematics_filter=problem.kinematics_filter,
        notes=() if problem.loads is None else problem.loads.notes,
    )


def centred_to_grid(records: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(T, ...)`` records at the control times t_k from rows 1..T−1 that hold the values
    of the intervals' midpoints t_k − Δ/2 (row 0 holds t_0's): row k is the mean of rows k
    and k + 1, the last row extrapolates rows T − 2 and T − 1 by half an interval."""
    grid = records.copy()
    if len(records) > 2:
        grid[1:-1] = 0.5 * (records[1:-1] + records[2:])
        grid[-1] = 1.5 * records[-1] - 0.5 * records[-2]
    return grid


def predicted_state(plant: Plant, q: NDArray[np.float64], v: NDArray[np.float64],
                    qdd: NDArray[np.float64], interval: float
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(q, q̇) a time Δ (``interval``) ahead with q̈ held: q ⊕ (q̇ Δ + q̈ Δ²/2) and
    q̇ + q̈ Δ (``mj_integratePos``, so ball and free joints stay unit quaternions)."""
    q_next = np.array(q, dtype=np.float64)
    mujoco.mj_integratePos(plant.model, q_next, v + 0.5 * interval * qdd, interval)
    return q_next, v + interval * qdd


def _reduced(tau: NDArray[np.float64], Z: NDArray[np.float64] | None,  # noqa: N803
             ind: NDArray[np.int64]) -> NDArray[np.float64]:
    """Zᵀ τ, or τ on the independent DoFs when there are no constraints (a new array)."""
    return tau[ind] if Z is None else Z.T @ tau


def _muscle_tension(plant: Plant, ids: NDArray[np.int64], activation: NDArray[np.float64],
                    fibers: FiberMuscles | None) -> NDArray[np.float64]:
    """Muscle forces [N] at the plant's state: the tendon forces of OpenSim's muscles, or
    MuJoCo's muscle forces at ``activation``."""
    if fibers is not None:
        return fibers.tension.copy()
    muscle_generalized_force(plant, ids, activation)
    return -plant.data.actuator_force[ids]


@dataclass(frozen=True)
class ReserveFeedback:
    """Reserves completing the muscles' planned generalized force at every stage.

    Attributes:
        Z: ``(nv, n)`` independent-coordinate basis of the interval (Z = I on the
            independent columns without constraints).
        planned: ``(n,)`` Zᵀ R_m f(a*) planned by Eq. (43) [N m, N].
        beta: ``(k,)`` planned reserves β*.
        bound: ``(k,)`` |β| bounds.
        rows: ``(k,)`` reserve DoFs as rows of the n independent coordinates.
        S: ``(nv, k)`` reserve DoFs as columns of the nv DoFs.
    """

    Z: NDArray[np.float64]
    planned: NDArray[np.float64]
    beta: NDArray[np.float64]
    bound: NDArray[np.float64]
    rows: NDArray[np.int64]
    S: NDArray[np.float64]  # noqa: N815

    def reserves(self, muscle_force: NDArray[np.float64]) -> NDArray[np.float64]:
        """β* plus the muscles' shortfall Zᵀ (R_m f_planned − R_m f(a, x)) on each reserve."""
        shortfall = (self.planned - self.Z.T @ muscle_force)[self.rows]
        return np.clip(self.beta + shortfall, -self.bound, self.bound)


class StageForces:
    """τ(plant) of the muscles plus held (or fed-back) generalized forces, at each RK4 stage
    (:class:`~tsmc.control.loop.StagedForces`).

    MuJoCo's muscles use the activation held over the step (MuJoCo's convention: the force
    of a step uses the activation at its start) at the stage's state; OpenSim's muscles
    (``fibers``) hold the tendon force of the step's start, applied through the stage's
    moment arms (:class:`~tsmc.pipelines.cmc.fibers.FiberMuscles`). After each step the
    activation advances by MuJoCo's Euler step under the interval's excitation, and the
    fibre lengths by their backward-Euler step. The external loads are held over the
    control interval, and the reserves too unless ``feedback`` is given. :attr:`applied`
    collects the reserves of each step's first stage; :attr:`activation` is the
    activation reached.
    """

    def __init__(self, muscles: NDArray[np.int64], held: NDArray[np.float64], *,
                 activation: NDArray[np.float64], excitation: NDArray[np.float64],
                 dynamics: ActivationDynamics, feedback: ReserveFeedback | None = None,
                 fibers: FiberMuscles | None = None, activation_substeps: int = 1) -> None:
        self._muscles = muscles
        self._held = held
        self._feedback = feedback
        self._excitation = excitation
        self._dynamics = dynamics
        self._fibers = fibers
        self._substeps = activation_substeps
        self.activation = activation
        self._step_activation = activation
        self._tension = np.zeros(muscles.size)
        self._first = False
        self.applied: list[NDArray[np.float64]] = []

    def begin(self, plant: Plant) -> None:
        """Hold the current activation (or tendon force) over the next step."""
        self._step_activation = self.activation.copy()
        if self._fibers is not None:
            self._tension = self._fibers.tension.copy()
        self._first = True

    def end(self, plant: Plant, h: float) -> None:
        """Advance the activation (and fibre lengths) over the step h [s] just taken."""
        self.activation = self._dynamics.advance(self.activation, self._excitation,
                                                 h / self._substeps, self._substeps)
        if self._fibers is not None:
            self._fibers.advance(plant, self.activation, self._excitation, h)

    def __call__(self, plant: Plant) -> NDArray[np.float64]:
        if self._fibers is not None:
            muscle = self._fibers.generalized_force(plant, self._tension)
        else:
            muscle = muscle_generalized_force(plant, self._muscles, self._step_activation)
        force = self._held + muscle
        if self._feedback is None:
            return force
        beta = self._feedback.reserves(force - self._held)
        if self._first:
            self.applied.append(beta)
            self._first = False
        return force + self._feedback.S @ beta


_MAX_STEP = 5e-3  # [s] largest default integration step (torques, MuJoCo's muscles)
_MAX_FIBER_STEP = 10e-3  # [s] largest default integration step with OpenSim's muscles
START_ACTIVATION = 0.05
"""Activation at which OpenSim's muscles are first equilibrated, before the first solve."""
START_PASSES = 2
"""Passes of equilibrium → plan → solve at the first control time."""


def default_steps(interval: float, dyn: ActivationDynamics | None, *, fibers: bool) -> int:
    """Steps per control interval of :attr:`CmcConfig.steps_per_interval` ``None``: steps
    of at most 5 ms, and with MuJoCo's muscles at most 0.5 t_act (their activation takes
    one Euler step per integration step, :meth:`ActivationDynamics.euler_steps`); with
    OpenSim's muscles (``fibers``) at most 10 ms, the activation taking its own Euler
    steps within each."""
    steps = max(1, math.ceil(interval / (_MAX_FIBER_STEP if fibers else _MAX_STEP) - 1e-9))
    if dyn is not None and not fibers:
        steps = max(steps, dyn.euler_steps(interval))
    return steps
