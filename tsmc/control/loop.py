"""The step loop every task-space pipeline shares: control, then hard-constrained steps.

At every control time t_k of a grid the plant is at (q_k, q̇_k), and the loop's body

1. evaluates the priority levels, the tracking law of Eq. (35) (:func:`control_step`:
   :class:`~tsmc.control.levels.LevelRows`, the constraint projection of Eqs. 15–20 and
   Algorithm 1, :func:`~tsmc.control.priority.solve_priority`), and
2. says which generalized forces drive the plant to t_{k+1} (:meth:`LoopStep.drive`);

the loop then takes ``substeps`` equal RK4 steps of the hard-constrained dynamics
(:func:`~tsmc.plant.stepping.rk4_step`), each followed by the projection onto φ(q) = 0 and
J_c q̇ = 0 (:func:`~tsmc.plant.stepping.project_state`), and hands the body the next
state. :func:`~tsmc.pipelines.simulate.simulate`, TSDIK and TSCMC are this loop with
their own goals, forces and records.
"""

from __future__ import annotations

import time as _time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tsmc.control.divergence import check_state, dof_name
from tsmc.control.levels import LevelRows
from tsmc.control.priority import ControllerResult, TaskTerm, solve_priority
from tsmc.errors import DivergenceError
from tsmc.plant import PINV_RTOL, ConstraintModel, ConstraintProjection, Plant, project
from tsmc.plant.stepping import project_state, rk4_step

__all__ = ["ControlStep", "LoopStep", "StagedForces", "StepLoop", "control_step"]


@dataclass(frozen=True)
class ControlStep:
    """The controller at one state.

    Attributes:
        projection: The constraint projection used (Eqs. 15–20).
        terms: The defined task levels, highest priority first.
        errors: Per level, its error vector (goal ⊖ actual, zeros where a task is undefined).
        result: Algorithm 1's generalized forces and accelerations.
        feedback: Per level, the feedback rows of Eq. (35) at this state
            (:meth:`~tsmc.control.levels.LevelRows.feedback`), to plan at another state with
            this one's errors.
    """

    projection: ConstraintProjection
    terms: tuple[TaskTerm, ...]
    errors: tuple[NDArray[np.float64], ...]
    result: ControllerResult
    feedback: tuple[NDArray[np.float64], ...] = ()


def control_step(
    plant: Plant,
    levels: Sequence[LevelRows],
    constraint_model: ConstraintModel,
    t: float,
    *,
    selection: ArrayLike | None = None,
    tau0: Literal["zero", "compensate"] | ArrayLike = "zero",
    rtol: float = PINV_RTOL,
    feedback: Sequence[NDArray[np.float64]] | None = None,
) -> ControlStep:
    """Evaluate every level at the plant's state and time t and solve Algorithm 1.

    Args:
        plant: The plant at the state of t.
        levels: The priority levels, highest first; a level with no task defined at t is
            left out of the controller.
        constraint_model: The controller's constraint model (Model-A, Model-B or none).
        t: Time [s] of the goals.
        selection: Optional ``(nv,)`` actuated DoFs (Eq. S-50).
        tau0: The controller's null-space force (:func:`~tsmc.control.priority.solve_priority`).
        rtol: Relative cut-off of the pseudo-inverses.
        feedback: Per level, the feedback rows of Eq. (35) to use in place of those at the
            plant's state (:meth:`~tsmc.control.levels.LevelRows.term`).
    """
    projection = project(plant, constraint_model, rtol=rtol)
    terms, errors, feedbacks = [], [], []
    for index, rows in enumerate(levels):
        term, error, own = rows.evaluate(
            plant, t, feedback=None if feedback is None else feedback[index])
        if term is not None:
            terms.append(term)
        errors.append(error)
        feedbacks.append(own)
    result = solve_priority(projection, terms, selection=selection, tau0=tau0, rtol=rtol)
    return ControlStep(projection, tuple(terms), tuple(errors), result, tuple(feedbacks))


class StagedForces(Protocol):
    """Forces re-evaluated at every RK4 stage, with a state of their own per step (e.g.
    muscle activations and fibre lengths): :meth:`begin` before each step with the plant
    at its start, ``forces(plant)`` at each stage, :meth:`end` after each step with the
    plant at its (projected) end, where each must leave the plant (the next step starts
    from that state without setting it again)."""

    def begin(self, plant: Plant) -> None: ...

    def __call__(self, plant: Plant) -> NDArray[np.float64]: ...

    def end(self, plant: Plant, h: float) -> None: ...


@dataclass
class LoopStep:
    """One control time of a :class:`StepLoop`.

    Attributes:
        k: Index of the control time.
        t: The control time [s].
        q: ``(nq,)`` positions at t (the plant is at (q, v)).
        v: ``(nv,)`` velocities at t.
        last: True at the last control time, where nothing is integrated.
    """

    k: int
    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    last: bool
    _forces: NDArray[np.float64] | StagedForces | None = field(default=None, repr=False)
    _a0: NDArray[np.float64] | None = field(default=None, repr=False)
    _substeps: int = field(default=1, repr=False)
    _placed: bool = field(default=False, repr=False)

    def drive(
        self,
        forces: NDArray[np.float64] | StagedForces,
        *,
        a0: NDArray[np.float64] | None = None,
        substeps: int = 1,
        placed: bool = False,
    ) -> None:
        """Drive the plant to the next control time.

        Args:
            forces: ``(nv,)`` generalized forces held over the interval, or
                :class:`StagedForces`.
            a0: q̈ at (q, v) under ``forces`` when already known (one step only).
            substeps: Equal RK4 steps to the next control time.
            placed: The plant is at this step's (q, v) with no external load in f, as
                :meth:`~tsmc.plant.Plant.set_state` ``(q, v)`` leaves it: the first RK4
                stage does not set it again.
        """
        self._forces, self._a0, self._substeps = forces, a0, substeps
        self._placed = placed


class StepLoop:
    """The control times of ``times`` from (q, v), stepping the plant between them.

    Iterating yields a :class:`LoopStep` per control time; the body calls
    :meth:`LoopStep.drive` (except at the last), and the loop integrates before yielding the
    next. The state of every control time passes :func:`~tsmc.control.divergence.check_state`
    first, and a non-finite stage inside an interval raises
    :class:`~tsmc.errors.DivergenceError` with the interval's start time. After each
    interval k → k + 1, ``drift[k + 1]`` and ``violation[k + 1]`` hold the
    largest max |φ| before and after the projections of its steps; ``timings`` the seconds
    spent in ``integration`` (RK4 and staged forces) and ``projection``.

    Args:
        plant: The plant.
        times: ``(K + 1,)`` increasing control times [s].
        q: ``(nq,)`` positions at ``times[0]``, on the constraints.
        v: ``(nv,)`` velocities at ``times[0]``.
        durations: ``(K,)`` interval lengths [s] when the grid's differences are only
            rounded versions of them (a uniform grid t0 + k Δ has the duration Δ);
            ``np.diff(times)`` by default.
        tolerance: Projection tolerance on |φ| [m, rad]; |J_c q̇| is held to
            ``tolerance / h`` for a step h.
        max_iterations: Gauss–Newton corrections allowed per projection.
    """

    def __init__(self, plant: Plant, times: NDArray[np.float64], q: NDArray[np.float64],
                 v: NDArray[np.float64], *, durations: NDArray[np.float64] | None = None,
                 tolerance: float, max_iterations: int = 10) -> None:
        self.plant = plant
        self.times = times
        self.durations = np.diff(times) if durations is None else durations
        self._q, self._v = q, v
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.drift = np.zeros(times.size)
        self.violation = np.zeros(times.size)
        self.timings = {"integration": 0.0, "projection": 0.0}

    def __iter__(self) -> Iterator[LoopStep]:
        plant, times = self.plant, self.times
        q, v = self._q, self._v
        last = times.size - 1
        for k in range(times.size):
            check_state(plant.model, float(times[k]), q, v)
            if not (np.array_equal(plant.data.qpos, q) and np.array_equal(plant.data.qvel, v)):
                plant.set_state(q, v)  # else the projection left the plant at this state
            step = LoopStep(k, float(times[k]), q, v, k == last)
            yield step
            if step.last:
                return
            if step._forces is None:
                raise RuntimeError(f"step {k}: the loop body did not drive the plant")
            try:
                q, v = self._interval(step)
            except DivergenceError as exc:
                if exc.t is not None:
                    raise
                fastest = int(np.argmax(np.abs(step.v))) if step.v.size else None
                where = "" if fastest is None else (
                    f" (fastest coordinate at t: '{dof_name(plant.model, fastest)}' at "
                    f"{step.v[fastest]:.3g} rad/s or m/s)")
                raise DivergenceError(exc.reason + where, t=step.t) from None

    def _interval(self, step: LoopStep) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        plant, k, n = self.plant, step.k, step._substeps
        forces = step._forces
        staged: StagedForces | None = None if isinstance(forces, np.ndarray) else forces
        h = float(self.durations[k]) / n
        q, v, a0 = step.q, step.v, step._a0
        for i in range(n):
            tick = _time.perf_counter()
            if staged is not None:
                staged.begin(plant)
            # after the first step, the projection has left the plant at (q, v)
            q, v = rk4_step(plant, q, v, forces, h, a0=a0 if i == 0 else None,
                            at_start=i > 0 or step._placed)
            tock = _time.perf_counter()
            end = float(self.times[k + 1]) if n == 1 else step.t + (i + 1) * h
            q, v, before, after = project_state(
                plant, q, v, tolerance=self.tolerance, velocity_tolerance=self.tolerance / h,
                max_iterations=self.max_iterations, t=end)
            tack = _time.perf_counter()
            if staged is not None:
                staged.end(plant, h)
            self.drift[k + 1] = max(self.drift[k + 1], before)
            self.violation[k + 1] = max(self.violation[k + 1], after)
            self.timings["integration"] += (tock - tick) + (_time.perf_counter() - tack)
            self.timings["projection"] += tack - tock
        return q, v

