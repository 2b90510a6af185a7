"""Task Space Dynamic Inverse Kinematics, TSDIK (section II-G, Fig. 1, Eqs. 34–39).

Markers become task goals (:mod:`tsmc.markers`), and the model is *simulated* to follow
them: at every step the tracking law (Eq. 35) gives each task's desired acceleration, the
prioritized constrained controller (Algorithm 1, Eqs. 31–33) the generalized forces τ,
and τ drives the hard-constrained forward dynamics (:mod:`tsmc.plant.stepping`: RK4 with
τ held over the step, then projection onto φ(q) = 0, J_c q̇ = 0). The result is sampled at
the trial's frame times.

The tasks and their goals are built by :mod:`tsmc.pipelines.tsdik_goals` (task
structures, feedforward); the settings are :class:`tsmc.pipelines.tsdik_config.TsdikConfig`.

Steps. Every frame interval of the trial is split into ``ceil(Δt / timestep)`` equal
steps (5 % slack for rounded TRC times), so the frames are step times. All goals are
evaluated on all step times at once before the loop. The controller runs once per step and
its τ is held over the step (RK4 of the constrained dynamics under that τ). Held as computed
at the step's start (``held_forces='start'``, a zero-order hold), the motion lags the goals
by a term proportional to h. By default (``held_forces='midpoint'``) the τ held over step k is
the controller's extrapolated to the step's midpoint, ``τ_k + (τ_k − τ_{k−1}) / 2`` (the
mean over the step of a linearly varying τ; not applied at the first step and where the set
of defined tasks changes, where τ may jump): the lag becomes O(h²) with the same one
controller evaluation per step. The factor is ½ rather than the ratio of successive
steps because TRC times are rounded (0.016 and 0.017 s for 60 Hz): the ratio makes τ
jitter at the frame rate. The default step
(:data:`~tsmc.pipelines.tsdik_config.DEFAULT_TIMESTEP`) is one 60 Hz frame,
the cheapest step whose errors stay within the acceptance (2 mm, 2°) on the gait trials of
the step-size trade-off in ``examples/benchmarks/README.md``.

Initial state. q₀ is given (an optimisation IK of the first frame); q̇₀ minimises the
weighted Σ ‖J q̇ − v_d‖² over all tasks at t₀ subject to J_c q̇ = 0, so the tracking
starts without a velocity transient.

Tasks whose goal is undefined at a step (a marker gap longer than ``max_gap``) are left
out of the controller at that step; their errors are NaN there.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control import PositionTask
from tsmc.control.goals import GridGoals, SampledGoal
from tsmc.control.levels import LevelRows
from tsmc.control.loop import StepLoop, control_step
from tsmc.control.tracked import TrackedTask as Tracked
from tsmc.errors import DivergenceError, InputError
from tsmc.io.goals import GoalSet
from tsmc.io.marker_trajectory import MarkerTrajectory
from tsmc.io.plausibility import marker_jumps
from tsmc.markers import MarkerTaskPlan
from tsmc.pipelines.tsdik_config import DEFAULT_TIMESTEP, TsdikConfig
from tsmc.pipelines.tsdik_goals import (
    TaskSamples,
    coordinate_goals,
    frame_rows,
    goal_set,
    marker_goals,
    match_and_plan,
    step_grid,
)
from tsmc.plant import ConstraintModel, Plant, pinv
from tsmc.plant.reduction import dependent_dofs, null_basis
from tsmc.plant.stepping import hard_accelerations, project_state

__all__ = ["TsdikResult", "run_tsdik"]


@dataclass(frozen=True, eq=False)
class TsdikResult:
    """TSDIK motion at the trial's frame times.

    Attributes:
        time: ``(T,)`` [s] the trial's frame times inside [t0, t1].
        qpos: ``(T, nq)`` generalized positions.
        qvel: ``(T, nv)`` generalized velocities.
        goals: Task goals on ``time`` (:class:`tsmc.io.goals.GoalSet`).
        task_errors: Task name → ``(T, d)`` goal ⊖ actual in the task's full velocity
            coordinates (rotation vector [rad] for orientations, [m] for positions; spatial
            [rotation; position]); NaN where the task was dropped.
        notes: What was dropped or approximated (unmatched markers, gaps, fall-backs).
        constraint_violation_max: Largest |φ| over the run after projection [m, rad].
        timings: Seconds spent per phase: ``goals``, ``controller``, ``integration``,
            ``projection``, ``total``.
        steps: Number of integration steps.
        timestep: Largest step used [s].
        plans: The marker tasks (names, types, bodies, priorities).
    """

    time: NDArray[np.float64]
    qpos: NDArray[np.float64]
    qvel: NDArray[np.float64]
    goals: GoalSet
    task_errors: Mapping[str, NDArray[np.float64]]
    notes: tuple[str, ...]
    constraint_violation_max: float
    timings: Mapping[str, float]
    steps: int = 0
    timestep: float = 0.0
    plans: tuple[MarkerTaskPlan, ...] = field(default=())


def _initial_velocity(plant: Plant, tracked: list[TaskSamples]) -> NDArray[np.float64]:
    """q̇ minimising Σ wᵢ ‖Jᵢ q̇ − v_d,ᵢ‖² over all tasks at t₀, exactly J_c q̇ = 0:
    q̇ = Z (J Z)⁺ v_d with Z of :func:`~tsmc.plant.reduction.null_basis`."""
    scales = [math.sqrt(e.spec.weight) for e in tracked]
    J = np.concatenate([s * e.task.jacobian(plant) for s, e in zip(scales, tracked, strict=True)])
    rhs = np.concatenate([s * e.v[0] for s, e in zip(scales, tracked, strict=True)])
    if plant.nc:
        dep = dependent_dofs(plant)
        Z = null_basis(np.array(plant.J_c), dep, np.setdiff1d(np.arange(plant.nv), dep))
    else:
        Z = np.eye(plant.nv)
    JZ_pinv, _ = pinv(J @ Z)
    return Z @ (JZ_pinv @ rhs)


def _levels(plant: Plant, tracked: list[TaskSamples], table: GridGoals, kp: float,
            kd: float) -> list[LevelRows]:
    """The tasks' priority levels, highest (0) first, as :class:`LevelRows` with the QR
    row compression; in each level the position tasks on sites with all three axes come
    first (the level's solution does not depend on the order of its rows)."""
    groups: list[list[int]] = []
    for i in sorted(range(len(tracked)), key=lambda i: tracked[i].spec.priority):
        if groups and tracked[groups[-1][0]].spec.priority == tracked[i].spec.priority:
            groups[-1].append(i)
        else:
            groups.append([i])
    levels = []
    for group in groups:
        on_sites = [i for i in group if isinstance(tracked[i].task, PositionTask)
                    and tracked[i].task.frame.site_id >= 0
                    and tuple(tracked[i].task.axes) == (0, 1, 2)]
        ordered = on_sites + [i for i in group if i not in on_sites]
        # the controller's tracked task of each TSDIK task: its goal a column of the samples
        level = [Tracked(task=tracked[i].task, goal=SampledGoal(table, i), kp=kp, kd=kd,
                         weight=tracked[i].spec.weight) for i in ordered]
        levels.append(LevelRows(plant, level, compress=True))
    return levels


def run_tsdik(
    model: mujoco.MjModel,
    markers: MarkerTrajectory,
    *,
    q0: NDArray[np.float64],
    t0: float,
    t1: float,
    weights: Mapping[str, float] | None = None,
    config: TsdikConfig = TsdikConfig(),  # noqa: B008 - frozen dataclass
) -> TsdikResult:
    """Track a marker trial with TSDIK (method: :mod:`tsmc.pipelines.tsdik`).

    Args:
        model: The model; marker sites named as the trial's markers.
        markers: The trial, positions in metres.
        q0: ``(nq,)`` initial positions at ``t0`` (projected onto the constraints first).
        t0: Start time [s].
        t1: End time [s].
        weights: Marker name → weight (0 = not used), e.g. from an IK setup; ``None``: all 1.
        config: Settings.

    Returns:
        The motion at the frame times in [t0, t1], the goals and the tracking errors.

    Raises:
        InputError: Bad time range, no matching marker, wrong q0, or markers in another
            unit than metres.
        SolverError: The state cannot be kept on the constraints.
    """
    start = _time.perf_counter()
    source = markers.header.file_name or "markers"
    if markers.units != "m":
        raise InputError(f"{source}: marker positions must be in metres, got '{markers.units}'")
    q0 = np.asarray(q0, dtype=np.float64)
    if q0.shape != (model.nq,) or not np.all(np.isfinite(q0)):
        raise InputError(f"q0 must be {model.nq} finite numbers, got shape {q0.shape}")
    rows = frame_rows(markers.time, t0, t1, source=source)
    h_max = config.timestep or DEFAULT_TIMESTEP
    c_model = ConstraintModel.parse(config.constraint_model)
    kp, kd = config.kp, config.kd

    plans, groups, notes = match_and_plan(model, markers, weights, config, source)
    spikes = marker_jumps(markers.time[rows], markers.positions[rows], markers.labels)
    notes = [*notes, *spikes]
    plant = Plant(model)
    q, v, _, violation = project_state(plant, q0, np.zeros(model.nv),
                                       tolerance=config.projection_tolerance)

    t_goal = _time.perf_counter()
    frame_times = markers.time[rows]
    grid, frame_steps = step_grid(frame_times, h_max)
    tracked = marker_goals(plant, markers, plans, groups, grid, int(rows[0]), config, notes)
    tracked += coordinate_goals(plant, plans, grid, q, config, notes)
    goals = goal_set(tracked, frame_steps, frame_times, config, source)
    timings = {"goals": _time.perf_counter() - t_goal}

    table = GridGoals(grid, [(e.x, e.v, e.a, e.valid) for e in tracked])
    levels = _levels(plant, tracked, table, kp, kd)

    plant.set_state(q, v)
    active0 = [e for e in tracked if e.valid[0]]
    if active0:
        v = _initial_velocity(plant, active0)
        q, v, _, violation = project_state(plant, q, v, tolerance=config.projection_tolerance)

    n_frames = rows.size
    qpos = np.zeros((n_frames, model.nq))
    qvel = np.zeros((n_frames, model.nv))
    errors = {e.spec.name: np.full((n_frames, e.task.full_dim), np.nan) for e in tracked}
    t_controller = 0.0
    frame_of_step = {int(s): f for f, s in enumerate(frame_steps)}
    midpoint = config.held_forces == "midpoint"
    valid = table.valid.T  # (tasks, steps)
    # step k has the tasks of step k − 1 (τ continues smoothly there)
    same_tasks = np.concatenate([[False], np.all(valid[:, 1:] == valid[:, :-1], axis=0)])
    tau_previous = np.zeros(model.nv)
    loop = StepLoop(plant, grid, q, v, tolerance=config.projection_tolerance)
    try:
        for step in loop:
            tick = _time.perf_counter()
            k = step.k
            frame = frame_of_step.get(k)
            if frame is not None:
                qpos[frame], qvel[frame] = step.q, step.v
            if step.last:
                for e in tracked:
                    if e.valid[k]:
                        errors[e.spec.name][frame] = e.task.error(plant, e.x[k])
                continue
            control = control_step(plant, levels, c_model, step.t)
            if frame is not None:
                for level, error in zip(levels, control.errors, strict=True):
                    for tr, lo, hi in zip(level.level, level.offsets[:-1], level.offsets[1:],
                                          strict=True):
                        if table.valid[k, tr.goal.index]:
                            errors[tr.task.name][frame] = error[lo:hi]
            result = control.result
            tau = result.tau
            if midpoint and same_tasks[k]:
                # the controller's τ extrapolated to the step's midpoint (held_forces='midpoint')
                tau = tau + 0.5 * (tau - tau_previous)
            tau_previous = result.tau
            if c_model is not ConstraintModel.A:
                qdd = hard_accelerations(plant, tau)
            else:
                qdd = result.qdd if tau is result.tau else control.projection.accelerations(tau)
            step.drive(tau, a0=qdd)
            t_controller += _time.perf_counter() - tick
    except DivergenceError as exc:
        if not spikes:
            raise
        raise DivergenceError(f"{exc.reason}; {spikes[0]}", t=exc.t) from None
    max_violation = max(violation, float(np.max(loop.violation)))
    t_integration, t_projection = loop.timings["integration"], loop.timings["projection"]
    timings.update(controller=t_controller, integration=t_integration,
                   projection=t_projection, total=_time.perf_counter() - start)
    return TsdikResult(
        time=frame_times.copy(), qpos=qpos, qvel=qvel, goals=goals,
        task_errors=MappingProxyType(errors), notes=tuple(notes),
        constraint_violation_max=float(max_violation), timings=MappingProxyType(timings),
        steps=grid.size - 1, timestep=h_max, plans=plans,
    )
