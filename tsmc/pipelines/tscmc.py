"""Task Space Computed Muscle Control (TSCMC) and joint-space CMC on the same plant.

Goals are either a task goals file (:mod:`tsmc.io.goals`: position, orientation, spatial
and coordinate tasks with priorities; *task* mode, the paper's TSCMC, Fig. 3) or a
coordinates file (``.mot``/``.sto``, e.g. OpenSim's RRA kinematics; *joint* mode: one
coordinate task per coordinate, i.e. CMC's joint-space tracking on this plant). Every
control interval Δ (default 10 ms) starting at t_k:

1. the plant is set to (q_k, q̇_k) with the external loads of the interval in f (Eq. 8,
   see Why the loads are held), and the
   tracking law, Eq. (35), gives every task its desired acceleration;
2. the prioritized constrained controller (Algorithm 1, Eqs. 31–33; tasks of equal
   priority stacked into one level) gives the required generalized forces τ on every DoF,
   the root (pelvis) included;
3. *muscles*: the redundancy problem, Eq. (43), splits τ into muscle activations a* and
   reserve/residual forces β (:mod:`tsmc.solvers.redundancy`, built once, warm-started),
   with each activation bounded by the range the activation dynamics can reach from
   its current value by t_k + Δ (with [0, 1] instead, about 30 of gait2354's 54 targets
   are out of reach at every interval and the model drifts by 10–15° from its goals),
   and the muscles' gains, biases and moment arms taken at the state predicted for the
   interval's midpoint (see Reserve feedback);
   *torque*: τ is applied as ideal generalized forces;
4. the excitations that take the activations to a* by t_k + Δ are found by inverting
   MuJoCo's activation dynamics (:mod:`tsmc.plant.activation`);
5. the plant is stepped ``steps_per_interval`` times with the hard-constrained RK4 stepper
   (:mod:`tsmc.plant.stepping`): muscle forces R_m(q) (gain(L, V) ∘ a + bias(L)) are
   re-evaluated at every stage with the step's activation (MuJoCo's convention); the
   reserves add, at every stage, what the muscles fall short of their plan (Reserve
   feedback; ``reserve_feedback=False`` holds β* instead); τ (torque actuation) and the
   generalized force of the external loads at t_k are held over the interval; the
   activation advances by MuJoCo's Euler step after each step.

Reserve feedback. Over an interval the muscles do not deliver the generalized force Eq.
(43) planned at t_k: their activations move from a(t_k) towards a* with the activation
dynamics (deactivation takes tens of ms), and with MuJoCo's rigid tendons the whole path
velocity reaches the fibres, so the force–velocity curve changes the force as soon as the
joints accelerate. Measured on gait2354 (0.83–1.19 s, OpenSim's RRA kinematics, tasks and
actuators, 10 ms intervals): holding β* gives tracking errors up to 13–17° RMS
(mtp_angle_r; hips 4–5°) although every solve meets Zᵀ τ exactly, whereas the same loop
with the planned muscle force held constant over each interval tracks within 0.83° (with
the feedback: 0.81°). Per stage the shortfall Zᵀ (R_m f_planned − R_m f(a(t), x(t))) on
each reserve DoF is therefore added to β* (clipped to βᵐᵃˣ, or to the widened bound):
muscles stay the prime movers and the reserves take only the within-interval shortfall,
which the report gives (``reserve_feedback_max_Nm``: largest interval mean of applied −
planned; 2.5–2.8 N m on that trial, at the left hip; OpenSim's CMC reserves there stay
below 0.1 N m, its compliant-tendon muscles follow their plan more closely). The recorded
reserves are the interval means of those applied. Evaluating the muscles at the midpoint
state (q + q̇ Δ/2 + q̈ Δ²/8, q̇ + q̈ Δ/2, q̈ the controller's) instead of at t_k lowers
that shortfall (hip_flexion_l 6.4 → 4.4 N m at its largest step). Aiming the excitations
at the interval's mean activation instead of its end removes the activation lag but rings
from interval to interval (each end overshoots; the right ankle then diverged by 8°), so
it is not used.

Why the loads are held. Measured loads are data, sampled once per interval like the goals.
Re-evaluating them at every stage (data interpolated in time, Jᵀ(q) [M; F] at the stage's
state) makes a ground reaction whose point stays fixed in the ground act as a spring on
the light foot segments; with held actuation the stance foot then diverges (gait2354 in
torque mode, 0.83–1.19 s, 10 ms intervals: mtp_angle_r error 96° RMS) while holding them
tracks every coordinate within 0.52° RMS and 0.5 mm RMS. The data of an interval are
taken at its midpoint t_k + Δ/2 (the midpoint rule of the time-varying load; the point
and Jacobian at the state of t_k): on that trial, muscles, the vertical residual falls from
14.2 to 13.6 N and the largest tracking RMS from 0.83 to 0.81° against the data at t_k.

Constrained DoFs. With hard constraints only the components of τ in the constraint null
space move the model. Eq. (43)'s equilibrium is therefore written in independent
coordinates: with c *dependent* DoFs d (for a joint equality its first joint, else chosen
by pivoted QR of J_c) and Z = [I; −J_c,d⁻¹ J_c,i] (nv × (nv − c)), J_c Z = 0, the rows are
Zᵀ (R_m f + S β) = Zᵀ τ. Reserves act on the independent DoFs only (e.g. not on the knee
translations that the knee angle drives).

Residual and reserve actuators. Residuals are the DoFs of a 6-DoF root joint (three
translations: forces [N]; three rotations: moments [N m]); reserves are the other
independent DoFs. Defaults: βᵐᵃˣ = 100 (N or N m) for both, γ = 1e4
(:data:`tsmc.solvers.redundancy.DEFAULT_GAMMA`). An OpenSim CMC actuator set replaces them:
``CoordinateActuator`` on a coordinate → its DoF; ``PointActuator`` on the root body →
the root translation whose axis (at the reference pose) is parallel to the direction;
``TorqueActuator`` on the root body (against the ground) → the root rotation with parallel
axis. In the loop a residual is a generalized force on its root DoF (a force through the
root joint's origin, a moment about the joint's own Euler axis); the outputs, summary and
report give instead the values of the set's own actuators that apply the same root
generalized forces (forces at their points, e.g. 7 cm behind gait2354's pelvis origin,
along their directions; torques about their ground axes: a 6 × 6 solve per recorded pose,
:meth:`Actuators.residual_wrench_basis`), so they compare one to one with OpenSim's
``_Actuation_force.sto``. βᵐᵃˣ comes from the optimal force by
:func:`~tsmc.solvers.redundancy.beta_max_for_optimal_force` (OpenSim's cost
Σ a² + Σ (β/F_opt)²). Controls of reserves are β / F_opt (F_opt = βᵐᵃˣ by default). Under
``torque`` actuation τ acts on every DoF; the actuators only label its components.

A CMC task set (joint mode) chooses the tracked coordinates (``on`` and ``active``), their
gains (``kp``, ``kv``) and weights. Tasks of one priority level are stacked with their rows
scaled by √weight (a weighted least-squares term; a level the DoFs can meet exactly is
met whatever the weights).

Coordinate goals are splined after a low-pass filter (:data:`DEFAULT_KINEMATICS_LOWPASS_HZ`)
and task goals are interpolated linearly (quaternions renormalised). The initial state
matches the goals at t0: coordinates directly (dependent DoFs assembled), tasks by a damped
Gauss–Newton from the model's default pose.

Failures: when Eq. (43) fails even after widening the reserve bounds, the interval is
counted in ``so_failures`` with its time, the activations are kept and the reserves take
Zᵀ τ − R f (projected onto the reserve DoFs): never silently.
"""

from __future__ import annotations

import json
import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
import pandas as pd
import scipy.linalg
from numpy.typing import NDArray

from tsmc.control import (
    CoordinateTask,
    Goal,
    OrientationTask,
    PositionTask,
    SpatialTask,
    Task,
    TaskTerm,
    solve_priority,
)
from tsmc.errors import InputError, UnknownNameError
from tsmc.geometry.splines import PositionSpline
from tsmc.io._atomic import atomic_text
from tsmc.io.goals import GoalSet, is_goals_file, read_goals
from tsmc.io.loads import read_external_loads
from tsmc.io.setups import ActuatorSpec, CmcJointTask, read_actuator_set, read_cmc_tasks
from tsmc.io.storage import (
    read_storage,
    storage_column_kind,
    storage_column_name,
    write_storage,
)
from tsmc.model.coupling import default_qpos
from tsmc.plant import ConstraintModel, Plant, project
from tsmc.plant._mujoco import object_names
from tsmc.plant.activation import ActivationDynamics
from tsmc.plant.loads import AppliedLoads, apply_external_loads
from tsmc.plant.muscles import (
    moment_arm_support,
    muscle_generalized_force,
    muscle_ids,
    muscle_state,
)
from tsmc.plant.stepping import hard_accelerations, project_state, rk4_step
from tsmc.solvers.redundancy import (
    DEFAULT_BETA_MAX,
    DEFAULT_GAMMA,
    RedundancyError,
    RedundancySettings,
    beta_max_for_optimal_force,
    build_redundancy_problem,
    solve,
)

__all__ = [
    "ACTUATIONS",
    "DEFAULT_JOINT_GAINS",
    "DEFAULT_KINEMATICS_LOWPASS_HZ",
    "Actuators",
    "CmcConfig",
    "CmcProblem",
    "CmcResult",
    "CmcRun",
    "prepare_cmc",
    "run_cmc",
    "simulate_cmc",
    "trial_name",
    "write_outputs",
]

ACTUATIONS = ("muscles", "torque")
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_BALL = int(mujoco.mjtJoint.mjJNT_BALL)
_AXIS_PARALLEL = 0.99  # |cos| above which an actuator direction is a DoF's axis
_PROJECTION_TOLERANCE = 1e-10  # [m, rad] accepted |φ| after each step
DEFAULT_JOINT_GAINS = (100.0, 20.0)
"""(kp [1/s²], kd [1/s]) of coordinate goals without a CMC task set (CMC's usual gains)."""
DEFAULT_KINEMATICS_LOWPASS_HZ = 15.0
"""Low-pass cutoff [Hz] of coordinate goals, whose accelerations come from a cubic spline:
measurement noise would dominate them. On gait2354's RRA kinematics (already smooth; torque
mode, 0.83–1.19 s) the largest vertical pelvis residual is 16.1 N unfiltered, 16.1 N at
30 Hz, 12.8 N at 15 Hz and 59.6 N at 6 Hz, where the filter starts to cut the motion
itself. OpenSim's CMC interpolates its goals with quintic splines (GCVSpline with error
variance 0, which fits the samples exactly) and filters them only when asked."""


@dataclass(frozen=True)
class CmcConfig:
    """Settings of a CMC run (shared by the library and ``tsmc cmc``).

    Attributes:
        actuation: ``'muscles'`` (Eq. 43) or ``'torque'`` (ideal generalized forces).
        constraint_model: Controller's constraint model ``'A'``, ``'B'`` or ``'none'``
            (the simulated motion always honours the constraints).
        t0: Start [s] (default: first goal time).
        t1: End [s] (default: last goal time); rounded down to whole intervals.
        control_interval: Δ [s] (> 0).
        steps_per_interval: Integration steps per interval (≥ 1); h = Δ / steps. ``None``
            (default): the fewest steps with h ≤ 5 ms and, with muscles, h no longer than
            the shortest activation time constant (t_act / 2 at zero activation), so that
            MuJoCo's Euler step of the activation never overshoots its excitation. On
            gait2354 (0.83–1.19 s, muscles, Δ = 10 ms) 2, 5 and 10 steps give the same
            tracking (largest RMS 0.829, 0.831, 0.831°) for 1, 2.5 and 5 times the
            integration cost.
        gamma: Reserve penalty γ of Eq. (43).
        reserve_max: Default βᵐᵃˣ of the reserves [N m or N].
        residual_max: Default βᵐᵃˣ of the residuals [N or N m].
        kp: Position gain of Eq. (35) [1/s²] for every goal when given, replacing the gains
            of a goals file or a CMC task set; ``None``: those gains, and
            :data:`DEFAULT_JOINT_GAINS` for coordinates without a task set.
        kd: Velocity gain [1/s], likewise.
        kinematics_lowpass_hz: Low-pass cutoff of coordinate goals [Hz] (joint mode);
            ``None`` or ≤ 0: not filtered.
        loads_lowpass_hz: Low-pass cutoff of the external loads [Hz].
        tau0: Null-space forces of Eq. (31): ``'zero'`` or ``'compensate'``.
        reserve_feedback: *muscles*: the reserves also supply, at every integration
            stage, what the muscles fall short of their planned generalized force
            (module docstring, Reserve feedback); ``False``: β held over the interval.
    """

    actuation: str = "muscles"
    constraint_model: str = "A"
    t0: float | None = None
    t1: float | None = None
    control_interval: float = 0.01
    steps_per_interval: int | None = None
    gamma: float = DEFAULT_GAMMA
    reserve_max: float = DEFAULT_BETA_MAX
    residual_max: float = DEFAULT_BETA_MAX
    kp: float | None = None
    kd: float | None = None
    kinematics_lowpass_hz: float | None = DEFAULT_KINEMATICS_LOWPASS_HZ
    loads_lowpass_hz: float | None = None
    tau0: Literal["zero", "compensate"] = "zero"
    reserve_feedback: bool = True

    def __post_init__(self) -> None:
        if self.actuation not in ACTUATIONS:
            raise UnknownNameError("actuation", self.actuation, ACTUATIONS)
        ConstraintModel.parse(self.constraint_model, where="--constraint-model")
        for name in ("control_interval", "reserve_max", "residual_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} must be a positive number, got {value}")
        for name in ("gamma", "kp", "kd"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be a number >= 0, got {value}")
        if self.steps_per_interval is not None and self.steps_per_interval < 1:
            raise InputError(f"steps_per_interval must be >= 1, got {self.steps_per_interval}")
        for name in ("t0", "t1"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise InputError(f"{name} must be finite, got {value}")
        if self.tau0 not in ("zero", "compensate"):
            raise UnknownNameError("tau0", self.tau0, ("zero", "compensate"))


# ------------------------------------------------------------------------------ tasks


@dataclass(frozen=True, eq=False)
class _Tracked:
    """A task with its goal function and gains."""

    task: Task
    kind: str  # position | orientation | spatial | coordinate
    goal: Callable[[float], Goal]
    kp: float
    kd: float
    translational: bool = False  # a coordinate task on a slide joint (error in m)
    weight: float = 1.0  # rows scaled by √weight inside the priority level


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
    (Linear interpolation of 60 Hz marker goals is off the path by up to Δ² |ẍ| / 8, 0.7 mm
    for a foot at 20 m/s², and its acceleration does not belong to its position.) Outside
    the samples the goals are extrapolated linearly.

    Args:
        time: ``(T,)`` strictly increasing sample times [s].
        tasks: Per task ``(x, v, a, quaternion)``: ``(T, n_x)``, ``(T, n_v)``, ``(T, n_v)``
            samples and whether x starts with a unit quaternion (orientation, spatial).
    """

    def __init__(self, time: NDArray[np.float64],
                 tasks: Sequence[tuple[NDArray, NDArray, NDArray, bool]]) -> None:
        self.time = np.asarray(time, dtype=np.float64)
        self.x = np.hstack([np.asarray(x, dtype=np.float64) for x, _, _, _ in tasks])
        self.v = np.hstack([np.asarray(v, dtype=np.float64) for _, v, _, _ in tasks])
        self.a = np.hstack([np.asarray(a, dtype=np.float64) for _, _, a, _ in tasks])
        self._slices, quats, px, pv = [], [], [], []
        cx = cv = 0
        for x, v, _, quat in tasks:
            nx, nv = x.shape[1], v.shape[1]
            self._slices.append((slice(cx, cx + nx), slice(cv, cv + nv)))
            if quat:
                quats.append(cx)
            n_pos = nx - 4 if quat else nx  # position columns end x and v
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


class _SampledGoal:
    """The goal of task ``index`` of a :class:`SampledGoals`."""

    def __init__(self, table: SampledGoals, index: int) -> None:
        self.table, self.index = table, index

    def __call__(self, t: float) -> Goal:
        return self.table(t)[self.index]


class _LastSample:
    """A spline of all coordinates, evaluated once per time for all their goals."""

    def __init__(self, spline: PositionSpline) -> None:
        self._spline = spline
        self._time: float | None = None
        self._value: tuple[NDArray[np.float64], ...] = ()

    def arrays(self, t: float) -> tuple[NDArray[np.float64], ...]:
        """``(x, v, a)`` of all coordinates at time t [s] (read-only use)."""
        if t != self._time:
            self._time, self._value = t, tuple(self._spline(t))
        return self._value


class _SplineGoal:
    """Coordinate goal: one column of a spline of sampled coordinates."""

    def __init__(self, spline: _LastSample, column: int) -> None:
        self.spline, self.column = spline, column

    def __call__(self, t: float) -> Goal:
        x, v, a = self.spline.arrays(t)
        c = self.column
        return Goal(x[c : c + 1].copy(), v[c : c + 1].copy(), a[c : c + 1].copy())


def _goal_columns(goal) -> tuple[SampledGoals | _LastSample, NDArray, NDArray] | None:
    """``(source, x columns, v and a columns)`` of a goal read from the arrays of a
    :class:`SampledGoals` or :class:`_LastSample`, else ``None``."""
    if isinstance(goal, _SplineGoal):
        column = np.array([goal.column])
        return goal.spline, column, column
    if isinstance(goal, _SampledGoal):
        return (goal.table, *goal.table.columns(goal.index))
    return None


def _task_from_spec(plant: Plant, spec, where: str) -> Task:
    kind, target = spec.type, spec.target
    try:
        if kind == "coordinate":
            return CoordinateTask(plant, joint=target, name=spec.name)
        frame = {"body": target} if spec.frame == "body" else {"site": target}
        if kind == "orientation":
            return OrientationTask(plant, axes=spec.axes, name=spec.name, **frame)
        point = spec.point if spec.frame == "body" else None
        cls = PositionTask if kind == "position" else SpatialTask
        return cls(plant, point=point, axes=spec.axes, name=spec.name, **frame)
    except UnknownNameError as exc:
        raise UnknownNameError(exc.kind, exc.name, exc.valid, where=where) from None


def _task_goals(plant: Plant, goals: GoalSet, where: str,
                gains: tuple[float | None, float | None]) -> tuple[tuple[_Tracked, ...], ...]:
    table = SampledGoals(goals.time, [(tg.x, tg.v, tg.a, tg.spec.type in ("orientation",
                                                                       "spatial"))
                                      for tg in goals.tasks])
    index = {id(tg): i for i, tg in enumerate(goals.tasks)}
    levels = []
    for level in goals.levels():
        tracked = []
        for tg in level:
            spec = tg.spec
            task = _task_from_spec(plant, spec, f"{where}, task '{spec.name}'")
            slide = isinstance(task, CoordinateTask) and int(
                plant.model.jnt_type[plant.joint_id(task.joint)]) == _SLIDE
            tracked.append(_Tracked(
                task=task, kind=spec.type,
                goal=_SampledGoal(table, index[id(tg)]),
                kp=spec.kp if gains[0] is None else gains[0],
                kd=spec.kd if gains[1] is None else gains[1], translational=slide,
                weight=spec.weight,
            ))
        levels.append(tuple(tracked))
    return tuple(levels)


def _coordinate_goals(
    plant: Plant,
    path: Path,
    tasks: Sequence[CmcJointTask] | None,
    config: CmcConfig,
) -> tuple[tuple[tuple[_Tracked, ...], ...], NDArray[np.float64]]:
    """One coordinate task per coordinate column (or per task of a CMC task set)."""
    model = plant.model
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    scalar = [n for j, n in enumerate(joints) if int(model.jnt_type[j]) in (_HINGE, _SLIDE)]
    hinges = {n for j, n in enumerate(joints) if int(model.jnt_type[j]) == _HINGE}
    data, _ = read_storage(path, rotational=lambda c: storage_column_name(c) in hinges)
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
        chosen = [(name, kp if config.kp is None else config.kp,
                   kd if config.kd is None else config.kd, 1.0) for name in columns]
    else:
        chosen = []
        for task in tasks:
            if not (task.on and task.active):
                continue
            if task.coordinate not in scalar:
                raise UnknownNameError("coordinate", task.coordinate, scalar,
                                       where=f"CMC task '{task.name}'")
            if task.coordinate not in columns:
                raise UnknownNameError("goal column", task.coordinate, list(columns),
                                       where=f"{path} (CMC task '{task.name}')")
            if not task.weight > 0.0:
                raise InputError(f"CMC task '{task.name}': weight must be > 0, got "
                                 f"{task.weight}")
            chosen.append((task.coordinate, task.kp if config.kp is None else config.kp,
                           task.kv if config.kd is None else config.kd, task.weight))
        if not chosen:
            raise InputError("the CMC task set has no task that is on and active")
    names = [name for name, _, _, _ in chosen]
    values = data.iloc[:, [columns[n] for n in names]].to_numpy(dtype=np.float64)
    cutoff = config.kinematics_lowpass_hz
    spline = _LastSample(PositionSpline(
        times, values, cutoff_hz=cutoff if cutoff is not None and cutoff > 0 else None))
    level = tuple(
        _Tracked(CoordinateTask(plant, joint=name, name=name), "coordinate",
                 _SplineGoal(spline, i), kp, kd,
                 int(model.jnt_type[joints.index(name)]) == _SLIDE, weight)
        for i, (name, kp, kd, weight) in enumerate(chosen)
    )
    return (level,), times


# ------------------------------------------------------------------------------ actuators


@dataclass(frozen=True)
class Actuators:
    """Reserve and residual actuators: one generalized force on one DoF each.

    Attributes:
        names: ``(k,)`` labels (OpenSim names from an actuator set, else
            ``<dof>_residual`` / ``<dof>_reserve``).
        dofs: ``(k,)`` DoF index of each.
        residual: ``(k,)`` True for root DoFs (residuals), False for reserves.
        translational: ``(k,)`` True where the DoF is a translation (force [N]).
        optimal_force: ``(k,)`` F_opt: control = β / F_opt [N or N m].
        beta_max: ``(k,)`` βᵐᵃˣ of Eq. (43) [N or N m].
        specs: ``(k,)`` the actuator set's entries (``None`` for default actuators).
    """

    names: tuple[str, ...]
    dofs: NDArray[np.int64]
    residual: NDArray[np.bool_]
    translational: NDArray[np.bool_]
    optimal_force: NDArray[np.float64]
    beta_max: NDArray[np.float64]
    specs: tuple[ActuatorSpec | None, ...] = ()

    def residual_wrench_basis(self, model: mujoco.MjModel,
                              data: mujoco.MjData) -> NDArray[np.float64] | None:
        """``(r, r)`` G: column j the root generalized force of residual j at unit value,
        as its OpenSim actuator applies it (a point force along its direction at its
        point, or a torque about its axis against the ground), at ``data``'s pose
        (``mj_kinematics`` and ``mj_comPos`` done). ``None`` unless every residual comes
        from a point or torque actuator of the set.
        """
        rows = np.flatnonzero(self.residual)
        specs = [self.specs[j] if self.specs else None for j in rows]
        if not rows.size or any(sp is None or sp.kind == "coordinate" for sp in specs):
            return None
        basis = np.zeros((rows.size, rows.size))
        jac_p, jac_r = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        for col, spec in enumerate(specs):
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.target)
            frame = data.xmat[body].reshape(3, 3)
            if spec.kind == "point":
                point = np.asarray(spec.point, dtype=np.float64)
                world = point if spec.point_is_global else data.xpos[body] + frame @ point
                direction = np.asarray(spec.direction, dtype=np.float64)
                if not spec.force_is_global:
                    direction = frame @ direction
                mujoco.mj_jac(model, data, jac_p, None, world, body)
                force = jac_p.T @ (direction / np.linalg.norm(direction))
            else:
                axis = np.asarray(spec.axis, dtype=np.float64)
                if not spec.torque_is_global:
                    axis = frame @ axis
                mujoco.mj_jac(model, data, None, jac_r, data.xpos[body], body)
                force = jac_r.T @ (axis / np.linalg.norm(axis))
            basis[:, col] = force[self.dofs[rows]]
        return basis


def _dof_layout(model: mujoco.MjModel) -> tuple[list[str], NDArray[np.bool_], NDArray[np.bool_]]:
    """DoF labels, translational flags and root flags."""
    labels: list[str] = []
    trans: list[bool] = []
    for j, name in enumerate(object_names(model, mujoco.mjtObj.mjOBJ_JOINT)):
        kind = int(model.jnt_type[j])
        name = name or f"joint{j}"
        if kind == _FREE:
            labels += [f"{name}_{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
            trans += [True] * 3 + [False] * 3
        elif kind == _BALL:
            labels += [f"{name}_{c}" for c in ("wx", "wy", "wz")]
            trans += [False] * 3
        else:
            labels.append(name)
            trans.append(kind == _SLIDE)
    root = np.zeros(model.nv, dtype=bool)
    for b in range(1, model.nbody):
        if int(model.body_parentid[b]) != 0 or int(model.body_dofnum[b]) != 6:
            continue
        start = int(model.body_dofadr[b])
        root[start : start + 6] = True
    return labels, np.array(trans, dtype=bool), root


def _dof_axes(plant: Plant) -> NDArray[np.float64]:
    """``(nv, 3)`` ground-frame axis of every hinge/slide DoF at the reference pose."""
    model = plant.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    axes = np.zeros((model.nv, 3))
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        adr = int(model.jnt_dofadr[j])
        if kind in (_HINGE, _SLIDE):
            axes[adr] = data.xaxis[j]
        elif kind == _FREE:
            axes[adr : adr + 3] = np.eye(3)
            axes[adr + 3 : adr + 6] = data.xmat[model.jnt_bodyid[j]].reshape(3, 3).T
    return axes


def _default_actuators(model, independent, labels, trans, root, config) -> Actuators:
    dofs = np.flatnonzero(independent)
    names = tuple(f"{labels[d]}_{'residual' if root[d] else 'reserve'}" for d in dofs)
    beta = np.where(root[dofs], config.residual_max, config.reserve_max)
    return Actuators(names, dofs.astype(np.int64), root[dofs], trans[dofs], beta.copy(), beta)


def _set_actuators(plant: Plant, specs: Sequence[ActuatorSpec], path: Path, independent,
                   labels, trans, root, n_muscles: int, config: CmcConfig) -> Actuators:
    model = plant.model
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    bodies = object_names(model, mujoco.mjtObj.mjOBJ_BODY)
    axes = _dof_axes(plant)
    root_body = {int(model.dof_bodyid[d]) for d in np.flatnonzero(root)}
    names, dofs, forces, kept = [], [], [], []
    for spec in specs:
        if not spec.enabled:
            continue
        where = f"{path}, actuator '{spec.name}'"
        if spec.kind == "coordinate":
            if spec.target not in joints:
                valid = [n for j, n in enumerate(joints) if int(model.jnt_type[j]) in
                         (_HINGE, _SLIDE)]
                raise UnknownNameError("coordinate", spec.target, valid, where=where)
            dof = int(model.jnt_dofadr[joints.index(spec.target)])
        else:
            if spec.target not in bodies:
                raise UnknownNameError("body", spec.target, bodies[1:], where=where)
            against_ground = spec.body_b is None or spec.body_b.lower() in ("ground", "world")
            if bodies.index(spec.target) not in root_body or not against_ground:
                raise InputError(f"{where}: point and torque actuators are supported on the "
                                 "root body only (as residuals), acting against the ground")
            direction = np.asarray(spec.direction if spec.kind == "point" else spec.axis)
            is_global = spec.force_is_global if spec.kind == "point" else spec.torque_is_global
            if not is_global:
                body = bodies.index(spec.target)
                data = mujoco.MjData(model)
                mujoco.mj_kinematics(model, data)
                direction = data.xmat[body].reshape(3, 3) @ direction
            direction = direction / np.linalg.norm(direction)
            wanted = root & (trans if spec.kind == "point" else ~trans)
            cosines = np.where(wanted, np.abs(axes @ direction), 0.0)
            dof = int(np.argmax(cosines))
            if cosines[dof] < _AXIS_PARALLEL:
                raise InputError(f"{where}: direction {direction.round(3).tolist()} is not "
                                 "parallel to a root DoF axis")
        if not independent[dof]:
            raise InputError(f"{where}: DoF '{labels[dof]}' is driven by a constraint; "
                             "valid: independent DoFs")
        if dof in dofs:
            raise InputError(f"{where}: DoF '{labels[dof]}' already has actuator "
                             f"'{names[dofs.index(dof)]}'")
        names.append(spec.name)
        dofs.append(dof)
        forces.append(spec.optimal_force)
        kept.append(spec)
    if not names:
        raise InputError(f"{path}: no enabled coordinate, point or torque actuator")
    dof_arr = np.array(dofs, dtype=np.int64)
    f_opt = np.array(forces, dtype=np.float64)
    if n_muscles and config.gamma > 0.0:
        beta = beta_max_for_optimal_force(f_opt, n_muscles=n_muscles, gamma=config.gamma)
    else:
        beta = f_opt.copy()
    return Actuators(tuple(names), dof_arr, root[dof_arr], trans[dof_arr], f_opt, beta,
                     tuple(kept))


# ------------------------------------------------------------------------------ reduction


def _dependent_dofs(plant: Plant) -> NDArray[np.int64]:
    """c dependent DoFs: first joints of joint equalities, the rest by pivoted QR of J_c."""
    model = plant.model
    J = np.array(plant.J_c)
    if J.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    _, _, root = _dof_layout(model)
    chosen: list[int] = []
    rows_left = []
    row = 0
    for i in range(model.neq):
        if not plant.data.eq_active[i]:
            continue
        kind = int(model.eq_type[i])
        n_rows = {int(mujoco.mjtEq.mjEQ_JOINT): 1, int(mujoco.mjtEq.mjEQ_CONNECT): 3}.get(
            kind, 6 if float(model.eq_data[i, 10]) != 0.0 else 3)
        if kind == int(mujoco.mjtEq.mjEQ_JOINT):
            chosen.append(int(model.jnt_dofadr[model.eq_obj1id[i]]))
        else:
            rows_left.extend(range(row, row + n_rows))
        row += n_rows
    if rows_left:
        weights = np.where(root, 1e-3, 1.0)
        weights[chosen] = 0.0
        _, _, piv = scipy.linalg.qr(J[rows_left] * weights, pivoting=True, mode="economic")
        chosen += [int(p) for p in piv[: np.linalg.matrix_rank(J[rows_left])]]
    return np.array(sorted(chosen), dtype=np.int64)


def _constraint_columns(plant: Plant) -> NDArray[np.bool_]:
    """``(nv,)`` DoFs that a constraint row may involve (J_c's nonzeros at this state and
    the second joint of every joint equality, whose coefficient P′ may vanish)."""
    model = plant.model
    columns = np.any(np.abs(plant.J_c) > 0.0, axis=0)
    for i in range(model.neq):
        if int(model.eq_type[i]) == int(mujoco.mjtEq.mjEQ_JOINT) and model.eq_obj2id[i] >= 0:
            columns[int(model.jnt_dofadr[model.eq_obj2id[i]])] = True
    return columns


def _null_basis(J_c: NDArray[np.float64], dep: NDArray[np.int64],
                ind: NDArray[np.int64]) -> NDArray[np.float64]:
    """Z (nv, nv − c) with J_c Z = 0 and Z[ind] = I."""
    nv = J_c.shape[1]
    Z = np.zeros((nv, ind.size))  # noqa: N806
    Z[ind, np.arange(ind.size)] = 1.0
    if dep.size:
        Z[dep] = -np.linalg.lstsq(J_c[:, dep], J_c[:, ind], rcond=None)[0]
    return Z


# ------------------------------------------------------------------------------ problem


@dataclass(frozen=True, eq=False)
class CmcProblem:
    """A validated run: built by :func:`prepare_cmc`, run by :func:`simulate_cmc`."""

    plant: Plant
    mode: str
    levels: tuple[tuple[_Tracked, ...], ...]
    loads: AppliedLoads | None
    actuators: Actuators
    dependent: NDArray[np.int64]
    independent: NDArray[np.int64]
    dof_labels: tuple[str, ...]
    t0: float
    intervals: int
    config: CmcConfig
    muscles: NDArray[np.int64]
    q0: NDArray[np.float64]
    v0: NDArray[np.float64]
    source: str


def _assemble(plant: Plant, q: NDArray[np.float64], v: NDArray[np.float64],
              dep: NDArray[np.int64], ind: NDArray[np.int64]) -> tuple[NDArray, NDArray]:
    """Satisfy the constraints by moving the dependent DoFs only (Newton on φ = 0), then
    set their velocities (J_c q̇ = 0), keeping the independent coordinates as given; a
    final mass-weighted projection polishes the result.

    Raises:
        SolverError: The constraints cannot be satisfied.
    """
    model = plant.model
    q, v = q.copy(), v.copy()
    if dep.size:
        scalar = np.array([int(model.jnt_type[model.dof_jntid[d]]) in (_HINGE, _SLIDE)
                           for d in dep])
        if scalar.all():
            qpos = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in dep])
            for _ in range(20):
                plant.set_state(q, v)
                if np.max(np.abs(plant.phi)) <= _PROJECTION_TOLERANCE:
                    break
                q[qpos] -= np.linalg.lstsq(plant.J_c[:, dep], plant.phi, rcond=None)[0]
            plant.set_state(q, v)
            v[dep] = -np.linalg.lstsq(plant.J_c[:, dep], plant.J_c[:, ind] @ v[ind],
                                      rcond=None)[0]
    q, v, _, _ = project_state(plant, q, v, tolerance=_PROJECTION_TOLERANCE)
    return q, v


def _initial_task_state(plant: Plant, levels, t: float, dep: NDArray[np.int64],
                        ind: NDArray[np.int64]) -> tuple[NDArray, NDArray]:
    """Pose and velocity matching the task goals at t.

    Damped Gauss–Newton on the stacked task errors from the model's default pose (its
    ``default`` keyframe, OpenSim's defaults in a converted model; else the reference pose),
    moved inside the joint ranges, assembled on the constraints at every iteration; then the
    least-squares velocity q̇ = Z (J Z)⁺ v_d in the constraint null space. Starting from the
    default pose keeps the solution on its branch: from MoBL's reference pose (a singular
    shoulder) the hand reaches the same goals with the shoulder elevated −178°.
    """
    model = plant.model
    tracked = [tr for level in levels for tr in level]
    goals = [tr.goal(t) for tr in tracked]
    q = default_qpos(model)
    limited = [j for j in range(model.njnt) if model.jnt_limited[j]
               and int(model.jnt_type[j]) in (_HINGE, _SLIDE)]
    adr = np.array([model.jnt_qposadr[j] for j in limited], dtype=int)
    low, high = model.jnt_range[limited, 0], model.jnt_range[limited, 1]
    # start inside the joint ranges (a hinge at its limit is often a singular pose)
    margin = 0.1 * (high - low)
    q[adr] = np.clip(q[adr], low + margin, high - margin)
    v = np.zeros(model.nv)
    previous = np.inf
    for _ in range(100):
        q, v = _assemble(plant, q, v, dep, ind)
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
    Z = _null_basis(np.array(plant.J_c), dep, ind)  # noqa: N806 - q̇ = Z q̇_ind meets J_c q̇ = 0
    v = Z @ np.linalg.lstsq(J @ Z, v_goal, rcond=None)[0]
    return _assemble(plant, q, v, dep, ind)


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

    Raises:
        FileFormatError, UnknownNameError, InputError: A bad input (see the module
            docstring and ``tsmc cmc --help``).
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
        levels = _task_goals(plant, goal_set, str(goals), (config.kp, config.kd))
        mode, times = "task", goal_set.time
    else:
        cmc_tasks = None if tasks is None else read_cmc_tasks(tasks)
        levels, times = _coordinate_goals(plant, goals, cmc_tasks, config)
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
        loads = apply_external_loads(
            model, read_external_loads(external_loads, lowpass_hz=config.loads_lowpass_hz))
        loads.check_time_range(t0, t0 + intervals * config.control_interval)
    muscles = muscle_ids(model)
    if config.actuation == "muscles" and muscles.size == 0:
        raise InputError("the model has no muscle actuators; valid: --actuation torque, or "
                         "a model with <muscle> actuators")
    plant.set_state(model.qpos0, np.zeros(model.nv))
    dependent = _dependent_dofs(plant)
    independent = np.setdiff1d(np.arange(model.nv), dependent)
    # initial state
    if mode == "joint":
        q = model.qpos0.copy()
        v = np.zeros(model.nv)
        for tr in levels[0]:
            g = tr.goal(t0)
            q[tr.task.qpos_adr] = g.x[0]
            v[tr.task.dof_adr] = g.v[0]
        q, v = _assemble(plant, q, v, dependent, independent)
    else:
        q, v = _initial_task_state(plant, levels, t0, dependent, independent)
    plant.set_state(q, v)
    labels, trans, root = _dof_layout(model)
    is_independent = np.zeros(model.nv, dtype=bool)
    is_independent[independent] = True
    n_muscles = int(muscles.size) if config.actuation == "muscles" else 0
    if actuators is None:
        acts = _default_actuators(model, is_independent, labels, trans, root, config)
    else:
        acts = _set_actuators(plant, read_actuator_set(actuators), Path(actuators),
                              is_independent, labels, trans, root, n_muscles, config)
    return CmcProblem(plant, mode, levels, loads, acts, dependent, independent, tuple(labels),
                    t0, intervals, config, muscles, q, v, goals.name)


# ------------------------------------------------------------------------------ result


@dataclass(frozen=True, eq=False)
class CmcResult:
    """A CMC run sampled at the control times t_k (K intervals: K + 1 samples).

    Controls and forces at t_k are those applied over [t_k, t_k + Δ]; the last ones are
    computed but not applied.

    Attributes:
        mode: ``'task'`` or ``'joint'``.
        actuation: ``'muscles'`` or ``'torque'``.
        time: ``(T,)`` [s].
        qpos_labels, dof_labels: Names of the position and velocity coordinates.
        q: ``(T, nq)``; u: ``(T, nv)`` generalized positions and velocities.
        muscle_names: ``(m,)`` (empty under torque actuation).
        activation: ``(T, m)``; excitation: ``(T, m)``; muscle_force: ``(T, m)`` [N].
        actuators: The reserve/residual actuators.
        actuator_force: ``(T, k)`` β [N or N m] applied over each interval (its mean over
            the steps with reserve feedback; torque actuation: τ on their DoFs).
        reserve_plan: ``(T, k)`` β* of Eq. (43) at t_k (``actuator_force`` without reserve
            feedback).
        residual_actuators: ``(T, r)`` the residuals as the values of the actuator set's
            point and torque actuators that apply the same root generalized forces
            (OpenSim's convention: forces at their points along ground axes, torques about
            ground axes), or ``None`` (no such set).
        tau: ``(T, nv)`` controller's τ [N, N m].
        task_labels: Column labels of the task errors; task_errors: ``(T, e)`` goal −
            actual [m or rad].
        task_parts: ``(name, unit, columns)`` of each task part for the summaries.
        constraint_violation: ``(T,)`` max |φ| of each recorded state [m, rad].
        constraint_drift_max: Largest |φ| after a step, before its projection.
        so_failures: Times [s] of the intervals where Eq. (43) failed.
        widenings: ``(T,)`` reserve widenings of each solve.
        interior_point_solves: Solves of Eq. (43) that the dual Newton method handed to
            Clarabel (it did not converge within its step limit).
        timings: Wall time per phase [s].
        metadata: Settings, for file headers.
    """

    mode: str
    actuation: str
    time: NDArray[np.float64]
    qpos_labels: tuple[str, ...]
    dof_labels: tuple[str, ...]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    muscle_names: tuple[str, ...]
    activation: NDArray[np.float64]
    excitation: NDArray[np.float64]
    muscle_force: NDArray[np.float64]
    actuators: Actuators
    actuator_force: NDArray[np.float64]
    reserve_plan: NDArray[np.float64]
    residual_actuators: NDArray[np.float64] | None
    tau: NDArray[np.float64]
    task_labels: tuple[str, ...]
    task_errors: NDArray[np.float64]
    task_parts: tuple[tuple[str, str, tuple[int, ...]], ...]
    constraint_violation: NDArray[np.float64]
    constraint_drift_max: float
    so_failures: tuple[float, ...]
    widenings: NDArray[np.int64]
    interior_point_solves: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)

    # -------------------------------------------------------------- summaries

    def residual_values(self) -> NDArray[np.float64]:
        """``(T, k)`` :attr:`actuator_force` with the residual columns in the actuator set's
        convention when there is one (:attr:`residual_actuators`)."""
        values = self.actuator_force.copy()
        if self.residual_actuators is not None:
            values[:, self.actuators.residual] = self.residual_actuators
        return values

    def _actuator_stats(self, columns: NDArray[np.int64]
                        ) -> list[tuple[str, str, float, float, float]]:
        forces = self.residual_values()
        out = []
        for j in columns:
            values = forces[:, j]
            k = int(np.argmax(np.abs(values)))
            unit = "N" if self.actuators.translational[j] else "N m"
            out.append((self.actuators.names[j], unit, _rms(values), float(abs(values[k])),
                        float(self.time[k])))
        return out

    def residual_stats(self) -> list[tuple[str, str, float, float, float]]:
        """Per residual: ``(name, unit, rms, max |β|, time of max)`` (:meth:`residual_values`)."""
        return self._actuator_stats(np.flatnonzero(self.actuators.residual))

    def reserve_stats(self) -> list[tuple[str, str, float, float, float]]:
        """Per reserve: ``(name, unit, rms, max |β|, time of max)``, largest first."""
        return sorted(self._actuator_stats(np.flatnonzero(~self.actuators.residual)),
                      key=lambda r: -r[3])

    def reserve_feedback(self) -> tuple[str, float, float]:
        """``(name, max |applied − planned|, time)`` over the reserves (feedback share)."""
        gap = np.abs(self.actuator_force - self.reserve_plan)
        gap[:, self.actuators.residual] = 0.0
        if not gap.size:
            return ("", 0.0, float(self.time[0]))
        k, j = np.unravel_index(int(np.argmax(gap)), gap.shape)
        return (self.actuators.names[j], float(gap[k, j]), float(self.time[k]))

    def task_stats(self) -> list[tuple[str, str, float, float]]:
        """Per task part: ``(name, unit, rms, max)`` of the error norm [m or rad]."""
        out = []
        for name, unit, cols in self.task_parts:
            norm = np.linalg.norm(self.task_errors[:, list(cols)], axis=1)
            out.append((name, unit, _rms(norm), float(np.max(norm))))
        return out

    def summary(self, wall_s: float) -> dict:
        """The ``<trial>_summary.json`` payload (keys as documented by ``tsmc cmc``)."""
        res = self.residual_stats()
        forces = [r for r, j in zip(res, np.flatnonzero(self.actuators.residual),
                                    strict=True) if self.actuators.translational[j]]
        moments = [r for r, j in zip(res, np.flatnonzero(self.actuators.residual),
                                     strict=True) if not self.actuators.translational[j]]
        reserves = self.reserve_stats()
        tasks = self.task_stats()
        return {
            "mode": self.mode,
            "actuation": self.actuation,
            "wall_s": float(wall_s),
            "sim_t0": float(self.time[0]),
            "sim_t1": float(self.time[-1]),
            "residual_force_rms_N": {r[0]: r[2] for r in forces},
            "residual_force_max_N": {r[0]: r[3] for r in forces},
            "residual_moment_rms_Nm": {r[0]: r[2] for r in moments},
            "residual_moment_max_Nm": {r[0]: r[3] for r in moments},
            "reserve_max_Nm": max((r[3] for r in reserves), default=0.0),
            "reserve_feedback_max_Nm": self.reserve_feedback()[1],
            "task_error_rms": {f"{t[0]} [{t[1]}]": t[2] for t in tasks},
            "task_error_max": {f"{t[0]} [{t[1]}]": t[3] for t in tasks},
            "so_failures": len(self.so_failures),
            "so_interior_point_solves": self.interior_point_solves,
            "constraint_violation_max": float(np.max(self.constraint_violation)),
            "activation_mean": (float(np.mean(self.activation)) if self.activation.size
                                else None),
        }

    # -------------------------------------------------------------- files

    def tables(self) -> dict[str, pd.DataFrame]:
        """The storage outputs by part: controls, states, actuation_force, task_errors."""
        index = pd.Index(self.time, name="time")
        acts = self.actuators
        controls = {n: self.excitation[:, i] for i, n in enumerate(self.muscle_names)}
        actuators = self.residual_values()
        controls.update({n: actuators[:, j] / acts.optimal_force[j]
                         for j, n in enumerate(acts.names)})
        states = {f"{n}/value": self.q[:, i] for i, n in enumerate(self.qpos_labels)}
        states.update({f"{n}/speed": self.u[:, i] for i, n in enumerate(self.dof_labels)})
        states.update({f"{n}/activation": self.activation[:, i]
                       for i, n in enumerate(self.muscle_names)})
        forces = {n: self.muscle_force[:, i] for i, n in enumerate(self.muscle_names)}
        forces.update({n: actuators[:, j] for j, n in enumerate(acts.names)})
        errors = {n: self.task_errors[:, i] for i, n in enumerate(self.task_labels)}
        return {name: pd.DataFrame(cols, index=index) for name, cols in (
            ("controls", controls), ("states", states), ("actuation_force", forces),
            ("task_errors", errors))}

    def report(self, wall_s: float, trial: str) -> str:
        """The ``<trial>_report.md`` text."""
        lines = [f"# tsmc cmc: {trial}", "",
                 f"- mode: {self.mode}, actuation: {self.actuation}, "
                 f"{self.time[0]:.4g}..{self.time[-1]:.4g} s, "
                 f"{self.time.size - 1} control intervals",
                 f"- wall time: {wall_s:.3f} s (" + ", ".join(
                     f"{k} {v:.3f} s" for k, v in self.timings.items()) + ")",
                 f"- SO failures: {len(self.so_failures)}" + (
                     " at t = " + ", ".join(f"{t:.4g}" for t in self.so_failures) + " s"
                     if self.so_failures else ""),
                 f"- reserve widenings: {int(np.sum(self.widenings))}; solves handed from "
                 f"the dual Newton method to Clarabel: {self.interior_point_solves}",
                 "- reserve feedback (applied − planned, largest): {1:.4g} on {0} at "
                 "t = {2:.4g} s".format(*self.reserve_feedback()),
                 f"- constraint violation max: {np.max(self.constraint_violation):.3g} "
                 f"(before projection: {self.constraint_drift_max:.3g})", ""]
        for title, stats in (("Residuals (root DoFs)", self.residual_stats()),
                             ("Largest reserves", self.reserve_stats()[:8])):
            if stats:
                lines += [f"## {title}", "", "| actuator | unit | RMS | max | t(max) |",
                          "|---|---|---|---|---|"]
                lines += [f"| {n} | {u} | {r:.4g} | {m:.4g} | {t:.4g} |"
                          for n, u, r, m, t in stats]
                lines.append("")
        lines += ["## Tracking errors (goal − actual)", "", "| task | RMS | max |",
                  "|---|---|---|"]
        for name, unit, rms, mx in self.task_stats():
            scale, shown = (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")
            lines.append(f"| {name} | {rms * scale:.4g} {shown} | {mx * scale:.4g} {shown} |")
        return "\n".join(lines) + "\n"

    def stdout_summary(self, wall_s: float) -> str:
        """A few lines for the terminal."""
        lines = [f"cmc: {self.mode} mode, {self.actuation}, {self.time[0]:.4g}..."
                 f"{self.time[-1]:.4g} s in {wall_s:.3f} s wall, "
                 f"{len(self.so_failures)} SO failure(s), constraint violation "
                 f"{np.max(self.constraint_violation):.2g}"]
        residuals = self.residual_stats()
        if residuals:
            lines.append("residuals (rms/max): " + ", ".join(
                f"{n} {r:.3g}/{m:.3g} {u}" for n, u, r, m, _ in residuals))
        reserves = self.reserve_stats()[:3]
        if reserves:
            lines.append("largest reserves: " + ", ".join(
                f"{n} {m:.3g} {u} at {t:.4g} s" for n, u, _, m, t in reserves))
        stats = self.task_stats()
        worst = {unit: max((s for s in stats if s[1] == unit), key=lambda s: s[2], default=None)
                 for unit in ("m", "rad")}
        for unit, item in worst.items():
            if item is not None:
                scale, shown = (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")
                lines.append(f"worst tracking RMS ({shown}): {item[0]} {item[2] * scale:.3g}")
        return "\n".join(lines) + "\n"


def _rms(values: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else 0.0


# ------------------------------------------------------------------------------ loop


class _LevelRows:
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

    def __init__(self, plant: Plant, level: Sequence[_Tracked]) -> None:
        self.level = level
        self.name = "+".join(tr.task.name for tr in level)
        offsets = np.cumsum([0, *(tr.task.dim for tr in level)])
        self.n = int(offsets[-1])
        columns = [_goal_columns(tr.goal) for tr in level]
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


def _error_layout(levels) -> tuple[tuple[str, ...], tuple[tuple[str, str, tuple[int, ...]], ...]]:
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


def simulate_cmc(problem: CmcProblem) -> CmcResult:
    """Run the control loop of the module docstring on a prepared problem.

    Raises:
        SolverError: The state cannot be projected onto the constraints.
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
    n_steps = cfg.steps_per_interval or _default_steps(cfg.control_interval, dyn)
    h = cfg.control_interval / n_steps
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
            coupling[dep] = _constraint_columns(plant)[ind][None, :]
            support = (coupling.T.astype(float) @ support.astype(float)) > 0.0
        qp = build_redundancy_problem(
            ind.size, m, reserve_dofs=reserve_rows, beta_max=acts.beta_max, support=support,
            settings=RedundancySettings(gamma=cfg.gamma))

    labels, parts = _error_layout(problem.levels)
    level_rows = [_LevelRows(plant, level) for level in problem.levels]
    rec_q, rec_u = np.zeros((T, nq)), np.zeros((T, nv))
    rec_act, rec_exc, rec_fm = np.zeros((T, m)), np.zeros((T, m)), np.zeros((T, m))
    rec_beta, rec_tau = np.zeros((T, acts.dofs.size)), np.zeros((T, nv))
    rec_plan = np.zeros_like(rec_beta)
    rec_err = np.zeros((T, len(labels)))
    violation = np.zeros(T)
    widenings = np.zeros(T, dtype=np.int64)
    interior_point_solves = 0
    failures: list[float] = []
    drift_max = 0.0
    timing = dict.fromkeys(("controller", "redundancy", "activation", "integration"), 0.0)

    q, v = problem.q0.copy(), problem.v0.copy()
    act = np.zeros(m)
    plant.set_state(q, v)
    violation[0] = float(np.max(np.abs(plant.phi), initial=0.0))

    for k in range(T):
        t = float(times[k])
        clock = _time.perf_counter()
        plant.set_state(q, v)
        t_loads = t + 0.5 * cfg.control_interval if k < K else t  # the interval's midpoint
        ext = None if loads is None else loads.generalized_force(plant, t_loads)
        if ext is not None:
            plant.update(qfrc_external=ext)
        terms, errors = zip(*(rows.term(plant, t) for rows in level_rows), strict=True)
        projection = project(plant, c_model)
        result = solve_priority(projection, list(terms), tau0=cfg.tau0)
        tau = result.tau
        rec_q[k], rec_u[k], rec_tau[k] = q, v, tau
        rec_err[k] = np.concatenate(errors)
        timing["controller"] += _time.perf_counter() - clock

        if muscles_on:
            clock = _time.perf_counter()
            state = _midpoint_muscle_state(plant, ids, q, v, result.qdd, cfg.control_interval)
            Z = _null_basis(np.array(plant.J_c), dep, ind) if dep.size else None  # noqa: N806
            tau_r = tau[ind] if Z is None else Z.T @ tau
            R_r = state.R_m[ind] if Z is None else Z.T @ state.R_m  # noqa: N806
            reachable = dyn.reachable(act, h=h, steps=n_steps) if k else None
            if reachable is not None:  # the first interval starts in its own solution
                qp.set_activation_bounds(*np.clip(reachable, 0.0, 1.0))
            try:
                solution = solve(qp, tau=tau_r, R_m=R_r, gain=state.gain, bias=state.bias)
                target, beta = solution.activations, solution.reserves
                widenings[k] = solution.widenings
                interior_point_solves += solution.solver == "clarabel"
            except RedundancyError:
                failures.append(t)
                target = act.copy() if k else np.zeros(m)
                remainder = tau_r - R_r @ state.forces(target)
                beta = remainder[reserve_rows]
            if k == 0:
                act = target.copy()  # start in the activations of the first solution
            timing["redundancy"] += _time.perf_counter() - clock
            clock = _time.perf_counter()
            excitation = dyn.invert(act, target, h=h, steps=n_steps, tolerance=1e-10,
                                    reachable=reachable).excitation
            timing["activation"] += _time.perf_counter() - clock
            rec_act[k], rec_exc[k] = act, excitation
            muscle_generalized_force(plant, ids, act)  # the forces at (q_k, q̇_k)
            rec_fm[k] = -plant.data.actuator_force[ids]
            rec_beta[k] = rec_plan[k] = beta
        else:
            beta = tau[acts.dofs]
            rec_beta[k] = rec_plan[k] = beta
        if k == K:
            break

        clock = _time.perf_counter()
        ext_force = np.zeros(nv) if ext is None else ext
        stage = None
        if muscles_on and cfg.reserve_feedback:
            planned = tau_r.copy()  # the muscles' share of Zᵀ τ (Eq. 43's equality)
            planned[reserve_rows] -= beta
            bound = np.maximum(acts.beta_max, np.abs(beta))  # widened bounds stay widened
            stage = _StageForces(ids, ext_force, feedback=_ReserveFeedback(
                independent_basis if Z is None else Z, planned, beta, bound, reserve_rows, S))
        elif muscles_on:
            stage = _StageForces(ids, S @ beta + ext_force)
        held = tau + ext_force
        for step in range(n_steps):
            t_step = t + step * h
            if stage is not None:
                stage.hold(act)
            plant.set_state(q, v)
            a0 = hard_accelerations(plant, held if stage is None else stage(plant))
            q, v = rk4_step(plant, q, v, held if stage is None else stage, h, a0=a0)
            q, v, before, after = project_state(
                plant, q, v, tolerance=_PROJECTION_TOLERANCE,
                velocity_tolerance=_PROJECTION_TOLERANCE / h, t=t_step + h)
            drift_max = max(drift_max, before)
            violation[k + 1] = max(violation[k + 1], after)
            if muscles_on:
                act = dyn.step(act, excitation, h)
        timing["integration"] += _time.perf_counter() - clock
        if stage is not None and stage.applied:
            rec_beta[k] = np.mean(stage.applied, axis=0)

    qpos_labels = _qpos_labels(model)
    as_actuators = _residuals_as_actuators(model, acts, rec_q, rec_beta)
    muscle_names = tuple(object_names(model, mujoco.mjtObj.mjOBJ_ACTUATOR)[i] for i in ids)
    metadata = {
        "tsmc_mode": problem.mode,
        "actuation": cfg.actuation,
        "constraint_model": c_model.value,
        "control_interval": repr(cfg.control_interval),
        "steps_per_interval": str(n_steps),
        "gamma": repr(cfg.gamma),
        "reserve_feedback": str(bool(muscles_on and cfg.reserve_feedback)).lower(),
        "goals": problem.source,
    }
    return CmcResult(
        mode=problem.mode, actuation=cfg.actuation, time=times, qpos_labels=qpos_labels,
        dof_labels=problem.dof_labels, q=rec_q, u=rec_u, muscle_names=muscle_names,
        activation=rec_act, excitation=rec_exc, muscle_force=rec_fm, actuators=acts,
        actuator_force=rec_beta, reserve_plan=rec_plan, residual_actuators=as_actuators,
        tau=rec_tau, task_labels=labels,
        task_errors=rec_err,
        task_parts=parts, constraint_violation=violation, constraint_drift_max=drift_max,
        so_failures=tuple(failures), widenings=widenings,
        interior_point_solves=interior_point_solves, timings=timing, metadata=metadata,
    )


@dataclass(frozen=True)
class _ReserveFeedback:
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


class _StageForces:
    """τ(plant) of the muscles plus held (or fed-back) generalized forces, at each RK4 stage.

    Muscle forces use the activation held over the step (MuJoCo's convention: the force of
    a step uses the activation at its start) at the stage's state; the external loads are
    held over the control interval, and the reserves too unless ``feedback`` is given.
    :attr:`applied` collects the reserves of each step's first stage.
    """

    def __init__(self, muscles: NDArray[np.int64], held: NDArray[np.float64], *,
                 feedback: _ReserveFeedback | None = None) -> None:
        self._muscles = muscles
        self._held = held
        self._feedback = feedback
        self._activation = np.zeros(muscles.size)
        self._first = False
        self.applied: list[NDArray[np.float64]] = []

    def hold(self, activation: NDArray[np.float64]) -> None:
        """Activation of the next step."""
        self._activation = activation.copy()
        self._first = True

    def __call__(self, plant: Plant) -> NDArray[np.float64]:
        force = self._held + muscle_generalized_force(plant, self._muscles, self._activation)
        if self._feedback is None:
            return force
        beta = self._feedback.reserves(force - self._held)
        if self._first:
            self.applied.append(beta)
            self._first = False
        return force + self._feedback.S @ beta


def _midpoint_muscle_state(plant: Plant, ids: NDArray[np.int64], q: NDArray[np.float64],
                           v: NDArray[np.float64], qdd: NDArray[np.float64], interval: float):
    """Muscle state (:func:`muscle_state`) at the interval's midpoint, predicted from q̈.

    (q, q̇) advanced by Δ/2 with the controller's q̈ held: the gains, biases and moment
    arms of Eq. (43) are those the muscles meet on average over the interval (module
    docstring, Reserve feedback). The plant is left at (q, v).
    """
    half = 0.5 * interval
    q_mid = np.array(q, dtype=np.float64)
    mujoco.mj_integratePos(plant.model, q_mid, v + 0.5 * half * qdd, half)
    plant.set_state(q_mid, v + half * qdd)
    state = muscle_state(plant.model, plant.data, ids=ids)
    plant.set_state(q, v)
    return state


_MAX_STEP = 5e-3  # [s] largest default integration step


def _default_steps(interval: float, dyn: ActivationDynamics | None) -> int:
    """Steps per control interval of :attr:`CmcConfig.steps_per_interval` ``None``."""
    longest = _MAX_STEP
    if dyn is not None and dyn.m:
        longest = min(longest, 0.5 * float(np.min(dyn.t_act)))
    return max(1, math.ceil(interval / longest - 1e-9))


def _residuals_as_actuators(model: mujoco.MjModel, acts: Actuators, q: NDArray[np.float64],
                            beta: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``(T, r)`` values of the set's residual actuators giving the root generalized forces
    β of each recorded pose (:meth:`Actuators.residual_wrench_basis`), or ``None``."""
    data = mujoco.MjData(model)
    rows = np.flatnonzero(acts.residual)
    out = np.zeros((q.shape[0], rows.size))
    for k in range(q.shape[0]):
        data.qpos[:] = q[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        basis = acts.residual_wrench_basis(model, data)
        if basis is None:
            return None
        out[k] = np.linalg.solve(basis, beta[k, rows])
    return out


def _qpos_labels(model: mujoco.MjModel) -> tuple[str, ...]:
    labels: list[str] = []
    for j, name in enumerate(object_names(model, mujoco.mjtObj.mjOBJ_JOINT)):
        name = name or f"joint{j}"
        kind = int(model.jnt_type[j])
        if kind == _FREE:
            labels += [f"{name}_{c}" for c in ("px", "py", "pz", "qw", "qx", "qy", "qz")]
        elif kind == _BALL:
            labels += [f"{name}_{c}" for c in ("qw", "qx", "qy", "qz")]
        else:
            labels.append(name)
    return tuple(labels)


# ------------------------------------------------------------------------------ run


@dataclass(frozen=True, eq=False)
class CmcRun:
    """A finished run: the result, its summary and the files written.

    Attributes:
        result: The sampled run.
        summary: The ``_summary.json`` payload.
        paths: Files written, in order.
        wall_s: Wall time from reading the inputs to writing the outputs [s].
    """

    result: CmcResult
    summary: dict
    paths: tuple[Path, ...]
    wall_s: float


def trial_name(goals: str | Path) -> str:
    """Default trial name: the goals file's stem without a trailing ``_goals``."""
    stem = Path(goals).stem
    return stem.removesuffix("_goals") or stem


def write_outputs(
    result: CmcResult, outdir: str | Path, trial: str, *, format: str = "sto",
    start: float | None = None,
) -> tuple[tuple[Path, ...], dict, float]:
    """Write the storage files, then the summary JSON and the report.

    Storage files are ``<outdir>/<trial>_{controls,states,actuation_force,task_errors}``
    (``.sto``, or ``.csv`` with ``format='csv'``); a failure while writing removes the
    files already written, so that no partial output is left.

    Args:
        result: The run.
        outdir: Output folder (created).
        trial: File name prefix.
        format: ``'sto'`` or ``'csv'``.
        start: ``time.perf_counter()`` when the inputs started to be read (for ``wall_s``).

    Returns:
        ``(paths, summary, wall_s)``.
    """
    outdir = Path(outdir)
    suffix = "csv" if format == "csv" else "sto"
    written: list[Path] = []
    try:
        for part, table in result.tables().items():
            path = outdir / f"{trial}_{part}.{suffix}"
            write_storage(path, table, name=f"{trial}_{part}", format=format,
                          metadata=result.metadata)
            written.append(path)
        wall = _time.perf_counter() - start if start is not None else 0.0
        summary = result.summary(wall)
        path = outdir / f"{trial}_summary.json"
        with atomic_text(path) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        written.append(path)
        path = outdir / f"{trial}_report.md"
        with atomic_text(path) as handle:
            handle.write(result.report(wall, trial))
        written.append(path)
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise
    return tuple(written), summary, wall


def run_cmc(
    goals: str | Path,
    plant: Plant,
    *,
    config: CmcConfig,
    outdir: str | Path,
    trial: str | None = None,
    tasks: str | Path | None = None,
    external_loads: str | Path | None = None,
    actuators: str | Path | None = None,
    format: str = "sto",
) -> CmcRun:
    """Read the inputs, run the loop, write the outputs (``tsmc cmc``).

    Args:
        goals: A task goals ``.sto`` (task mode) or a coordinates ``.mot``/``.sto``.
        plant: The model's plant (its data are overwritten).
        config: Settings.
        outdir: Output folder.
        trial: File prefix (default: :func:`trial_name` of ``goals``).
        tasks: OpenSim CMC task set (joint mode: kp, kv, on/active per coordinate).
        external_loads: OpenSim ExternalLoads XML.
        actuators: OpenSim CMC actuator force set (residuals and reserves).
        format: Storage output format, ``'sto'`` or ``'csv'``.

    Raises:
        TsmcError: A bad input (nothing is written) or a failure of the simulation.
    """
    start = _time.perf_counter()
    problem = prepare_cmc(goals, plant, config=config, tasks=tasks,
                          external_loads=external_loads, actuators=actuators)
    result = simulate_cmc(problem)
    paths, summary, wall = write_outputs(result, outdir, trial or trial_name(goals),
                                         format=format, start=start)
    return CmcRun(result, summary, paths, wall)
