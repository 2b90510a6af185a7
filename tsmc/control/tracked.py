"""Tracked tasks: a task with its goal trajectory, PD gains and weight, built from inputs.

A run's tasks are grouped by priority level (tuples of :class:`TrackedTask`, highest
priority first). For TSCMC two inputs give them:

* a task goals file (:class:`tsmc.io.goals.GoalSet`): position, orientation, spatial and
  coordinate tasks with their priorities, gains and weights (:func:`task_levels`); the
  goals are a :class:`~tsmc.control.goals.SampledGoals` of the file's samples;
* a coordinates file (``.mot``/``.sto``) with, optionally, an OpenSim CMC task set
  (:func:`coordinate_levels`): one coordinate task per coordinate in one level; the task
  set chooses the tracked coordinates (``on`` and ``active``), their gains (``kp``,
  ``kv``) and weights. The goals are a :class:`~tsmc.control.goals.CachedSpline` of the
  coordinates, low-pass filtered first when asked: their accelerations come from the
  spline's second derivative, which measurement noise would dominate.

Tasks of one level are stacked with their rows scaled by √weight
(:class:`tsmc.control.levels.LevelRows`): a weighted least-squares term; a level the DoFs
can meet exactly is met whatever the weights.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.control.goals import CachedSpline, SampledGoal, SampledGoals, SplineGoal
from tsmc.control.specs import goal_types, task_from_spec
from tsmc.control.tasks import CoordinateTask, Task
from tsmc.control.tracking import Goal
from tsmc.errors import InputError, UnknownNameError
from tsmc.geometry.splines import PositionSpline
from tsmc.io.filters import lowpass_iir
from tsmc.io.goals import GoalSet
from tsmc.io.plausibility import check_coordinate_ranges, check_values
from tsmc.io.setups import CmcJointTask
from tsmc.io.storage import (
    StorageHeader,
    read_storage,
    storage_column_kind,
    storage_column_name,
)
from tsmc.model.coordinates import HINGE, SLIDE
from tsmc.plant import Plant
from tsmc.plant.mujoco_compat import object_names

__all__ = [
    "DEFAULT_JOINT_GAINS",
    "TrackedTask",
    "coordinate_levels",
    "read_coordinate_goals",
    "task_levels",
]

DEFAULT_JOINT_GAINS = (100.0, 20.0)
"""(kp [1/s²], kd [1/s]) of coordinate goals without a CMC task set (CMC's usual gains)."""


@dataclass(frozen=True, eq=False)
class TrackedTask:
    """A task with its goal function, the gains of its tracking law, Eq. (35), and weight.

    The one tracked-task type of TSCMC (:func:`tsmc.pipelines.cmc.loop.simulate_cmc`),
    TSDIK (:func:`tsmc.pipelines.tsdik.run_tsdik`) and
    :func:`tsmc.pipelines.simulate.simulate`; the goal is read from a source of
    :mod:`tsmc.control.goals`.

    Attributes:
        task: The task (any class of :data:`tsmc.control.tasks.TASK_TYPES`).
        goal: t [s] -> desired (x, v, a) in the task's full coordinates.
        kp: Position gain k_p [1/s²], a number or one per selected axis.
        kd: Velocity gain k_d [1/s], a number or one per selected axis.
        weight: Rows scaled by √weight inside the priority level.

    Raises:
        InputError: A gain that is neither a number nor one per selected axis.
    """

    task: Task
    goal: Callable[[float], Goal]
    kp: float | tuple[float, ...] = 200.0
    kd: float | tuple[float, ...] = 20.0
    weight: float = 1.0

    def __post_init__(self) -> None:
        for what in ("kp", "kd"):
            shape = np.shape(getattr(self, what))
            if shape not in ((), (self.task.dim,)):
                raise InputError(f"task '{self.task.name}': {what} must be a number or "
                                 f"{self.task.dim} numbers, got {shape}")


def task_levels(plant: Plant, goals: GoalSet, where: str,
                gains: tuple[float | None, float | None]
                ) -> tuple[tuple[TrackedTask, ...], ...]:
    """The tasks of a goals file by priority level.

    Args:
        plant: The model's plant.
        goals: The goals file's contents.
        where: The file, for error messages.
        gains: ``(kp, kd)`` replacing every task's gains; ``None``: the file's.

    Raises:
        UnknownNameError: A target is not in the model.
        FileFormatError, UnknownNameError, InputError: A task that does not fit its type
            (:func:`tsmc.control.specs.goal_types`).
    """
    types = goal_types(goals)
    table = SampledGoals(goals.time, [(tg.x, tg.v, tg.a, cls.quaternion)
                                      for tg, cls in zip(goals.tasks, types, strict=True)])
    index = {id(tg): i for i, tg in enumerate(goals.tasks)}
    levels = []
    for level in goals.levels():
        tracked = []
        for tg in level:
            spec = tg.spec
            task = task_from_spec(plant, spec, f"{where}, task '{spec.name}'")
            tracked.append(TrackedTask(
                task=task, goal=SampledGoal(table, index[id(tg)]),
                kp=spec.kp if gains[0] is None else gains[0],
                kd=spec.kd if gains[1] is None else gains[1],
                weight=spec.weight,
            ))
        levels.append(tuple(tracked))
    return tuple(levels)


def read_coordinate_goals(plant: Plant, path: Path) -> tuple[pd.DataFrame, StorageHeader]:
    """``(table, header)`` of a coordinates file (``.mot``/``.sto``), the model's hinge
    columns in radians (degrees converted as the header says), for
    :func:`coordinate_levels`."""
    model = plant.model
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    hinges = {n for j, n in enumerate(joints) if int(model.jnt_type[j]) == HINGE}
    return read_storage(path, rotational=lambda c: storage_column_name(c) in hinges)


def coordinate_levels(
    plant: Plant,
    path: Path,
    goals: tuple[pd.DataFrame, StorageHeader],
    tasks: Sequence[CmcJointTask] | None,
    gains: tuple[float | None, float | None],
    lowpass_hz: float | None,
) -> tuple[tuple[tuple[TrackedTask, ...], ...], NDArray[np.float64]]:
    """One coordinate task per coordinate column (or per task of a CMC task set).

    Args:
        plant: The model's plant.
        path: Coordinates file (``.mot``/``.sto``), named in the messages.
        goals: Its ``(table, header)`` from :func:`read_coordinate_goals`.
        tasks: CMC task set, or ``None``: every coordinate column with
            :data:`DEFAULT_JOINT_GAINS` and weight 1.
        gains: ``(kp, kd)`` replacing the gains of every task; ``None``: the task set's
            (or the defaults).
        lowpass_hz: Cutoff [Hz] of OpenSim's kinematics filter
            (:func:`tsmc.io.filters.lowpass_iir`) applied to the coordinates before they
            are splined; ``None`` or ≤ 0: not filtered.

    Returns:
        ``((level,), times)``: one level of coordinate tasks and the ``(T,)`` sample
        times [s].

    Raises:
        UnknownNameError: A column or task names no scalar coordinate of the model, or a
            task's coordinate has no column.
        InputError: No coordinate columns, fewer than 2 or unordered times, or no task of
            the set on and active, or a weight ≤ 0.
    """
    model = plant.model
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    scalar = [n for j, n in enumerate(joints) if int(model.jnt_type[j]) in (HINGE, SLIDE)]
    data, header = goals
    columns: dict[str, int] = {}
    for i, label in enumerate(data.columns):
        if storage_column_kind(label) not in ("", "value"):
            continue
        name = storage_column_name(label)
        if name not in scalar:
            raise UnknownNameError("coordinate", name, scalar, where=f"{path} (goal column)")
        columns[name] = i
    if not columns:
        raise InputError(f"{path}: no coordinate columns to track")
    times = data.index.to_numpy(dtype=np.float64)
    if times.size < 2 or np.any(np.diff(times) <= 0.0):
        raise InputError(f"{path}: coordinate goals need 2 or more strictly increasing times")
    if tasks is None:
        kp, kd = DEFAULT_JOINT_GAINS
        chosen = [(name, kp if gains[0] is None else gains[0],
                   kd if gains[1] is None else gains[1], 1.0) for name in columns]
    else:
        chosen = []
        missing = [t for t in tasks if t.on and t.active and t.coordinate not in scalar]
        if missing:
            task, more = missing[0], [t.coordinate for t in missing[1:]]
            also = f"; the set's {', '.join(more)} are not in the model either" if more else ""
            raise UnknownNameError("coordinate", task.coordinate, scalar,
                                   where=f"{task.where} (CMC task '{task.name}'{also})")
        for task in tasks:
            if not (task.on and task.active):
                continue
            if task.coordinate not in columns:
                raise UnknownNameError("goal column", task.coordinate, list(columns),
                                       where=f"{path} (CMC task '{task.name}')")
            if not task.weight > 0.0:
                raise InputError(f"CMC task '{task.name}': weight must be > 0, got "
                                 f"{task.weight}")
            chosen.append((task.coordinate, task.kp if gains[0] is None else gains[0],
                           task.kv if gains[1] is None else gains[1], task.weight))
        if not chosen:
            raise InputError("the CMC task set has no task that is on and active")
    names = [name for name, _, _, _ in chosen]
    values = data.iloc[:, [columns[n] for n in names]].to_numpy(dtype=np.float64)
    first_line = header.first_data_line or None
    check_values(path, values, [str(data.columns[columns[n]]) for n in names], first_line,
                 gaps="coordinate goals have no gaps (fill them before tracking)",
                 columns=[columns[n] for n in names])
    check_coordinate_ranges(path, model, values, names, [columns[n] for n in names],
                            first_line)
    if lowpass_hz is not None and lowpass_hz > 0:
        values = lowpass_iir(times, values, lowpass_hz)
    spline = CachedSpline(PositionSpline(times, values))
    level = tuple(
        TrackedTask(CoordinateTask(plant, joint=name, name=name), SplineGoal(spline, i), kp, kd,
                    weight)
        for i, (name, kp, kd, weight) in enumerate(chosen)
    )
    return (level,), times
