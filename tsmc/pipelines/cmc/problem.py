"""A CMC run's inputs, read and checked: :class:`CmcProblem` from :func:`prepare_cmc`.

Goals are either a task goals file (:mod:`tsmc.io.goals`; *task* mode, the paper's TSCMC,
Fig. 3) or a coordinates file (``.mot``/``.sto``, e.g. OpenSim's RRA kinematics; *joint*
mode: one coordinate task per coordinate, CMC's joint-space tracking on this plant); see
:mod:`tsmc.control.tracked`. The DoFs are split into dependent and independent ones
(:mod:`tsmc.plant.reduction`), the actuators set up (:mod:`tsmc.pipelines.cmc.actuators`)
and the initial state assembled on the constraints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.control.tracked import (
    TrackedTask,
    coordinate_levels,
    read_coordinate_goals,
    task_levels,
)
from tsmc.errors import InputError
from tsmc.io.goals import is_goals_file, read_goals
from tsmc.io.kinematics_filter import KinematicsFilter, cmc_filter
from tsmc.io.loads import read_external_loads
from tsmc.io.setups import read_actuator_set, read_cmc_tasks
from tsmc.model.coordinates import HINGE, SLIDE
from tsmc.model.coupling import default_qpos
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.pipelines.cmc.actuators import Actuators, default_actuators, set_actuators
from tsmc.pipelines.cmc.config import PROJECTION_TOLERANCE, CmcConfig
from tsmc.pipelines.cmc.fibers import FiberMuscles
from tsmc.plant import Plant
from tsmc.plant.dofs import dof_layout
from tsmc.plant.loads import AppliedLoads, apply_external_loads
from tsmc.plant.muscles import muscle_ids
from tsmc.plant.reduction import assemble_dependent, dependent_dofs, null_basis

__all__ = ["CmcProblem", "prepare_cmc"]


@dataclass(frozen=True, eq=False)
class CmcProblem:
    """A validated run: built by :func:`prepare_cmc`, run by
    :func:`tsmc.pipelines.cmc.loop.simulate_cmc`.

    Attributes:
        plant: The model's plant.
        mode: ``'task'`` (a task goals file) or ``'joint'`` (coordinate goals).
        levels: Tracked tasks by priority level, highest first.
        loads: External loads on the model, or ``None``.
        actuators: Reserve and residual actuators.
        dependent, independent: DoFs (:func:`tsmc.plant.reduction.dependent_dofs`).
        dof_labels: ``(nv,)`` DoF labels.
        t0: Start [s].
        intervals: Control intervals K.
        config: Settings.
        muscles: Muscle actuator ids.
        fibers: OpenSim's models of those muscles (``muscle_model`` ``'opensim'``), or
            ``None`` for MuJoCo's muscles.
        q0, v0: ``(nq,)``, ``(nv,)`` initial state, on the constraints.
        source: File name of the goals.
        kinematics_filter: The cutoff applied to the goals and why
            (:func:`tsmc.io.kinematics_filter.cmc_filter`).
    """

    plant: Plant
    mode: str
    levels: tuple[tuple[TrackedTask, ...], ...]
    loads: AppliedLoads | None
    actuators: Actuators
    dependent: NDArray[np.int64]
    independent: NDArray[np.int64]
    dof_labels: tuple[str, ...]
    t0: float
    intervals: int
    config: CmcConfig
    muscles: NDArray[np.int64]
    fibers: FiberMuscles | None
    q0: NDArray[np.float64]
    v0: NDArray[np.float64]
    source: str
    kinematics_filter: KinematicsFilter = KinematicsFilter(None, "")


def _initial_task_state(plant: Plant, levels: Sequence[Sequence[TrackedTask]], t: float,
                       dep: NDArray[np.int64], ind: NDArray[np.int64]
                       ) -> tuple[NDArray, NDArray]:
    """Pose and velocity matching the task goals at t.

    Damped Gauss–Newton on the stacked task errors from the model's default pose (its
    ``default`` keyframe, OpenSim's defaults in a converted model; else the reference pose),
    moved inside the joint ranges, assembled on the constraints at every iteration; then the
    least-squares velocity q̇ = Z (J Z)⁺ v_d in the constraint null space
    (:func:`~tsmc.plant.reduction.null_basis`). Starting from the default pose keeps the
    solution on the branch of the model's usual posture: from a singular reference pose the
    goals can be met on another branch (e.g. an elevated shoulder).
    """
    model = plant.model
    tracked = [tr for level in levels for tr in level]
    goals = [tr.goal(t) for tr in tracked]
    q = default_qpos(model)
    limited = [j for j in range(model.njnt) if model.jnt_limited[j]
               and int(model.jnt_type[j]) in (HINGE, SLIDE)]
    adr = np.array([model.jnt_qposadr[j] for j in limited], dtype=int)
    low, high = model.jnt_range[limited, 0], model.jnt_range[limited, 1]
    # start inside the joint ranges (a hinge at its limit is often a singular pose)
    margin = 0.1 * (high - low)
    q[adr] = np.clip(q[adr], low + margin, high - margin)
    v = np.zeros(model.nv)
    previous = np.inf
    for _ in range(100):
        q, v = assemble_dependent(plant, q, v, dep, ind, tolerance=PROJECTION_TOLERANCE)
        errors = np.concatenate([tr.task.error(plant, g.x) for tr, g in zip(tracked, goals,
                                                                           strict=True)])
        size, worst = float(np.linalg.norm(errors)), float(np.max(np.abs(errors)))
        # met, or within 0.1 mm (1e-4 rad) and no longer improving: the least-squares pose
        # of goals that do not fit exactly, or a joint held at its range
        if worst < 1e-10 or (worst < 1e-4 and size > previous * (1.0 - 1e-6)):
            break
        previous = size
        J = np.vstack([tr.task.jacobian(plant) for tr in tracked])  # noqa: N806
        step = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(J.shape[0]), errors)
        mujoco.mj_integratePos(model, q, step, 1.0)
        q[adr] = np.clip(q[adr], low, high)
    J = np.vstack([tr.task.jacobian(plant) for tr in tracked])  # noqa: N806
    v_goal = np.concatenate([
        np.zeros(tr.task.dim) if g.v is None else np.asarray(g.v).reshape(-1)[list(tr.task.axes)]
        for tr, g in zip(tracked, goals, strict=True)
    ])
    Z = null_basis(np.array(plant.J_c), dep, ind)  # noqa: N806 - q̇ = Z q̇_ind meets J_c q̇ = 0
    v = Z @ np.linalg.lstsq(J @ Z, v_goal, rcond=None)[0]
    return assemble_dependent(plant, q, v, dep, ind, tolerance=PROJECTION_TOLERANCE)


def prepare_cmc(
    goals: str | Path,
    plant: Plant,
    *,
    config: CmcConfig,
    tasks: str | Path | None = None,
    external_loads: str | Path | None = None,
    actuators: str | Path | None = None,
) -> CmcProblem:
    """Read and check every input of a run (nothing is simulated or written).

    The initial state matches the goals at t0: coordinates directly (dependent DoFs
    assembled, :func:`~tsmc.plant.reduction.assemble_dependent`), tasks by
    :func:`_initial_task_state`.

    Args:
        goals: A task goals ``.sto`` (task mode) or a coordinates ``.mot``/``.sto``.
        plant: The model's plant (its state is overwritten).
        config: Settings.
        tasks: OpenSim CMC task set (joint mode only).
        external_loads: OpenSim ExternalLoads XML.
        actuators: OpenSim CMC actuator force set (residuals and reserves).

    Raises:
        FileFormatError, UnknownNameError, InputError: A bad input (see
            :func:`~tsmc.control.tracked.task_levels`,
            :func:`~tsmc.control.tracked.coordinate_levels`,
            :func:`~tsmc.pipelines.cmc.actuators.set_actuators` and ``tsmc cmc --help``).
    """
    goals = Path(goals)
    model = plant.model
    if not goals.is_file():
        raise InputError(f"{goals}: no such goals file")
    if is_goals_file(goals):
        if tasks is not None:
            raise InputError(f"{tasks}: a CMC task set applies to coordinate goals only; "
                             f"{goals} is a task goals file")
        goal_set = read_goals(goals)
        kinematics_filter = cmc_filter(goals, config.kinematics_lowpass_hz,
                                       metadata=goal_set.metadata, times=None)
        levels = task_levels(plant, goal_set, str(goals), (config.kp, config.kd))
        mode, times = "task", goal_set.time
    else:
        cmc_tasks = None if tasks is None else read_cmc_tasks(tasks)
        table = read_coordinate_goals(plant, goals)
        kinematics_filter = cmc_filter(goals, config.kinematics_lowpass_hz,
                                       metadata=table[1].metadata,
                                       times=table[0].index.to_numpy(dtype=np.float64))
        levels, times = coordinate_levels(plant, goals, table, cmc_tasks,
                                          (config.kp, config.kd), kinematics_filter.cutoff_hz)
        mode = "joint"
    t0 = float(times[0]) if config.t0 is None else config.t0
    t1 = float(times[-1]) if config.t1 is None else config.t1
    eps = 1e-9
    if t0 < times[0] - eps or t1 > times[-1] + eps or not t1 > t0:
        raise InputError(f"time range {t0:.6g}..{t1:.6g} s is empty or outside the goals "
                         f"{times[0]:.6g}..{times[-1]:.6g} s of {goals}")
    intervals = int(math.floor((t1 - t0) / config.control_interval + 1e-9))
    if intervals < 1:
        raise InputError(f"time range {t0:.6g}..{t1:.6g} s is shorter than one control "
                         f"interval of {config.control_interval:g} s")
    loads = None
    if external_loads is not None:
        end = t0 + intervals * config.control_interval
        loads = apply_external_loads(model, read_external_loads(
            external_loads, lowpass_hz=config.loads_lowpass_hz, window=(t0, end)))
        loads.check_time_range(t0, end)
    muscles = muscle_ids(model)
    if config.actuation == "muscles" and muscles.size == 0:
        raise InputError("the model has no muscle actuators; valid: --actuation torque, or "
                         "a model with <muscle> actuators")
    fibers = _muscle_models(model, muscles, config) if config.actuation == "muscles" else None
    plant.set_state(model.qpos0, np.zeros(model.nv))
    dependent = dependent_dofs(plant)
    independent = np.setdiff1d(np.arange(model.nv), dependent)
    # initial state
    if mode == "joint":
        q = model.qpos0.copy()
        v = np.zeros(model.nv)
        for tr in levels[0]:
            g = tr.goal(t0)
            q[tr.task.qpos_adr] = g.x[0]
            v[tr.task.dof_adr] = g.v[0]
        q, v = assemble_dependent(plant, q, v, dependent, independent,
                                  tolerance=PROJECTION_TOLERANCE)
    else:
        q, v = _initial_task_state(plant, levels, t0, dependent, independent)
    plant.set_state(q, v)
    labels, trans, root = dof_layout(model)
    is_independent = np.zeros(model.nv, dtype=bool)
    is_independent[independent] = True
    n_muscles = int(muscles.size) if config.actuation == "muscles" else 0
    if actuators is None:
        acts = default_actuators(is_independent, labels, trans, root, config)
    else:
        acts = set_actuators(plant, read_actuator_set(actuators), Path(actuators),
                              is_independent, labels, trans, root, n_muscles, config)
    return CmcProblem(plant, mode, levels, loads, acts, dependent, independent, tuple(labels),
                    t0, intervals, config, muscles, fibers, q, v, goals.name, kinematics_filter)


def _muscle_models(model: mujoco.MjModel, muscles: NDArray[np.int64],
                   config: CmcConfig) -> FiberMuscles | None:
    """OpenSim's muscle models of the muscle actuators, as ``config.muscle_model`` asks
    (``None``: OpenSim's when the model records them, i.e. it was converted from .osim)."""
    if config.muscle_model == "mujoco":
        return None
    records = MuscleSet.from_mjmodel(model)
    if not records.m:
        if config.muscle_model == "opensim":
            raise InputError("the model records no OpenSim muscles (a model converted from "
                             ".osim does); valid: --muscle-model mujoco")
        return None
    return FiberMuscles(records, model, muscles)
