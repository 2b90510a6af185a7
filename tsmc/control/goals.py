"""Goal trajectories of tracked tasks: sampled goals evaluated at any time.

Three sources give the goal x_d, v_d, a_d of Eq. (35) at a simulation time t:

* :class:`SampledGoals`: the samples of a goals file (:mod:`tsmc.io.goals`), positions
  and coordinates by the quintic Hermite interpolant of (x, ẋ, ẍ) at the sample times
  (:func:`hermite5_weights`), quaternions linearly and renormalised;
* :class:`CachedSpline`: a :class:`~tsmc.geometry.splines.PositionSpline` of all sampled
  coordinates (joint-space goals);
* :class:`GridGoals`: goals sampled on the step times of a loop (TSDIK's), read at those
  times only, each task defined or not at each step;
* :class:`FunctionGoal`: a user's goal function of t (:func:`tsmc.pipelines.simulate.simulate`).

Each source evaluates all its tasks at once and keeps the last time's arrays; the goal of
one task (:class:`SampledGoal`, :class:`SplineGoal`) is a view of its columns, and
:func:`goal_columns` gives those columns to code that reads the arrays directly
(:class:`tsmc.control.levels.LevelRows`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.control.tasks import Task
from tsmc.control.tracking import Goal
from tsmc.errors import InputError
from tsmc.geometry.splines import PositionSpline

__all__ = [
    "CachedSpline",
    "FunctionGoal",
    "GoalFunction",
    "GridGoals",
    "SampledGoal",
    "SampledGoals",
    "SplineGoal",
    "goal_columns",
    "hermite5_weights",
]

_HERMITE5 = np.array([  # quintic Hermite basis on s ∈ [0, 1]: rows p₀, v₀Δ, a₀Δ², a₁Δ², v₁Δ, p₁
    [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
    [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
    [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
    [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
    [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
    [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
])  # columns: coefficients of s⁰ … s⁵


def hermite5_weights(s: float, dt: float) -> NDArray[np.float64]:
    """``(3, 6)`` weights of (p₀, v₀, a₀, a₁, v₁, p₁) giving p, ṗ, p̈ at s = (t − t₀)/Δ of
    the quintic that matches position, velocity and acceleration at both ends."""
    powers = s ** np.arange(6)
    d1 = np.arange(6) * np.concatenate([[0.0], s ** np.arange(5)])
    d2 = np.arange(6) * (np.arange(6) - 1) * np.concatenate([[0.0, 0.0], s ** np.arange(4)])
    basis = np.stack([powers, d1 / dt, d2 / dt**2]) @ _HERMITE5.T
    return basis * np.array([1.0, dt, dt**2, dt**2, dt, 1.0])


class SampledGoals:
    """Goals of several tasks sampled on one time grid, evaluated together at each time.

    Positions (and coordinates) with their velocities and accelerations follow the quintic
    Hermite interpolant of the samples (x, ẋ, ẍ at both ends of each sample interval), so
    each goal is C² and its derivatives are those of its position; quaternions are
    interpolated linearly and renormalised, angular velocities and accelerations linearly.
    (Linear interpolation of positions is off the path by up to Δ² |ẍ| / 8, and its
    acceleration is not that of its position.) Outside the samples the goals are
    extrapolated linearly.

    Args:
        time: ``(T,)`` strictly increasing sample times [s].
        tasks: Per task ``(x, v, a, quaternion)``: ``(T, n_x)``, ``(T, n_v)``, ``(T, n_v)``
            samples and the columns of x holding a unit wxyz quaternion, ``slice(0, 4)``
            (x starts with it) or ``None`` (:attr:`tsmc.control.tasks.Task.quaternion`);
            the columns of x after it are positions, the last columns of v and a.
    """
    def __init__(self, time: NDArray[np.float64],
                 tasks: Sequence[tuple[NDArray, NDArray, NDArray, slice | None]]) -> None:
        self.time = np.asarray(time, dtype=np.float64)
        self.x = np.hstack([np.asarray(x, dtype=np.float64) for x, _, _, _ in tasks])
        self.v = np.hstack([np.asarray(v, dtype=np.float64) for _, v, _, _ in tasks])
        self.a = np.hstack([np.asarray(a, dtype=np.float64) for _, _, a, _ in tasks])
        self._slices, quats, px, pv = [], [], [], []
        cx = cv = 0
        for x, v, _, quat in tasks:
            nx, nv = x.shape[1], v.shape[1]
            self._slices.append((slice(cx, cx + nx), slice(cv, cv + nv)))
            if quat is not None:
                quats.append(cx)
            n_pos = nx - 4 if quat is not None else nx  # position columns end x and v
            px.extend(range(cx + nx - n_pos, cx + nx))
            pv.extend(range(cv + nv - n_pos, cv + nv))
            cx, cv = cx + nx, cv + nv
        self._quat = (np.array(quats, dtype=np.int64)[:, None] + np.arange(4)).reshape(-1)
        self._px, self._pv = np.array(px, dtype=np.int64), np.array(pv, dtype=np.int64)
        self._t: float | None = None
        self._arrays: tuple[NDArray[np.float64], ...] = ()
        self._goals: list[Goal] | None = None

    def columns(self, index: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Columns of task ``index`` in the arrays of :meth:`arrays`: ``(x, v and a)``."""
        sx, sv = self._slices[index]
        return np.arange(sx.start, sx.stop), np.arange(sv.start, sv.stop)

    def arrays(self, t: float) -> tuple[NDArray[np.float64], ...]:
        """``(x, v, a)`` of all tasks side by side at time t [s] (read-only use)."""
        if t != self._t:
            self._t, self._arrays, self._goals = t, self._evaluate(t), None
        return self._arrays

    def __call__(self, t: float) -> list[Goal]:
        """The goal of every task at time t [s]."""
        x, v, a = self.arrays(t)
        if self._goals is None:
            self._goals = [Goal(x[sx].copy(), v[sv].copy(), a[sv].copy())
                           for sx, sv in self._slices]
        return self._goals

    def _evaluate(self, t: float) -> tuple[NDArray[np.float64], ...]:
        n = self.time.size
        if n == 1:
            x, v, a = self.x[0].copy(), self.v[0].copy(), self.a[0].copy()
        else:
            k = int(np.clip(np.searchsorted(self.time, t, side="right") - 1, 0, n - 2))
            dt = self.time[k + 1] - self.time[k]
            w = (t - self.time[k]) / dt
            x0, x1 = self.x[k], self.x[k + 1].copy()
            if self._quat.size:
                q0, q1 = x0[self._quat].reshape(-1, 4), x1[self._quat].reshape(-1, 4)
                q1 *= np.where(np.sum(q0 * q1, axis=1) < 0.0, -1.0, 1.0)[:, None]
                x1[self._quat] = q1.reshape(-1)
            x = (1.0 - w) * x0 + w * x1
            v = (1.0 - w) * self.v[k] + w * self.v[k + 1]
            a = (1.0 - w) * self.a[k] + w * self.a[k + 1]
            if self._quat.size:
                q = x[self._quat].reshape(-1, 4)
                x[self._quat] = (q / np.linalg.norm(q, axis=1, keepdims=True)).reshape(-1)
            px, pv = self._px, self._pv
            if px.size and 0.0 <= w <= 1.0:
                ends = np.stack([x0[px], self.v[k, pv], self.a[k, pv], self.a[k + 1, pv],
                                 self.v[k + 1, pv], x1[px]])
                x[px], v[pv], a[pv] = hermite5_weights(w, dt) @ ends
        return x, v, a


class GridGoals:
    """Goals of several tasks sampled on a loop's step times, read at those times.

    Args:
        time: ``(S,)`` strictly increasing step times [s].
        tasks: Per task ``(x, v, a, valid)``: ``(S, n_x)``, ``(S, n_v)``, ``(S, n_v)``
            samples and ``(S,)`` whether the goal is defined at each step.
    """

    def __init__(self, time: NDArray[np.float64],
                 tasks: Sequence[tuple[NDArray, NDArray, NDArray, NDArray]]) -> None:
        self.time = np.asarray(time, dtype=np.float64)
        self.x = np.hstack([np.asarray(x, dtype=np.float64) for x, _, _, _ in tasks])
        self.v = np.hstack([np.asarray(v, dtype=np.float64) for _, v, _, _ in tasks])
        self.a = np.hstack([np.asarray(a, dtype=np.float64) for _, _, a, _ in tasks])
        self.valid = np.stack([np.asarray(ok, dtype=bool) for _, _, _, ok in tasks], axis=1)
        ends_x = np.cumsum([0, *(x.shape[1] for x, _, _, _ in tasks)])
        ends_v = np.cumsum([0, *(v.shape[1] for _, v, _, _ in tasks)])
        self._slices = [(slice(ends_x[i], ends_x[i + 1]), slice(ends_v[i], ends_v[i + 1]))
                        for i in range(len(tasks))]
        self._t: float | None = None
        self._goals: list[Goal] = []

    def step(self, t: float) -> int:
        """Index of the step time t [s] (one of :attr:`time`)."""
        return int(np.searchsorted(self.time, t))

    def columns(self, index: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Columns of task ``index`` in the arrays of :meth:`arrays`: ``(x, v and a)``."""
        sx, sv = self._slices[index]
        return np.arange(sx.start, sx.stop), np.arange(sv.start, sv.stop)

    def arrays(self, t: float) -> tuple[NDArray[np.float64], ...]:
        """``(x, v, a)`` of all tasks side by side at step time t [s] (read-only use)."""
        k = self.step(t)
        return self.x[k], self.v[k], self.a[k]

    def defined(self, t: float) -> NDArray[np.bool_]:
        """``(n_tasks,)`` whether each task's goal is defined at step time t [s]."""
        return self.valid[self.step(t)]

    def __call__(self, t: float) -> list[Goal]:
        """The goal of every task at step time t [s]."""
        if t != self._t:
            x, v, a = self.arrays(t)
            self._t = t
            self._goals = [Goal(x[sx].copy(), v[sv].copy(), a[sv].copy())
                           for sx, sv in self._slices]
        return self._goals


class SampledGoal:
    """The goal of task ``index`` of a :class:`SampledGoals` or :class:`GridGoals`."""

    def __init__(self, table: SampledGoals | GridGoals, index: int) -> None:
        self.table, self.index = table, index

    def __call__(self, t: float) -> Goal:
        return self.table(t)[self.index]


class CachedSpline:
    """A spline of all coordinates, evaluated once per time for all their goals."""

    def __init__(self, spline: PositionSpline) -> None:
        self._spline = spline
        self._time: float | None = None
        self._value: tuple[NDArray[np.float64], ...] = ()
        self._table: dict[float, tuple[NDArray[np.float64], ...]] = {}

    @property
    def spline(self) -> PositionSpline:
        """The spline of all coordinates (evaluate it at many times at once)."""
        return self._spline

    def prefetch(self, times: NDArray[np.float64]) -> None:
        """Evaluate the spline at all ``times`` [s] at once, for :meth:`arrays` at exactly
        those times (the same values as one evaluation per time: the spline is evaluated
        element by element)."""
        x, v, a = self._spline(np.asarray(times, dtype=np.float64))
        self._table = {float(t): (x[k], v[k], a[k]) for k, t in enumerate(times)}

    def arrays(self, t: float) -> tuple[NDArray[np.float64], ...]:
        """``(x, v, a)`` of all coordinates at time t [s] (read-only use)."""
        if t != self._time:
            known = self._table.get(t)
            self._time, self._value = t, known if known is not None else tuple(self._spline(t))
        return self._value


class SplineGoal:
    """Coordinate goal: one column of a spline of sampled coordinates."""

    def __init__(self, spline: CachedSpline, column: int) -> None:
        self.spline, self.column = spline, column

    def __call__(self, t: float) -> Goal:
        x, v, a = self.spline.arrays(t)
        c = self.column
        return Goal(x[c : c + 1].copy(), v[c : c + 1].copy(), a[c : c + 1].copy())


GoalFunction = Callable[[float], Goal | tuple[ArrayLike, ArrayLike | None, ArrayLike | None]]
"""t [s] -> goal of one task: a :class:`~tsmc.control.tracking.Goal` or a tuple
``(x, v, a)``."""


class FunctionGoal:
    """The goal of ``task`` given by a function of t, checked and kept for the last t.

    Args:
        function: t [s] -> a :class:`~tsmc.control.tracking.Goal` or ``(x, v, a)`` in the
            task's full coordinates (``v``, ``a`` ``None``: zero).
        task: The task (for the sizes and the messages).

    Raises:
        InputError: (on evaluation) The function returns something else, or a velocity or
            acceleration of the wrong size.
    """

    def __init__(self, function: GoalFunction, task: Task) -> None:
        self.function, self.task = function, task
        self._t: float | None = None
        self._goal: Goal | None = None

    def __call__(self, t: float) -> Goal:
        if t != self._t or self._goal is None:
            self._goal, self._t = self._checked(self.function(t), t), t
        return self._goal

    def _checked(self, goal: object, t: float) -> Goal:
        task = self.task
        if not isinstance(goal, Goal):
            if not isinstance(goal, tuple) or len(goal) != 3:
                raise InputError(
                    f"task '{task.name}': the goal function must return a Goal or a tuple "
                    f"(x, v, a), got {type(goal).__name__} at t = {t:.6g} s"
                )
            x, v, a = goal
            goal = Goal(
                np.asarray(x, dtype=np.float64),
                None if v is None else np.asarray(v, dtype=np.float64),
                None if a is None else np.asarray(a, dtype=np.float64),
            )
        for what, value in (("velocity", goal.v), ("acceleration", goal.a)):
            if value is not None and np.size(value) != task.full_dim:
                raise InputError(f"task '{task.name}': goal {what} must have {task.full_dim} "
                                 f"values, got {np.size(value)}")
        return goal


def goal_columns(goal: Callable[[float], Goal]
                 ) -> tuple[SampledGoals | GridGoals | CachedSpline, NDArray, NDArray] | None:
    """``(source, x columns, v and a columns)`` of a goal read from the arrays of a
    :class:`SampledGoals`, :class:`GridGoals` or :class:`CachedSpline`, else ``None``."""
    if isinstance(goal, SplineGoal):
        column = np.array([goal.column])
        return goal.spline, column, column
    if isinstance(goal, SampledGoal):
        return (goal.table, *goal.table.columns(goal.index))
    return None
