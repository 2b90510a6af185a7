"""TSDIK's tasks and their goals on the step grid (section II-G, Eqs. 34–35).

:func:`tsmc.pipelines.tsdik.run_tsdik` tracks the tasks whose :class:`TaskSamples` are
made here: the marker tasks (:func:`task_plans`) with goals from the marker splines
(:func:`marker_goals`), the coordinate tasks and holds (:func:`coordinate_goals`), all
sampled on the step times (:func:`step_grid`).

Tasks. Two structures are available (:class:`TsdikConfig`):

* default (``body_tasks=False, tree_priorities=False``): one position task per marker,
  all in one priority level, each row scaled by √wᵢ (the marker's IK weight), plus the
  setup's coordinate tasks (``coordinates``) in the same level with √w. A level that
  cannot be met exactly gets the least-squares task acceleration (see
  :mod:`tsmc.control.priority`), so this is the dynamic counterpart of OpenSim's weighted
  marker least squares;
* the paper's (``body_tasks=True, tree_priorities=True``): an orientation task per body
  with ≥ 3 markers (spatial for the floating base), position tasks otherwise, priorities
  following the kinematic tree.

Feedforward. Real markers cannot all be met (soft tissue, marker placement): the goal is
the model's motion plus a residual r(t) that no configuration removes. The velocities and
accelerations of the marker splines include ṙ and r̈, and the least-squares level turns
them into joint accelerations (Jᵀ W r = 0 along the best fit, but Jᵀ W ṙ = −J̇ᵀ W r and
Jᵀ W r̈ ≠ 0 as the segments turn), which biases the joints by roughly (kd J̇ r + J̈ r) / kp
while the marker RMS stays small. With ``feedforward='fit'`` (default) the goal
velocities and accelerations of the marker position tasks are those of the model's
weighted least-squares fit of the markers (the optimisation IK of every frame, with the
same weights and coordinate tasks, :mod:`tsmc.solvers.ik_opt`, splined like the
markers), which are consistent with the model; the goal positions stay the markers, so
the tracking law still pulls towards them and its equilibrium is the least-squares pose.
``feedforward='markers'`` keeps the marker splines' derivatives (the paper's, and always
used with ``body_tasks=True``, whose Kabsch goals are per-body fits already). Where a
marker is missing in a long gap its fit is unknown and its task is dropped anyway. The fit
costs one optimisation IK of the range (:func:`_fitted_feedforward`).

With the paper's structure, priorities along the tree stop the distal markers (feet,
shanks) from correcting proximal joints, and orientation goals of bodies with fewer than
3 DoF relative to their parent (shank, foot) cannot be met, so their errors reach the feet
through the chain. Joints that
move no tracked body (the toes) are held at q₀ by a lowest-priority coordinate task:
without it their motion lies in the null space of every task and nothing bounds it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control.tasks import TASK_TYPES, CoordinateTask, PositionTask, Task
from tsmc.errors import InputError
from tsmc.geometry.splines import PositionSpline
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec
from tsmc.io.marker_trajectory import MarkerTrajectory
from tsmc.markers import (
    BodyMarkers,
    MarkerTaskPlan,
    TaskGoalSpline,
    goal_splines,
    group_markers,
    marker_samples,
    match_markers,
    plan_tasks,
)
from tsmc.model.coupling import independent_dofs
from tsmc.pipelines.tsdik_config import TsdikConfig
from tsmc.plant import Plant
from tsmc.solvers.ik_opt import solve_trajectory
from tsmc.solvers.ik_opt_problem import CoordinateTerm, build_problem

__all__ = [
    "TaskSamples",
    "coordinate_goals",
    "coordinate_specs",
    "frame_rows",
    "goal_set",
    "marker_goals",
    "match_and_plan",
    "step_grid",
    "task_plans",
    "task_spec",
]

_TIME_TOLERANCE = 1e-9
_STEP_SLACK = 0.05
"""A frame interval up to 5 % longer than ``timestep`` still takes whole steps of it (TRC
time columns are often rounded, e.g. 0.017 s for 1/60 s)."""


@dataclass(frozen=True, eq=False)
class TaskSamples:
    """A TSDIK task and its goals on the step grid: x, v, a ``(S, ·)`` and ``valid (S,)``.

    They become the columns of a :class:`~tsmc.control.goals.GridGoals` that the task's
    :class:`~tsmc.control.tracked.TrackedTask` reads; ``spec`` gives the task's priority
    and weight (its rows are scaled by √weight in its level).
    """

    spec: TaskSpec
    task: Task
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    valid: NDArray[np.bool_]


def frame_rows(
    times: NDArray[np.float64], t0: float, t1: float, *, source: str,
    tolerance: float = _TIME_TOLERANCE,
) -> NDArray[np.int64]:
    """Indices of the frames ``times`` (T,) [s] (increasing) inside ``[t0, t1]`` [s].

    Frames within ``tolerance`` [s] of an end are inside, and so are ends within it of the
    data (TRC and setup times are often rounded).

    Raises:
        InputError: A range that is not finite or empty (t0 >= t1), outside the data, or
            holding fewer than 2 frames; the message starts with ``source``.
    """
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise InputError(f"{source}: time range [{t0}, {t1}] s must be finite with t0 < t1")
    if not t0 < t1:
        raise InputError(f"{source}: time range [{t0:g}, {t1:g}] s is empty (t0 >= t1); "
                         "need t0 < t1")
    first, last = float(times[0]), float(times[-1])
    if t0 < first - tolerance or t1 > last + tolerance:
        raise InputError(f"{source}: time range [{t0:g}, {t1:g}] s is outside the data "
                         f"[{first:g}, {last:g}] s")
    rows = np.flatnonzero((times >= t0 - tolerance) & (times <= t1 + tolerance))
    if rows.size < 2:
        raise InputError(f"{source}: time range [{t0:g}, {t1:g}] s holds fewer than 2 frames")
    return rows


def step_grid(frame_times: NDArray[np.float64], h: float) -> tuple[NDArray, NDArray]:
    """Step times covering the frames (each interval split evenly) and the frames' steps."""
    pieces, frame_steps = [], [0]
    for a, b in zip(frame_times[:-1], frame_times[1:], strict=True):
        n = max(1, math.ceil((b - a) / h - _STEP_SLACK))
        pieces.append(a + (b - a) * np.arange(n) / n)
        frame_steps.append(frame_steps[-1] + n)
    grid = np.concatenate([*pieces, frame_times[-1:]])
    return grid, np.array(frame_steps)


def _untracked_joints(model: mujoco.MjModel, plans: tuple[MarkerTaskPlan, ...]) -> list[int]:
    """Independent hinge and slide joints that move no body with a task (e.g. the toes)."""
    tracked: set[int] = set()
    for plan in plans:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, plan.body)
        while body > 0:  # every ancestor moves the tracked body
            tracked.add(body)
            body = int(model.body_parentid[body])
    scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    return [
        int(model.dof_jntid[d]) for d in independent_dofs(model)
        if int(model.jnt_type[model.dof_jntid[d]]) in scalar
        and int(model.jnt_bodyid[model.dof_jntid[d]]) not in tracked
    ]


def task_plans(
    model: mujoco.MjModel, groups: Sequence[BodyMarkers], config: TsdikConfig
) -> tuple[MarkerTaskPlan, ...]:
    """The marker tasks TSDIK tracks for the marker groups (structures: :class:`TsdikConfig`).

    :func:`tsmc.markers.plan_tasks` with ``config.body_tasks`` and ``config.priorities``;
    without ``config.tree_priorities`` every task is in level 0 but those of the bodies
    ``config.priorities`` names, sorted by priority.

    Args:
        model: The model.
        groups: From :func:`tsmc.markers.group_markers`.
        config: Settings (``body_tasks``, ``tree_priorities``, ``priorities``).

    Raises:
        UnknownNameError: A priority override names a body without markers.
        InputError: A negative or non-integer priority.
    """
    plans = plan_tasks(model, groups, priorities=config.priorities,
                       body_tasks=config.body_tasks)
    if not config.tree_priorities:
        overrides = config.priorities or {}
        plans = tuple(sorted((dataclasses.replace(p, priority=overrides.get(p.body, 0))
                              for p in plans), key=lambda p: p.priority))
    return plans


def task_spec(plan: MarkerTaskPlan, config: TsdikConfig) -> TaskSpec:
    """The goals-file description of a marker task: its target (the marker site of a
    position task, else the body), priority, gains, weight."""
    target, frame = (plan.body, "body") if plan.site is None else (plan.site, "site")
    return TaskSpec(plan.name, plan.type, target, frame=frame, priority=plan.priority,
                    kp=config.kp, kd=config.kd, weight=plan.weight)


def _samples(plant: Plant, spline: TaskGoalSpline, grid: NDArray[np.float64],
             config: TsdikConfig) -> TaskSamples:
    """The task of a marker goal spline (its class's ``from_spec``) and its goals on the
    step grid."""
    spec = task_spec(spline.plan, config)
    return TaskSamples(spec, TASK_TYPES[spec.type].from_spec(plant, spec), *spline(grid),
                       spline.valid(grid))


def coordinate_specs(
    plans: Sequence[MarkerTaskPlan], config: TsdikConfig
) -> tuple[TaskSpec, ...]:
    """The ``<joint>_coordinate`` tasks of ``config.coordinates``, in their order.

    They share the level of the highest-priority marker task of ``plans`` (0 without
    plans) and weigh ``config.coordinates[joint][1]`` (> 0).
    """
    top = min((p.priority for p in plans), default=0)
    return tuple(
        TaskSpec(f"{joint}_coordinate", CoordinateTask.kind, joint, frame="joint", priority=top,
                 kp=config.kp, kd=config.kd, weight=weight)
        for joint, (_, weight) in (config.coordinates or {}).items()
    )

def match_and_plan(
    model: mujoco.MjModel,
    markers: MarkerTrajectory,
    weights: Mapping[str, float] | None,
    config: TsdikConfig,
    source: str,
) -> tuple[tuple[MarkerTaskPlan, ...], tuple[BodyMarkers, ...], list[str]]:
    """Match, group and assign the marker tasks; notes on what is left out."""
    match = match_markers(model, markers.labels, weights=weights, source=source)
    groups = group_markers(model, match)
    return task_plans(model, groups, config), groups, match.notes()


def marker_goals(
    plant: Plant,
    markers: MarkerTrajectory,
    plans: tuple[MarkerTaskPlan, ...],
    groups: tuple[BodyMarkers, ...],
    grid: NDArray[np.float64],
    reference_frame: int,
    config: TsdikConfig,
    notes: list[str],
) -> list[TaskSamples]:
    """Marker tasks with their goals on the step grid (gaps and fall-backs noted)."""
    names = tuple(n for g in groups for n in g.names)
    columns = [markers.labels.index(n) for n in names]
    samples, gaps = marker_samples(markers.time, markers.positions[:, columns],
                                   max_gap=config.max_gap, filter_hz=config.filter_hz)
    t0, t1 = grid[0], grid[-1]
    for name, marker_gaps in zip(names, gaps, strict=True):
        for gap in marker_gaps:
            if gap.last < t0 or gap.first > t1:
                continue
            what = "bridged by the spline" if gap.bridged else "tasks using it dropped"
            notes.append(f"marker {name} missing {gap.first:.4g}–{gap.last:.4g} s ({what})")
    data = plant.data  # at q0
    initial_poses = {
        g.body: (data.xmat[g.body_id].reshape(3, 3).copy(), data.xpos[g.body_id].copy())
        for g in groups
    }
    splines, fit_notes = goal_splines(
        plans, groups, names, markers.time, samples, max_gap=config.max_gap,
        fit=config.orientation_fit, reference_frame=reference_frame,
        initial_poses=initial_poses)
    notes += fit_notes
    tracked = [_samples(plant, sp, grid, config) for sp in splines]
    if config.feedforward == "fit" and not config.body_tasks:
        rows = np.flatnonzero((markers.time >= t0 - _TIME_TOLERANCE)
                              & (markers.time <= t1 + _TIME_TOLERANCE))
        tracked = _fitted_feedforward(plant.model, tracked, markers.time[rows],
                                      samples[rows], names, grid, data.qpos.copy(), config,
                                      notes)
    for entry in tracked:
        if not entry.valid.all():
            notes.append(f"task {entry.spec.name} undefined over {np.sum(~entry.valid)} of "
                         f"{grid.size} steps (marker gaps)")
    return tracked


def _fitted_feedforward(
    model: mujoco.MjModel,
    tracked: list[TaskSamples],
    frame_times: NDArray[np.float64],
    samples: NDArray[np.float64],
    names: tuple[str, ...],
    grid: NDArray[np.float64],
    q0: NDArray[np.float64],
    config: TsdikConfig,
    notes: list[str],
) -> list[TaskSamples]:
    """Marker position tasks with v_d, a_d of the least-squares fit (``feedforward='fit'``).

    The fit is the optimisation IK (:mod:`tsmc.solvers.ik_opt`) of every frame in range
    with the tasks' weights and ``config.coordinates``, warm-started from ``q0``; its site
    positions are splined and differentiated on the step grid. ``samples`` ``(T, N, 3)``
    [m] are the (bridged, filtered) markers ``names`` at ``frame_times``.
    """
    position = [e for e in tracked if e.spec.type == PositionTask.kind]
    if not position:
        return tracked
    columns = [names.index(e.spec.target) for e in position]
    terms = [CoordinateTerm(joint, weight, value)
             for joint, (value, weight) in (config.coordinates or {}).items()]
    problem = build_problem(model, sites=[e.spec.target for e in position],
                            weights=[e.spec.weight for e in position], coordinate_terms=terms)
    try:
        fit = solve_trajectory(problem, samples[:, columns], qpos_start=q0)
    except InputError as exc:  # a frame without any weighted marker
        notes.append(f"feedforward from the marker splines, not a fit ({exc})")
        return tracked
    # the fit knows nothing of a marker where it is missing (long gaps): its site is left
    # out there, so the fit's splines have the gaps of the marker's
    positions = np.array([problem.site_positions(q) for q in fit.qpos])
    positions[~np.isfinite(samples[:, columns]).all(axis=2)] = np.nan
    complete = np.isfinite(positions).all(axis=(0, 2))
    v = np.full((grid.size, len(position), 3), np.nan)
    a = np.full_like(v, np.nan)
    if complete.any():  # one spline through every site without gaps
        _, vk, ak = PositionSpline(frame_times, positions[:, complete].reshape(
            frame_times.size, -1), max_gap=config.max_gap)(grid)
        v[:, complete] = vk.reshape(grid.size, -1, 3)
        a[:, complete] = ak.reshape(grid.size, -1, 3)
    for k in np.flatnonzero(~complete):
        if np.isfinite(positions[:, k]).all(axis=1).sum() >= 2:
            _, v[:, k], a[:, k] = PositionSpline(frame_times, positions[:, k],
                                                 max_gap=config.max_gap)(grid)
    out, k = [], 0
    for e in tracked:
        if e.spec.type == PositionTask.kind:
            fitted = np.isfinite(v[:, k]).all(axis=1)[:, None]
            e = dataclasses.replace(e, v=np.where(fitted, v[:, k], e.v),
                                    a=np.where(fitted, a[:, k], e.a))
            k += 1
        out.append(e)
    notes.append("marker goal velocities and accelerations from the least-squares fit of "
                 "the markers (optimisation IK of every frame), positions from the markers")
    return out


def coordinate_goals(
    plant: Plant,
    plans: tuple[MarkerTaskPlan, ...],
    grid: NDArray[np.float64],
    q0: NDArray[np.float64],
    config: TsdikConfig,
    notes: list[str],
) -> list[TaskSamples]:
    """Coordinate tasks of the config (with the markers' highest priority), then a hold
    at q₀ (lowest priority) for every joint that moves no tracked body."""
    model = plant.model
    n = grid.size
    zeros = np.zeros((n, 1))
    always = np.ones(n, dtype=bool)

    def entry(spec: TaskSpec, value: float) -> TaskSamples:
        return TaskSamples(spec, CoordinateTask(plant, joint=spec.target, name=spec.name),
                           np.full((n, 1), float(value)), zeros, zeros, always)

    coordinates = config.coordinates or {}
    out = [entry(spec, coordinates[spec.target][0]) for spec in coordinate_specs(plans, config)]
    lowest = 1 + max((p.priority for p in plans), default=0)
    for joint in _untracked_joints(model, plans):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if name in coordinates:
            continue
        value = float(q0[model.jnt_qposadr[joint]])
        out.append(entry(TaskSpec(f"{name}_hold", CoordinateTask.kind, name, frame="joint",
                                  priority=lowest, kp=config.kp, kd=config.kd), value))
        notes.append(f"joint {name} moves no tracked body: held at its initial value "
                     f"{value:.4g} (lowest priority)")
    return out


def goal_set(
    tracked: list[TaskSamples],
    frame_steps: NDArray,
    frame_times: NDArray[np.float64],
    config: TsdikConfig,
    source: str,
) -> GoalSet:
    """The goals of the tracked tasks at the frames (steps ``frame_steps``), as written to
    the goals file."""
    tasks = tuple(
        TaskGoals(e.spec, e.x[frame_steps], e.v[frame_steps], e.a[frame_steps])
        for e in tracked
    )
    metadata = {"source": source, "method": "tsdik",
                "orientation_fit": config.orientation_fit}
    if config.filter_hz is not None:
        metadata["filter_hz"] = repr(config.filter_hz)
    return GoalSet(frame_times.copy(), tasks, metadata)
