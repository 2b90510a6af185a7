"""Task Space Dynamic Inverse Kinematics, TSDIK (section II-G, Fig. 1, Eqs. 34–39).

Markers become task goals (:mod:`tsmc.markers`), and the model is *simulated* to follow
them: at every step the tracking law (Eq. 35) gives each task's desired acceleration, the
prioritized constrained controller (Algorithm 1, Eqs. 31–33) the generalized forces τ,
and τ drives the hard-constrained forward dynamics (:mod:`tsmc.plant.stepping`: RK4 with
τ held over the step, then projection onto φ(q) = 0, J_c q̇ = 0). The result is sampled at
the trial's frame times.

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
jitter at the frame rate. The default step (:data:`DEFAULT_TIMESTEP`) is one 60 Hz frame,
the cheapest step whose errors stay within the acceptance (2 mm, 2°) on the gait trials of
the step-size trade-off in ``examples/benchmarks/README.md``.

Initial state. q₀ is given (an optimisation IK of the first frame); q̇₀ minimises the
weighted Σ ‖J q̇ − v_d‖² over all tasks at t₀ subject to J_c q̇ = 0, so the tracking
starts without a velocity transient.

Tasks whose goal is undefined at a step (a marker gap longer than ``max_gap``) are left
out of the controller at that step; their errors are NaN there.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control import (
    CoordinateTask,
    OrientationTask,
    PositionTask,
    SpatialTask,
    Task,
    TaskTerm,
    solve_priority,
)
from tsmc.errors import InputError
from tsmc.geometry.splines import PositionSpline
from tsmc.io.goals import GoalSet, TaskGoals, TaskSpec
from tsmc.io.marker_trajectory import MarkerTrajectory
from tsmc.markers import (
    ORIENTATION_FITS,
    BodyMarkers,
    MarkerTaskPlan,
    goal_splines,
    group_markers,
    marker_samples,
    match_markers,
    plan_tasks,
)
from tsmc.osim.assemble import independent_dofs
from tsmc.plant import ConstraintModel, Plant, pinv, project
from tsmc.plant.stepping import hard_accelerations, project_state, rk4_step
from tsmc.solvers.ik_opt import solve_trajectory
from tsmc.solvers.ik_opt_problem import CoordinateTerm, build_problem

__all__ = [
    "DEFAULT_TIMESTEP",
    "FEEDFORWARDS",
    "HELD_FORCES",
    "TsdikConfig",
    "TsdikResult",
    "coordinate_specs",
    "frame_rows",
    "run_tsdik",
    "task_plans",
    "task_spec",
]

DEFAULT_TIMESTEP = 1.0 / 60.0
"""Default largest step [s]: one frame of a 60 Hz trial (steps: :mod:`tsmc.pipelines.tsdik`)."""

FEEDFORWARDS = ("fit", "markers")
"""Sources of the goal velocities and accelerations of marker position tasks
(:attr:`TsdikConfig.feedforward`)."""

HELD_FORCES = ("midpoint", "start")
"""The generalized forces held over a step: the controller's, extrapolated to the step's
midpoint, or as computed at its start (:attr:`TsdikConfig.held_forces`)."""

_TIME_TOLERANCE = 1e-9
_STEP_SLACK = 0.05
"""A frame interval up to 5 % longer than ``timestep`` still takes whole steps of it (TRC
time columns are often rounded, e.g. 0.017 s for 1/60 s)."""


@dataclass(frozen=True)
class TsdikConfig:
    """Settings of :func:`run_tsdik`.

    Attributes:
        kp: Position gain of the tracking law, Eq. (35) [1/s²].
        kd: Velocity gain [1/s].
        constraint_model: Constraint projection of the controller: ``'A'``, ``'B'`` or
            ``'none'`` (the simulated dynamics always honour the constraints).
        timestep: Largest integration step [s]; ``None`` for :data:`DEFAULT_TIMESTEP`.
        filter_hz: Zero-lag low-pass cutoff of the markers [Hz], or ``None``.
        max_gap: Longest marker gap bridged by the splines [s]; over longer gaps the tasks
            that need the marker are dropped.
        priorities: Body name → priority override (0 highest) of the body's tasks.
        orientation_fit: ``'absolute'`` or ``'relative'`` (:mod:`tsmc.markers.goals`) for
            orientation and spatial tasks.
        body_tasks: Orientation/spatial tasks for bodies with ≥ 3 markers (the paper);
            ``False``: a position task per marker, weighted by √w.
        tree_priorities: Priorities follow the kinematic tree (the paper); ``False``: all
            marker tasks in one level (weighted least squares), overrides aside.
        coordinates: Coordinate tasks, joint name → ``(value [rad or m], weight)``, e.g.
            the IK setup's; in the level of the highest-priority marker tasks, rows scaled
            by √weight like the markers'.
        projection_tolerance: Largest accepted constraint violation |φ| after each step.
        feedforward: Goal velocities and accelerations of the marker position tasks:
            ``'fit'``, those of the model's least-squares fit of the markers; ``'markers'``,
            those of the marker splines (:func:`_fitted_feedforward`). The paper's body
            tasks (``body_tasks=True``) always use the markers'.
        held_forces: The generalized forces held over a step: ``'midpoint'``, the
            controller's τ extrapolated to the step's midpoint (O(h²) lag); ``'start'``, τ
            as computed at the step's start (zero-order hold, O(h) lag); steps in
            :mod:`tsmc.pipelines.tsdik`.
    """

    kp: float = 200.0
    kd: float = 20.0
    constraint_model: str = "A"
    timestep: float | None = None
    filter_hz: float | None = None
    max_gap: float = 0.1
    priorities: Mapping[str, int] | None = None
    orientation_fit: str = "relative"
    body_tasks: bool = False
    tree_priorities: bool = False
    coordinates: Mapping[str, tuple[float, float]] | None = None
    projection_tolerance: float = 1e-10
    feedforward: str = "fit"
    held_forces: str = "midpoint"

    def __post_init__(self) -> None:
        ConstraintModel.parse(self.constraint_model, where="constraint model")
        if self.held_forces not in HELD_FORCES:
            raise InputError(f"held forces '{self.held_forces}' is unknown; valid: "
                             f"{', '.join(HELD_FORCES)}")
        if self.feedforward not in FEEDFORWARDS:
            raise InputError(f"feedforward '{self.feedforward}' is unknown; valid: "
                             f"{', '.join(FEEDFORWARDS)}")
        for name in ("kp", "kd", "max_gap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("timestep", "filter_hz"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} must be a positive number or None, got {value!r}")
        if self.orientation_fit not in ORIENTATION_FITS:
            raise InputError(f"orientation fit '{self.orientation_fit}' is unknown; valid: "
                             f"{', '.join(ORIENTATION_FITS)}")
        for joint, pair in (self.coordinates or {}).items():
            if (len(pair) != 2 or not all(math.isfinite(float(x)) for x in pair)
                    or float(pair[1]) < 0.0):
                raise InputError(f"coordinate task '{joint}': need (value, weight >= 0), "
                                 f"finite; got {pair!r}")
        if not self.projection_tolerance > 0.0:
            raise InputError("projection_tolerance must be > 0")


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


@dataclass(frozen=True, eq=False)
class _Tracked:
    """A task with its goals on the step grid: x, v, a ``(S, ·)`` and ``valid (S,)``."""

    spec: TaskSpec
    task: Task
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    valid: NDArray[np.bool_]
    scale: float = 1.0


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


def _step_grid(frame_times: NDArray[np.float64], h: float) -> tuple[NDArray, NDArray]:
    """Step times covering the frames (each interval split evenly) and the frames' steps."""
    pieces, frame_steps = [], [0]
    for a, b in zip(frame_times[:-1], frame_times[1:], strict=True):
        n = max(1, math.ceil((b - a) / h - _STEP_SLACK))
        pieces.append(a + (b - a) * np.arange(n) / n)
        frame_steps.append(frame_steps[-1] + n)
    grid = np.concatenate([*pieces, frame_times[-1:]])
    return grid, np.array(frame_steps)


def _task(plant: Plant, plan: MarkerTaskPlan) -> Task:
    if plan.type == "position":
        return PositionTask(plant, site=plan.site, name=plan.name)
    if plan.type == "orientation":
        return OrientationTask(plant, body=plan.body, name=plan.name)
    return SpatialTask(plant, body=plan.body, name=plan.name)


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
    """The goals-file description of a marker task: its target, priority, gains, weight."""
    if plan.type == "position":
        return TaskSpec(plan.name, "position", plan.site, frame="site", priority=plan.priority,
                        kp=config.kp, kd=config.kd, weight=plan.weight)
    return TaskSpec(plan.name, plan.type, plan.body, frame="body", priority=plan.priority,
                    kp=config.kp, kd=config.kd, weight=plan.weight)


def coordinate_specs(
    plans: Sequence[MarkerTaskPlan], config: TsdikConfig
) -> tuple[TaskSpec, ...]:
    """The ``<joint>_coordinate`` tasks of ``config.coordinates``, in their order.

    They share the level of the highest-priority marker task of ``plans`` (0 without
    plans) and weigh ``config.coordinates[joint][1]`` (> 0).
    """
    top = min((p.priority for p in plans), default=0)
    return tuple(
        TaskSpec(f"{joint}_coordinate", "coordinate", joint, frame="joint", priority=top,
                 kp=config.kp, kd=config.kd, weight=weight)
        for joint, (_, weight) in (config.coordinates or {}).items()
    )


def _initial_velocity(plant: Plant, tracked: list[_Tracked]) -> NDArray[np.float64]:
    """q̇ minimising Σ wᵢ ‖Jᵢ q̇ − v_d,ᵢ‖² over all tasks at t₀, exactly J_c q̇ = 0."""
    J = np.concatenate([e.scale * e.task.jacobian(plant) for e in tracked])
    rhs = np.concatenate([e.scale * e.v[0] for e in tracked])
    if plant.nc:
        _, s, vt = np.linalg.svd(plant.J_c)
        rank = int(np.sum(s > 1e-9 * s[0])) if s.size else 0
        Z = vt[rank:].T
    else:
        Z = np.eye(plant.nv)
    JZ_pinv, _ = pinv(J @ Z)
    return Z @ (JZ_pinv @ rhs)


def _plan(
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


def _marker_goals(
    plant: Plant,
    markers: MarkerTrajectory,
    plans: tuple[MarkerTaskPlan, ...],
    groups: tuple[BodyMarkers, ...],
    grid: NDArray[np.float64],
    reference_frame: int,
    config: TsdikConfig,
    notes: list[str],
) -> list[_Tracked]:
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
    tracked = [
        _Tracked(task_spec(sp.plan, config), _task(plant, sp.plan), *sp(grid), sp.valid(grid),
                 math.sqrt(sp.plan.weight))
        for sp in splines
    ]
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
    tracked: list[_Tracked],
    frame_times: NDArray[np.float64],
    samples: NDArray[np.float64],
    names: tuple[str, ...],
    grid: NDArray[np.float64],
    q0: NDArray[np.float64],
    config: TsdikConfig,
    notes: list[str],
) -> list[_Tracked]:
    """Marker position tasks with v_d, a_d of the least-squares fit (``feedforward='fit'``).

    The fit is the optimisation IK (:mod:`tsmc.solvers.ik_opt`) of every frame in range
    with the tasks' weights and ``config.coordinates``, warm-started from ``q0``; its site
    positions are splined and differentiated on the step grid. ``samples`` ``(T, N, 3)``
    [m] are the (bridged, filtered) markers ``names`` at ``frame_times``.
    """
    position = [e for e in tracked if e.spec.type == "position"]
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
        if e.spec.type == "position":
            fitted = np.isfinite(v[:, k]).all(axis=1)[:, None]
            e = dataclasses.replace(e, v=np.where(fitted, v[:, k], e.v),
                                    a=np.where(fitted, a[:, k], e.a))
            k += 1
        out.append(e)
    notes.append("marker goal velocities and accelerations from the least-squares fit of "
                 "the markers (optimisation IK of every frame), positions from the markers")
    return out


def _coordinate_goals(
    plant: Plant,
    plans: tuple[MarkerTaskPlan, ...],
    grid: NDArray[np.float64],
    q0: NDArray[np.float64],
    config: TsdikConfig,
    notes: list[str],
) -> list[_Tracked]:
    """Coordinate tasks of the config (with the markers' highest priority), then a hold
    at q₀ (lowest priority) for every joint that moves no tracked body."""
    model = plant.model
    n = grid.size
    zeros = np.zeros((n, 1))
    always = np.ones(n, dtype=bool)

    def entry(spec: TaskSpec, value: float) -> _Tracked:
        return _Tracked(spec, CoordinateTask(plant, joint=spec.target, name=spec.name),
                        np.full((n, 1), float(value)), zeros, zeros, always,
                        math.sqrt(spec.weight))

    coordinates = config.coordinates or {}
    out = [entry(spec, coordinates[spec.target][0]) for spec in coordinate_specs(plans, config)]
    lowest = 1 + max((p.priority for p in plans), default=0)
    for joint in _untracked_joints(model, plans):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if name in coordinates:
            continue
        value = float(q0[model.jnt_qposadr[joint]])
        out.append(entry(TaskSpec(f"{name}_hold", "coordinate", name, frame="joint",
                                  priority=lowest, kp=config.kp, kd=config.kd), value))
        notes.append(f"joint {name} moves no tracked body: held at its initial value "
                     f"{value:.4g} (lowest priority)")
    return out


def _levels(tracked: list[_Tracked]) -> list[list[_Tracked]]:
    """Tasks grouped by priority, highest (0) first."""
    levels: list[list[_Tracked]] = []
    for entry in sorted(tracked, key=lambda e: e.spec.priority):
        if levels and levels[-1][0].spec.priority == entry.spec.priority:
            levels[-1].append(entry)
        else:
            levels.append([entry])
    return levels


class _SiteBatch:
    """The position tasks of a level on sites with all three axes, evaluated together (one
    array operation for their errors and accelerations; MuJoCo's Jacobians per site)."""

    def __init__(self, level: Sequence[_Tracked]) -> None:
        self.members = [i for i, e in enumerate(level)
                        if isinstance(e.task, PositionTask) and e.task.frame.site_id >= 0
                        and tuple(e.task.axes) == (0, 1, 2)]
        self.others = sorted(set(range(len(level))) - set(self.members))
        chosen = [level[i] for i in self.members]
        self.sites = np.array([e.task.frame.site_id for e in chosen], dtype=np.int64)
        self.names = [e.spec.name for e in chosen]
        if chosen:  # (S, n, 3) goals, (S, n) validity, (n, 1) row scales
            self.x = np.stack([e.x for e in chosen], axis=1)
            self.v = np.stack([e.v for e in chosen], axis=1)
            self.a = np.stack([e.a for e in chosen], axis=1)
            self.valid = np.stack([e.valid for e in chosen], axis=1)
            self.scale = np.array([e.scale for e in chosen])[:, None]

    def terms(self, plant: Plant, k: int, v: NDArray[np.float64], kp: float, kd: float,
              record: tuple[dict[str, NDArray[np.float64]], int] | None):
        """``(J (3n, nv), b (3n,), ẍ (3n,), names)`` of the valid members at step k."""
        rows = np.flatnonzero(self.valid[k])
        if not rows.size:
            return None
        n = rows.size
        jac, jac_dot_qd = plant.site_position_jacobians(self.sites[rows])
        error = self.x[k, rows] - plant.data.site_xpos[self.sites[rows]]
        if record is not None:
            for r, j in enumerate(rows):
                record[0][self.names[j]][record[1]] = error[r]
        velocity = (jac @ v).reshape(n, 3)
        acc = self.a[k, rows] + kp * error + kd * (self.v[k, rows] - velocity)
        scale = self.scale[rows]
        rows_scale = np.repeat(scale[:, 0], 3)
        return (rows_scale[:, None] * jac, -(rows_scale * jac_dot_qd),
                (scale * acc).reshape(-1), [self.names[j] for j in rows])


def _step_terms(
    plant: Plant,
    levels: list[list[_Tracked]],
    k: int,
    v: NDArray[np.float64],
    kp: float,
    kd: float,
    record: tuple[dict[str, NDArray[np.float64]], int] | None,
    batches: Sequence[_SiteBatch] | None = None,
) -> list[TaskTerm]:
    """One :class:`TaskTerm` per level at step k: the stacked Jacobians, biases and the
    tracking law's accelerations, Eq. (35), of the tasks defined there, rows scaled by √w.

    ``record = (errors, frame)`` stores each task's error x_d ⊖ x at that frame.
    ``batches`` (one :class:`_SiteBatch` per level, made once) evaluate a level's site
    position tasks together; their rows come first (the level's solution does not depend on
    the order of its rows).

    A level with more rows m than DoFs (one position task per marker) is replaced by its
    equivalent nv rows: with the thin QR ``J = Q R``, ``(R, Qᵀ b, Qᵀ ẍ)``. The controller's
    level solution is invariant under an orthogonal change of the task rows (Λ = (J G Jᵀ)⁺
    transforms as Qᵀ Λ Q and τ, the null spaces and the rank are unchanged), and the rows
    left out have a zero Jacobian: they hold the part of the task no acceleration can
    change. So the level's pseudo-inverse is nv × nv instead of m × m (117 × 117 for 39
    markers), whose cost would grow with the cube of the number of markers.
    """
    terms = []
    for index, level in enumerate(levels):
        batch = _SiteBatch(level) if batches is None else batches[index]
        J_parts, b_parts, a_parts, names = [], [], [], []
        together = batch.terms(plant, k, v, kp, kd, record) if batch.members else None
        if together is not None:
            J_parts.append(together[0])
            b_parts.append(together[1])
            a_parts.append(together[2])
            names += together[3]
        for i in batch.others:
            e = level[i]
            if not e.valid[k]:
                continue
            J, b = e.task.jacobian_and_bias(plant)
            error = e.task.error(plant, e.x[k])
            if record is not None:
                record[0][e.spec.name][record[1]] = error
            acc = e.a[k] + kp * error + kd * (e.v[k] - J @ v)
            if e.scale != 1.0:  # weighted least squares within a level
                J, b, acc = e.scale * J, e.scale * b, e.scale * acc
            J_parts.append(J)
            b_parts.append(b)
            a_parts.append(acc)
            names.append(e.spec.name)
        if names:
            J, b, acc = (np.concatenate(J_parts), np.concatenate(b_parts),
                         np.concatenate(a_parts))
            if J.shape[0] > J.shape[1]:  # more rows than DoFs: the equivalent nv rows
                Q, J = np.linalg.qr(J)
                b, acc = Q.T @ b, Q.T @ acc
            terms.append(TaskTerm("+".join(names), J, b, acc))
    return terms


def run_tsdik(
    model: mujoco.MjModel,
    markers: MarkerTrajectory,
    *,
    q0: NDArray[np.float64],
    t0: float,
    t1: float,
    weights: Mapping[str, float] | None = None,
    config: TsdikConfig = TsdikConfig(),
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

    plans, groups, notes = _plan(model, markers, weights, config, source)
    plant = Plant(model)
    q, v, _, violation = project_state(plant, q0, np.zeros(model.nv),
                                       tolerance=config.projection_tolerance)

    t_goal = _time.perf_counter()
    frame_times = markers.time[rows]
    grid, frame_steps = _step_grid(frame_times, h_max)
    tracked = _marker_goals(plant, markers, plans, groups, grid, int(rows[0]), config, notes)
    tracked += _coordinate_goals(plant, plans, grid, q, config, notes)
    goals = _goal_set(tracked, frame_steps, frame_times, config, source)
    timings = {"goals": _time.perf_counter() - t_goal}

    levels = _levels(tracked)

    plant.set_state(q, v)
    active0 = [e for e in tracked if e.valid[0]]
    if active0:
        v = _initial_velocity(plant, active0)
        q, v, _, violation = project_state(plant, q, v, tolerance=config.projection_tolerance)

    n_frames = rows.size
    qpos = np.zeros((n_frames, model.nq))
    qvel = np.zeros((n_frames, model.nv))
    errors = {e.spec.name: np.full((n_frames, e.task.full_dim), np.nan) for e in tracked}
    max_violation = violation
    t_controller = t_integration = t_projection = 0.0
    frame_of_step = {int(s): f for f, s in enumerate(frame_steps)}
    steps = grid.size - 1
    midpoint = config.held_forces == "midpoint"
    valid = np.array([e.valid for e in tracked]).reshape(len(tracked), grid.size)
    # step k has the tasks of step k − 1 (τ continues smoothly there)
    same_tasks = np.concatenate([[False], np.all(valid[:, 1:] == valid[:, :-1], axis=0)])
    batches = [_SiteBatch(level) for level in levels]
    tau_previous = np.zeros(model.nv)
    for k in range(grid.size):
        tick = _time.perf_counter()
        if not (np.array_equal(plant.data.qpos, q) and np.array_equal(plant.data.qvel, v)):
            plant.set_state(q, v)
        frame = frame_of_step.get(k)
        if frame is not None:
            qpos[frame], qvel[frame] = q, v
        if k == steps:
            for e in tracked:
                if e.valid[k]:
                    errors[e.spec.name][frame] = e.task.error(plant, e.x[k])
            break
        projection = project(plant, c_model)
        terms = _step_terms(plant, levels, k, v, kp, kd,
                            None if frame is None else (errors, frame), batches)
        result = solve_priority(projection, terms)
        h = float(grid[k + 1] - grid[k])
        tau = result.tau
        if midpoint and same_tasks[k]:
            # the controller's τ extrapolated to the step's midpoint (held_forces='midpoint')
            tau = tau + 0.5 * (tau - tau_previous)
        tau_previous = result.tau
        if c_model is not ConstraintModel.A:
            qdd = hard_accelerations(plant, tau)
        else:
            qdd = result.qdd if tau is result.tau else projection.accelerations(tau)
        tock = _time.perf_counter()
        q, v = rk4_step(plant, q, v, tau, h, a0=qdd)
        tack = _time.perf_counter()
        q, v, _, violation = project_state(plant, q, v, tolerance=config.projection_tolerance,
                                           velocity_tolerance=config.projection_tolerance / h,
                                           t=float(grid[k + 1]))
        max_violation = max(max_violation, violation)
        t_controller += tock - tick
        t_integration += tack - tock
        t_projection += _time.perf_counter() - tack
    timings.update(controller=t_controller, integration=t_integration,
                   projection=t_projection, total=_time.perf_counter() - start)
    return TsdikResult(
        time=frame_times.copy(), qpos=qpos, qvel=qvel, goals=goals,
        task_errors=MappingProxyType(errors), notes=tuple(notes),
        constraint_violation_max=float(max_violation), timings=MappingProxyType(timings),
        steps=steps, timestep=h_max, plans=plans,
    )


def _goal_set(
    tracked: list[_Tracked],
    frame_steps: NDArray,
    frame_times: NDArray[np.float64],
    config: TsdikConfig,
    source: str,
) -> GoalSet:
    tasks = tuple(
        TaskGoals(e.spec, e.x[frame_steps], e.v[frame_steps], e.a[frame_steps])
        for e in tracked
    )
    metadata = {"source": source, "method": "tsdik",
                "orientation_fit": config.orientation_fit}
    if config.filter_hz is not None:
        metadata["filter_hz"] = repr(config.filter_hz)
    return GoalSet(frame_times.copy(), tasks, metadata)
