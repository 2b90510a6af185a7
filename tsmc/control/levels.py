"""The stacked rows of a priority level: Jacobian, bias and desired acceleration.

A priority level of :func:`tsmc.control.priority.solve_priority` is one
:class:`~tsmc.control.priority.TaskTerm`: the rows of its tasks stacked, each task's J,
J̇ q̇ and desired acceleration of Eq. (35),

    ẍ_d + k_p (x_d − x) + k_d (v_d − J q̇),

scaled by √weight. :class:`LevelRows` evaluates them at each control time for TSCMC
(:func:`tsmc.pipelines.cmc.loop.simulate_cmc`), TSDIK (:func:`tsmc.pipelines.tsdik.run_tsdik`)
and :func:`tsmc.pipelines.simulate.simulate`, the coordinate tasks and site position tasks
as arrays; :func:`error_layout` labels the stacked errors (goal − actual [m or rad]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from tsmc.control.goals import CachedSpline, GridGoals, SampledGoal, goal_columns
from tsmc.control.priority import TaskTerm
from tsmc.control.tasks import CoordinateTask, PositionTask
from tsmc.control.tracked import TrackedTask
from tsmc.plant import Plant

__all__ = ["LevelRows", "error_layout"]


class LevelRows:
    """The stacked rows of one priority level, evaluated at each control time.

    The tasks of a level are stacked in their order, each task's rows (J, b and the
    desired acceleration of Eq. 35) scaled by √weight: a weighted least-squares term when
    the level is over-determined. Tasks whose goals are columns of one source (the
    coordinates spline of joint-space CMC, a goals file's table, TSDIK's step samples)
    read that source once per time, and two kinds of them are evaluated as arrays:

    * coordinate tasks: their Jacobian rows are constant (√weight at their DoF), their bias
      is zero;
    * position tasks on sites with all three axes: Jacobians and J̇ q̇ by
      :meth:`~tsmc.plant.Plant.site_position_jacobians`.

    The other tasks are evaluated one by one. A task whose goal is a
    :class:`~tsmc.control.goals.GridGoals` column undefined at the time is left out of
    the level there (its error is NaN).

    With ``compress``, a level with more rows m than DoFs (one position task per marker)
    is replaced by its equivalent nv rows: with the thin QR ``J = Q R``,
    ``(R, Qᵀ b, Qᵀ ẍ)``. The controller's level solution is invariant under an orthogonal
    change of the task rows (Λ = (J G Jᵀ)⁺ transforms as Qᵀ Λ Q and τ, the null spaces and
    the rank are unchanged), and the rows left out have a zero Jacobian: they hold the
    part of the task no acceleration can change. So the level's pseudo-inverse is
    nv × nv instead of m × m, whose cost grows with the cube of the number of markers.
    The level's task force f is then in the rotated rows, not per task.

    Args:
        plant: The plant.
        level: The level's tasks, in row order.
        compress: Replace a level with more rows than DoFs by its thin-QR equivalent.
    """

    def __init__(self, plant: Plant, level: Sequence[TrackedTask], *,
                 compress: bool = False) -> None:
        self.level = level
        self.compress = compress
        self.name = "+".join(tr.task.name for tr in level)
        offsets = np.cumsum([0, *(tr.task.dim for tr in level)])
        self.offsets = offsets
        self.n = int(offsets[-1])
        self.dims = np.diff(offsets)
        columns = [goal_columns(tr.goal) for tr in level]
        self.source = next((c[0] for c in columns if c is not None), None)
        shared = [c is not None and c[0] is self.source for c in columns]
        batch = [i for i, tr in enumerate(level)
                 if shared[i] and isinstance(tr.task, CoordinateTask)]
        sites = [i for i, tr in enumerate(level)
                 if shared[i] and isinstance(tr.task, PositionTask)
                 and tr.task.frame.site_id >= 0 and tuple(tr.task.axes) == (0, 1, 2)]
        batched = set(batch) | set(sites)
        self.others = [(i, level[i], int(offsets[i]), int(offsets[i + 1]))
                       for i in range(len(level)) if i not in batched]
        gridded = [(tr.goal.table, tr.goal.index) for tr in level
                   if isinstance(tr.goal, SampledGoal) and isinstance(tr.goal.table, GridGoals)]
        # per grid table: (table, the level's task positions, the table's task indices),
        # so that a step looks each table up once
        self.validity: list[tuple[GridGoals, NDArray[np.int64], NDArray[np.int64]]] = []
        if len(gridded) == len(level):
            for table in {id(t): t for t, _ in gridded}.values():
                members = [(k, index) for k, (t, index) in enumerate(gridded) if t is table]
                self.validity.append((table, np.array([k for k, _ in members], dtype=np.int64),
                                      np.array([i for _, i in members], dtype=np.int64)))

        def gather(members, width):
            chosen = [level[i] for i in members]
            rows = (offsets[members][:, None] + np.arange(width)).reshape(-1).astype(np.int64)
            x = np.concatenate([columns[i][1] for i in members]) if members else rows
            v = np.concatenate([columns[i][2] for i in members]) if members else rows
            gains = [np.concatenate([np.broadcast_to(np.asarray(getattr(tr, g), dtype=float),
                                                     (width,)) for tr in chosen])
                     if chosen else np.zeros(0) for g in ("weight", "kp", "kd")]
            return chosen, rows, x, v, np.sqrt(gains[0]), gains[1], gains[2]

        chosen, self.rows, self.x_cols, self.v_cols, self.scale, self.kp, self.kd = gather(
            batch, 1)
        self.qpos = np.array([tr.task.qpos_adr for tr in chosen], dtype=np.int64)
        self.dofs = np.array([tr.task.dof_adr for tr in chosen], dtype=np.int64)
        self.J = np.zeros((self.n, plant.nv))  # coordinate rows set once
        self.J[self.rows, self.dofs] = self.scale
        self.site_members = np.array(sites, dtype=np.int64)
        (on_sites, self.site_rows, self.site_x, self.site_v, self.site_scale, self.site_kp,
         self.site_kd) = gather(sites, 3)
        self.site_ids = np.array([tr.task.frame.site_id for tr in on_sites], dtype=np.int64)

    def defined(self, t: float) -> NDArray[np.bool_] | None:
        """``(n_tasks,)`` whether each task's goal is defined at t; ``None``: all are."""
        if not self.validity:
            return None
        defined = np.empty(len(self.level), dtype=bool)
        for table, members, indices in self.validity:
            defined[members] = table.defined(t)[indices]
        return defined

    def _site_arrays(self, defined: NDArray[np.bool_] | None) -> tuple[NDArray, ...]:
        """Site ids and per-row rows, goal columns, scales and gains of the defined sites."""
        arrays = (self.site_rows, self.site_x, self.site_v, self.site_scale, self.site_kp,
                  self.site_kd)
        if defined is None:
            return self.site_ids, *arrays
        keep = defined[self.site_members]
        rows = np.repeat(keep, 3)
        return self.site_ids[keep], *(a[rows] for a in arrays)

    def _evaluate(self, plant: Plant, t: float) -> tuple[NDArray[np.float64], ...]:
        """``(J, b, feedforward, feedback, error)`` of every row at the plant's state and t:
        the desired acceleration of Eq. (35) is ``feedforward + feedback``, √weight ẍ_d and
        √weight (k_p (x_d − x) + k_d (v_d − J q̇)); rows of undefined tasks hold zeros."""
        defined = self.defined(t)
        jac, bias = self.J.copy(), np.zeros(self.n)
        ff, fb, error = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        qvel = plant.data.qvel
        if self.rows.size or self.site_ids.size:
            x, v, a = self.source.arrays(t)
        if self.rows.size:
            e = x[self.x_cols] - plant.data.qpos[self.qpos]
            error[self.rows] = e
            ff[self.rows] = self.scale * a[self.v_cols]
            fb[self.rows] = self.scale * (self.kp * e + self.kd * (v[self.v_cols]
                                                                   - qvel[self.dofs]))
        site_ids, rows, site_x, site_v, scale, kp, kd = self._site_arrays(defined)
        if site_ids.size:
            j, jdq = plant.site_position_jacobians(site_ids)
            e = x[site_x] - plant.data.site_xpos[site_ids].reshape(-1)
            jac[rows] = scale[:, None] * j
            bias[rows] = -scale * jdq
            ff[rows] = scale * a[site_v]
            fb[rows] = scale * (kp * e + kd * (v[site_v] - j @ qvel))
            error[rows] = e
        for i, tr, lo, hi in self.others:
            if defined is not None and not defined[i]:
                continue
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
            ff[lo:hi] = scale * a_d
            fb[lo:hi] = scale * (np.asarray(tr.kp) * e + np.asarray(tr.kd) * (v_d - j @ qvel))
            error[lo:hi] = e
        return defined, jac, bias, ff, fb, error

    def prefetch(self, times: NDArray[np.float64]) -> None:
        """Evaluate the level's shared goals at all ``times`` [s] at once, for the
        evaluations at exactly those times, where they come from one spline of the
        coordinates (:meth:`~tsmc.control.goals.CachedSpline.prefetch`); other goal
        sources are read per time as before."""
        if isinstance(self.source, CachedSpline):
            self.source.prefetch(times)

    def feedback(self, plant: Plant, t: float) -> NDArray[np.float64]:
        """``(n,)`` the feedback part of Eq. (35), √weight (k_p e + k_d ė), at the plant's
        state and t (zeros for undefined tasks): what :meth:`term` takes as
        ``feedback`` to plan at another state with the errors of this one."""
        return self._evaluate(plant, t)[4]

    def term(self, plant: Plant, t: float, *, feedback: NDArray[np.float64] | None = None
             ) -> tuple[TaskTerm | None, NDArray[np.float64]]:
        """``(TaskTerm, error (n,))`` at the plant's state and time t (:meth:`evaluate`)."""
        term, error, _ = self.evaluate(plant, t, feedback=feedback)
        return term, error

    def evaluate(self, plant: Plant, t: float, *, feedback: NDArray[np.float64] | None = None
                 ) -> tuple[TaskTerm | None, NDArray[np.float64], NDArray[np.float64]]:
        """``(TaskTerm, error (n,), feedback (n,))`` at the plant's state and time t; the
        term is ``None`` when no task of the level is defined at t, and ``feedback`` is
        that of the plant's state (:meth:`feedback`), whatever was planned with.

        Args:
            plant: The plant at the state of the term's J and J̇ q̇.
            t: Time [s] of the goals.
            feedback: ``(n,)`` feedback rows (:meth:`feedback`) to use in place of those
                at the plant's state: the desired acceleration is then ẍ_d(t) plus the
                feedback of the state they came from (OpenSim CMC's target-time plan).
        """
        defined, jac, bias, ff, fb, error = self._evaluate(plant, t)
        acc = ff + (fb if feedback is None else feedback)
        name = self.name
        if defined is not None and not defined.all():
            keep = np.repeat(defined, self.dims)
            error[~keep] = np.nan
            if not keep.any():
                return None, error, fb
            jac, bias, acc = jac[keep], bias[keep], acc[keep]
            name = "+".join(tr.task.name for tr, ok in zip(self.level, defined, strict=True)
                            if ok)
        if self.compress and jac.shape[0] > jac.shape[1]:  # the equivalent nv rows
            Q, jac = np.linalg.qr(jac)  # noqa: N806
            bias, acc = Q.T @ bias, Q.T @ acc
        return TaskTerm(name, jac, bias, acc), error, fb


def error_layout(levels: Sequence[Sequence[TrackedTask]]
                 ) -> tuple[tuple[str, ...], tuple[tuple[str, str, tuple[int, ...]], ...]]:
    """Column labels of the stacked task errors and the parts summarised together.

    Labels and units are the task classes' (``axis_labels``, ``axis_units``,
    ``error_parts`` of :class:`tsmc.control.tasks.Task`).

    Returns:
        ``(labels, parts)``: one label per error row (``<task>/<axis>``, the task's name
        for an empty axis label, as a coordinate's), and per task part
        ``(name, unit, columns)``: a task with ``error_parts`` (spatial) gives one part
        ``<task>:<part>`` per part with selected axes (``:orientation`` [rad],
        ``:position`` [m]); other tasks one part in the unit of their first selected axis
        (``'m'`` for a coordinate on a slide).
    """
    labels: list[str] = []
    parts = []
    for level in levels:
        for tr in level:
            task = tr.task
            start = len(labels)
            for a in task.axes:
                axis = task.axis_labels[a]
                labels.append(f"{task.name}/{axis}" if axis else task.name)
            cols = list(range(start, len(labels)))
            if task.error_parts:
                for part, full in task.error_parts:
                    chosen = range(full.start, full.stop)
                    members = tuple(c for c, a in zip(cols, task.axes, strict=True)
                                    if a in chosen)
                    if members:
                        parts.append((f"{task.name}:{part}", task.axis_units[full.start],
                                      members))
                continue
            unit = task.axis_units[task.axes[0]]
            parts.append((task.name, unit, tuple(cols)))
    return tuple(labels), tuple(parts)
