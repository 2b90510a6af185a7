"""The stacked rows of a priority level: Jacobian, bias and desired acceleration.

A priority level of :func:`tsmc.control.priority.solve_priority` is one
:class:`~tsmc.control.priority.TaskTerm`: the rows of its tasks stacked, each task's J,
J̇ q̇ and desired acceleration of Eq. (35),

    ẍ_d + k_p (x_d − x) + k_d (v_d − J q̇),

scaled by √weight. :class:`LevelRows` evaluates them at every control interval, the
coordinate tasks and site position tasks as arrays; :func:`error_layout` labels the
stacked errors (goal − actual [m or rad]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from tsmc.control.goals import goal_columns
from tsmc.control.priority import TaskTerm
from tsmc.control.tasks import CoordinateTask, PositionTask
from tsmc.control.tracked import TrackedTask
from tsmc.plant import Plant

__all__ = ["LevelRows", "error_layout"]


class LevelRows:
    """The stacked rows of one priority level, evaluated at every interval.

    The tasks of a level are stacked, each task's rows (J, b and the desired acceleration
    of Eq. 35) scaled by √weight: a weighted least-squares term when the level is
    over-determined. Tasks whose goals are columns of one source (the coordinates spline of
    joint-space CMC, or a goals file's table) read that source once per interval, and two
    kinds of them are evaluated as arrays:

    * coordinate tasks: their Jacobian rows are constant (√weight at their DoF), their bias
      is zero;
    * position tasks on sites with all three axes: Jacobians and J̇ q̇ by
      :meth:`~tsmc.plant.Plant.site_position_jacobians`.

    The other tasks are evaluated one by one.
    """

    def __init__(self, plant: Plant, level: Sequence[TrackedTask]) -> None:
        self.level = level
        self.name = "+".join(tr.task.name for tr in level)
        offsets = np.cumsum([0, *(tr.task.dim for tr in level)])
        self.n = int(offsets[-1])
        columns = [goal_columns(tr.goal) for tr in level]
        self.source = next((c[0] for c in columns if c is not None), None)
        shared = [c is not None and c[0] is self.source for c in columns]
        batch = [i for i, tr in enumerate(level)
                 if shared[i] and isinstance(tr.task, CoordinateTask)]
        sites = [i for i, tr in enumerate(level)
                 if shared[i] and isinstance(tr.task, PositionTask)
                 and tr.task.frame.site_id >= 0 and tuple(tr.task.axes) == (0, 1, 2)]
        batched = set(batch) | set(sites)
        self.others = [(level[i], int(offsets[i]), int(offsets[i + 1]))
                       for i in range(len(level)) if i not in batched]

        def gather(members, width):
            chosen = [level[i] for i in members]
            rows = (offsets[members][:, None] + np.arange(width)).reshape(-1).astype(np.int64)
            x = np.concatenate([columns[i][1] for i in members]) if members else rows
            v = np.concatenate([columns[i][2] for i in members]) if members else rows
            gains = [np.repeat([getattr(tr, g) for tr in chosen], width)
                     for g in ("weight", "kp", "kd")]
            return chosen, rows, x, v, np.sqrt(gains[0]), gains[1], gains[2]

        chosen, self.rows, self.x_cols, self.v_cols, self.scale, self.kp, self.kd = gather(
            batch, 1)
        self.qpos = np.array([tr.task.qpos_adr for tr in chosen], dtype=np.int64)
        self.dofs = np.array([tr.task.dof_adr for tr in chosen], dtype=np.int64)
        self.J = np.zeros((self.n, plant.nv))  # coordinate rows set once
        self.J[self.rows, self.dofs] = self.scale
        (on_sites, self.site_rows, self.site_x, self.site_v, self.site_scale, self.site_kp,
         self.site_kd) = gather(sites, 3)
        self.site_ids = np.array([tr.task.frame.site_id for tr in on_sites], dtype=np.int64)

    def term(self, plant: Plant, t: float) -> tuple[TaskTerm, NDArray[np.float64]]:
        """``(TaskTerm, error (n,))`` at the plant's state and time t."""
        jac, bias, acc, error = self.J.copy(), np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        qvel = plant.data.qvel
        if self.rows.size or self.site_ids.size:
            x, v, a = self.source.arrays(t)
        if self.rows.size:
            e = x[self.x_cols] - plant.data.qpos[self.qpos]
            error[self.rows] = e
            acc[self.rows] = self.scale * (a[self.v_cols] + self.kp * e
                                           + self.kd * (v[self.v_cols] - qvel[self.dofs]))
        if self.site_ids.size:
            j, jdq = plant.site_position_jacobians(self.site_ids)
            e = x[self.site_x] - plant.data.site_xpos[self.site_ids].reshape(-1)
            rows, scale = self.site_rows, self.site_scale
            jac[rows] = scale[:, None] * j
            bias[rows] = -scale * jdq
            acc[rows] = scale * (a[self.site_v] + self.site_kp * e
                                 + self.site_kd * (v[self.site_v] - j @ qvel))
            error[rows] = e
        for tr, lo, hi in self.others:
            j, b = tr.task.jacobian_and_bias(plant)
            goal = tr.goal(t)
            axes = list(tr.task.axes)
            e = tr.task.error(plant, goal.x)
            # Eq. (35), as tracking_acceleration, reusing J (v = J q̇) and the error
            a_d = 0.0 if goal.a is None else np.asarray(goal.a).reshape(-1)[axes]
            v_d = 0.0 if goal.v is None else np.asarray(goal.v).reshape(-1)[axes]
            scale = math.sqrt(tr.weight)
            jac[lo:hi] = scale * j
            bias[lo:hi] = scale * b
            acc[lo:hi] = scale * (a_d + tr.kp * e + tr.kd * (v_d - j @ qvel))
            error[lo:hi] = e
        return TaskTerm(self.name, jac, bias, acc), error


_AXIS_NAMES = {
    "position": ("x", "y", "z"),
    "orientation": ("rx", "ry", "rz"),
    "spatial": ("rx", "ry", "rz", "x", "y", "z"),
    "coordinate": ("",),
}


def error_layout(levels: Sequence[Sequence[TrackedTask]]
                 ) -> tuple[tuple[str, ...], tuple[tuple[str, str, tuple[int, ...]], ...]]:
    """Column labels of the stacked task errors and the parts summarised together.

    Returns:
        ``(labels, parts)``: one label per error row (``<task>/<axis>``, the task's name
        for a coordinate), and per task part ``(name, unit, columns)``: a spatial task
        gives an ``:orientation`` part [rad] and a ``:position`` part [m], other tasks one
        part (``'m'`` for positions and slide coordinates, else ``'rad'``).
    """
    labels: list[str] = []
    parts = []
    for level in levels:
        for tr in level:
            task = tr.task
            start = len(labels)
            for a in task.axes:
                axis = _AXIS_NAMES[tr.kind][a]
                labels.append(f"{task.name}/{axis}" if axis else task.name)
            cols = list(range(start, len(labels)))
            if tr.kind == "spatial":
                rot = tuple(c for c, a in zip(cols, task.axes, strict=True) if a < 3)
                pos = tuple(c for c, a in zip(cols, task.axes, strict=True) if a >= 3)
                if rot:
                    parts.append((f"{task.name}:orientation", "rad", rot))
                if pos:
                    parts.append((f"{task.name}:position", "m", pos))
                continue
            unit = "m" if tr.kind == "position" or tr.translational else "rad"
            parts.append((task.name, unit, tuple(cols)))
    return tuple(labels), tuple(parts)
