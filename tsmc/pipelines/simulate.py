"""Torque-driven task-space simulation: goals → tracking law → ITSC → constrained step.

Each step k at time t_k = k h:

1. the plant is set to the state (q_k, q̇_k);
2. every task's goal is evaluated at t_k and the tracking law, Eq. (35), gives its desired
   acceleration;
3. the prioritized controller (Algorithm 1, Eqs. 31–33, with the chosen constraint model
   and optional selection B, Eq. S-50) gives τ_k;
4. τ_k is held over [t_k, t_k + h] and the hard-constrained equations of motion are
   integrated, then the state is projected onto the constraint manifold.

Honouring the constraints
-------------------------
The paper's controller assumes hard (ideal) constraints, whereas MuJoCo's equality
constraints are soft (a spring-damper set by ``solref``/``solimp``; MuJoCo clamps the time
constant to at least 2 h), so ``mj_step`` leaves violations far above the ≤ 1e-6 target.
A projection onto φ(q) = 0 meets the target for any integrator, but only a high-order
integrator of the hard dynamics keeps an absolute-coordinate model on the same motion as
its generalized-coordinate twin (a released double pendulum is chaotic, so first-order
methods drift apart quickly); the strategies compared are recorded in
``examples/benchmarks/README.md``. Hence:

* **Dynamics**: q̈ = M⁻¹ (N_cᵀ τ − N_cᵀ f − b_c) with Model-A's projection (Eqs. 15–16),
  the exact solution of M q̈ + f + J_cᵀ λ = τ, J_c q̈ = b for any τ (the motion does not
  depend on the controller's constraint model). MuJoCo's own constraint solver is not used
  to step; MuJoCo provides M, f, J_c, b (through :class:`~tsmc.plant.Plant`) and the
  configuration update (``mj_integratePos``, so quaternions stay unit).
* **Integrator**: classical 4-stage Runge–Kutta with τ held (zero-order hold), positions
  advanced on the configuration manifold as MuJoCo's own RK4 does.
* **Projection** after each step: Gauss–Newton on φ(q) = 0 with mass-weighted minimum-norm
  corrections Δq = −M⁻¹ J_cᵀ (J_c M⁻¹ J_cᵀ)⁺ φ until max |φ| ≤ ``projection_tolerance``,
  then, when max |J_c q̇| exceeds ``projection_tolerance / timestep``,
  q̇ ← q̇ − M⁻¹ J_cᵀ (J_c M⁻¹ J_cᵀ)⁺ J_c q̇ (the velocity an ideal constraint impulse
  leaves). RK4 drifts off the manifold only by its truncation error per step, so the
  projection changes the state very little;
  ``constraint_drift`` records the violation before it, ``constraint_violation`` after.

τ is held over each step, like a digital controller at 1/h. Against a moving goal
this delays the commanded acceleration by about h/2, so the steady tracking error grows
with h.

Results are a frozen :class:`SimulationResult`; :meth:`SimulationResult.write` writes them
as OpenSim storage files.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from tsmc.control import ControllerResult, Task
from tsmc.control.goals import FunctionGoal
from tsmc.control.levels import LevelRows
from tsmc.control.loop import StepLoop, control_step
from tsmc.control.tracked import TrackedTask
from tsmc.errors import InputError, UnknownNameError
from tsmc.io.storage import write_storage
from tsmc.model.coordinates import dof_labels as velocity_labels
from tsmc.model.coordinates import qpos_labels as coordinate_labels
from tsmc.plant import PINV_RTOL, ConstraintModel, Plant
from tsmc.plant.mujoco_compat import object_names
from tsmc.plant.stepping import hard_accelerations, project_state

__all__ = [
    "SimulationConfig",
    "SimulationResult",
    "TaskRecord",
    "simulate",
]

@dataclass(frozen=True)
class SimulationConfig:
    """Settings of :func:`simulate`.

    Attributes:
        duration: Simulated time [s] (> 0); the last sample is at ``round(duration / h) h``.
        timestep: Step h [s] (> 0).
        constraint_model: Constraint projection of the controller: ``'none'``, ``'A'`` or
            ``'B'`` (section II-C). The simulated dynamics always honour the constraints.
        selection: Optional ``(nv,)`` booleans, True for actuated DoFs (matrix B, S-49).
        tau0: Null-space forces τ_0 of Eq. (31): ``'zero'`` or ``'compensate'``.
        projection_tolerance: Largest |φ| [m, rad] accepted after a step (> 0).
        max_projection_iterations: Gauss–Newton iterations allowed per step (≥ 1).
        rtol: Relative tolerance of the controller's pseudo-inverses.
    """

    duration: float
    timestep: float = 1e-3
    constraint_model: str = "A"
    selection: tuple[bool, ...] | None = None
    tau0: Literal["zero", "compensate"] = "zero"
    projection_tolerance: float = 1e-12
    max_projection_iterations: int = 10
    rtol: float = PINV_RTOL

    def __post_init__(self) -> None:
        for name in ("duration", "timestep", "projection_tolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"simulation {name} must be a positive number, got {value}")
        if self.max_projection_iterations < 1:
            raise InputError(
                "simulation max_projection_iterations must be >= 1, got "
                f"{self.max_projection_iterations}"
            )
        if self.tau0 not in ("zero", "compensate"):
            raise InputError(f"tau0 '{self.tau0}' is unknown; valid: zero, compensate")
        ConstraintModel.parse(self.constraint_model, where="simulation")


@dataclass(frozen=True)
class TaskRecord:
    """One task over time (T samples, d selected axes).

    Attributes:
        name: Task label.
        axes: Selected axes (indices into the task's full coordinates).
        x: ``(T, g)`` value in goal coordinates (point [m], wxyz quaternion, ...).
        x_desired: ``(T, g)`` goal value.
        v: ``(T, d)`` velocity J_t q̇ [m/s, rad/s].
        v_desired: ``(T, d)`` goal velocity.
        a_command: ``(T, d)`` desired acceleration of the tracking law, Eq. (35), scaled by
            the task's √weight.
        a: ``(T, d)`` task acceleration J_t q̈ − b_t that τ produced [m/s², rad/s²].
        error: ``(T, d)`` tracking error x_d ⊖ x (rotation vector for orientations).
        f: ``(T, d)`` task force f_k, Eq. (32) [N, N m].
        tau: ``(T, nv)`` its generalized force J_{k|k−1*}ᵀ f_k [N, N m].
    """

    name: str
    axes: tuple[int, ...]
    x: NDArray[np.float64]
    x_desired: NDArray[np.float64]
    v: NDArray[np.float64]
    v_desired: NDArray[np.float64]
    a_command: NDArray[np.float64]
    a: NDArray[np.float64]
    error: NDArray[np.float64]
    f: NDArray[np.float64]
    tau: NDArray[np.float64]


@dataclass(frozen=True)
class SimulationResult:
    """A simulated motion, sampled at t_k = k h (T = steps + 1 samples).

    τ and its parts at t_k are the values applied over [t_k, t_{k+1}] (the last one is
    computed but not applied). ``tau = tau_tasks + tau_null + tau_selection``;
    M q̈ + f = τ − τ_c.

    Attributes:
        time: ``(T,)`` [s].
        qpos_labels: Names of the position coordinates (free joints: ``<joint>_px`` …
            ``<joint>_qz``, ball joints ``<joint>_qw`` …).
        dof_labels: Names of the DoFs (free joints: ``<joint>_vx`` … ``<joint>_wz``, the
            angular ones in the body frame, as MuJoCo's velocities).
        q: ``(T, nq)`` generalized positions [m, rad, quaternion].
        u: ``(T, nv)`` generalized velocities [m/s, rad/s].
        udot: ``(T, nv)`` generalized accelerations q̈ that τ produced [m/s², rad/s²].
        tasks: One :class:`TaskRecord` per task, in priority order.
        tau: ``(T, nv)`` applied generalized forces [N, N m].
        tau_tasks: ``(T, nv)`` Σ J_{i|i−1*}ᵀ f_i (Eq. 31).
        tau_null: ``(T, nv)`` N_{g*}ᵀ τ_0 (Eq. 31).
        tau_selection: ``(T, nv)`` correction removing passive forces (S-50).
        tau_c: ``(T, nv)`` constraint generalized forces J_cᵀ λ, as the controller computes
            them (Eq. 15 or 20): those of the simulated motion for Model-A and Model-B, zero
            for ``'none'`` (which ignores the constraints).
        constraint_labels: One label per constraint row (see ``Plant.constraint_labels``).
        lam: ``(T, c)`` the controller's Lagrange multipliers λ [N, N m] (minimum norm when
            constraint rows are redundant).
        constraint_violation: ``(T,)`` max |φ| [m, rad] of each recorded state.
        constraint_drift: ``(T,)`` max |φ| after the step, before the projection (the
            initial state's violation before it was assembled at k = 0).
        passive_residual: ``(T,)`` max |τ| on passive DoFs (0 without selection).
        body_names: Bodies (world excluded).
        body_pos: ``(T, nb, 3)`` body-frame origins in ground [m].
        body_quat: ``(T, nb, 4)`` body orientations in ground (wxyz).
        metadata: Settings, for file headers.
    """

    time: NDArray[np.float64]
    qpos_labels: tuple[str, ...]
    dof_labels: tuple[str, ...]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    udot: NDArray[np.float64]
    tasks: tuple[TaskRecord, ...]
    tau: NDArray[np.float64]
    tau_tasks: NDArray[np.float64]
    tau_null: NDArray[np.float64]
    tau_selection: NDArray[np.float64]
    tau_c: NDArray[np.float64]
    constraint_labels: tuple[str, ...]
    lam: NDArray[np.float64]
    constraint_violation: NDArray[np.float64]
    constraint_drift: NDArray[np.float64]
    passive_residual: NDArray[np.float64]
    body_names: tuple[str, ...]
    body_pos: NDArray[np.float64]
    body_quat: NDArray[np.float64]
    metadata: Mapping[str, str] = field(default_factory=dict, hash=False)

    def task(self, name: str) -> TaskRecord:
        """The record of the task called ``name``.

        Raises:
            UnknownNameError: No such task; the message lists the tasks.
        """
        for record in self.tasks:
            if record.name == name:
                return record
        raise UnknownNameError("task", name, [r.name for r in self.tasks])

    def write(self, outdir: str | Path, prefix: str) -> tuple[Path, ...]:
        """Write the results as OpenSim storage files (SI units, angles in radians).

        Files ``<outdir>/<prefix>_<part>.sto``: ``q`` (positions), ``u`` (velocities),
        ``dudt`` (accelerations), ``tasks`` (per task x, x_d, v, v_d, commanded and
        produced acceleration, error, task force), ``forces`` (τ, its task, null-space and
        selection parts, per-task contributions, τ_c), ``constraints`` (λ, violation,
        drift, passive residual) and ``body_kinematics`` (body positions and quaternions).

        Args:
            outdir: Output folder (created).
            prefix: File name prefix.

        Returns:
            The paths written.
        """
        outdir = Path(outdir)
        index = pd.Index(self.time, name="time")

        def frame(columns: dict[str, NDArray[np.float64]]) -> pd.DataFrame:
            return pd.DataFrame(columns, index=index)

        def matrix(prefix_: str, labels: Sequence[str], values: NDArray[np.float64]):
            return {f"{prefix_}{label}": values[:, i] for i, label in enumerate(labels)}

        task_cols: dict[str, NDArray[np.float64]] = {}
        force_cols = {
            **matrix("tau_", self.dof_labels, self.tau),
            **matrix("tau_tasks_", self.dof_labels, self.tau_tasks),
            **matrix("tau_null_", self.dof_labels, self.tau_null),
            **matrix("tau_selection_", self.dof_labels, self.tau_selection),
            **matrix("tau_c_", self.dof_labels, self.tau_c),
        }
        for rec in self.tasks:
            goal_labels = [str(i) for i in range(rec.x.shape[1])]
            axis_labels = [str(a) for a in rec.axes]
            task_cols.update(matrix(f"{rec.name}_x_", goal_labels, rec.x))
            task_cols.update(matrix(f"{rec.name}_xd_", goal_labels, rec.x_desired))
            for part in ("v", "v_desired", "a_command", "a", "error", "f"):
                task_cols.update(matrix(f"{rec.name}_{part}_", axis_labels, getattr(rec, part)))
            force_cols.update(matrix(f"tau_task_{rec.name}_", self.dof_labels, rec.tau))
        constraint_cols = {
            **matrix("lambda_", self.constraint_labels, self.lam),
            "constraint_violation": self.constraint_violation,
            "constraint_drift": self.constraint_drift,
            "passive_residual": self.passive_residual,
        }
        body_cols: dict[str, NDArray[np.float64]] = {}
        for b, body in enumerate(self.body_names):
            body_cols.update(matrix(f"{body}_", ("x", "y", "z"), self.body_pos[:, b]))
            body_cols.update(matrix(f"{body}_", ("qw", "qx", "qy", "qz"), self.body_quat[:, b]))
        parts = {
            "q": matrix("", self.qpos_labels, self.q),
            "u": matrix("", self.dof_labels, self.u),
            "dudt": matrix("", self.dof_labels, self.udot),
            "tasks": task_cols,
            "forces": force_cols,
            "constraints": constraint_cols,
            "body_kinematics": body_cols,
        }
        written = []
        for part, columns in parts.items():
            path = outdir / f"{prefix}_{part}.sto"
            write_storage(path, frame(columns), name=f"{prefix}_{part}", metadata=self.metadata)
            written.append(path)
        return tuple(written)


def _selected(value: NDArray[np.float64] | None, task: Task) -> NDArray[np.float64]:
    if value is None:
        return np.zeros(task.dim)
    return np.asarray(value, dtype=np.float64).reshape(-1)[list(task.axes)]


def simulate(
    plant: Plant,
    tasks: Sequence[TrackedTask],
    *,
    config: SimulationConfig,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
) -> SimulationResult:
    """Simulate the plant driven by the prioritized task-space controller.

    The step is described in :mod:`tsmc.pipelines.simulate`. The initial state is first
    projected onto the constraint manifold (assembly).

    Args:
        plant: The plant (its ``data`` is overwritten).
        tasks: Tasks with goals and gains, highest priority first, one priority level
            each; a goal may also return a tuple ``(x, v, a)``
            (:class:`~tsmc.control.goals.FunctionGoal`).
        config: Settings.
        q0: ``(nq,)`` initial positions; the plant's current ``qpos`` by default.
        qd0: ``(nv,)`` initial velocities; the plant's current ``qvel`` by default.

    Returns:
        The sampled motion, forces and constraint measurements.

    Raises:
        InputError: Bad initial state or selection.
        SolverError: The state cannot be projected onto the constraints.
    """
    model = plant.model
    nq, nv = plant.nq, plant.nv
    q = np.array(plant.q if q0 is None else q0, dtype=np.float64)
    v = np.array(plant.qd if qd0 is None else qd0, dtype=np.float64)
    if q.shape != (nq,) or v.shape != (nv,):
        raise InputError(f"initial state must have shapes ({nq},) and ({nv},)")
    selection = None
    if config.selection is not None:
        selection = np.asarray(config.selection, dtype=bool)
        if selection.shape != (nv,):
            raise InputError(f"selection must have one entry per DoF ({nv}), got {selection.shape}")
    h = config.timestep
    steps = max(1, int(round(config.duration / h)))
    T = steps + 1
    c_model = ConstraintModel.parse(config.constraint_model)
    q, v, drift0, violation0 = project_state(
        plant, q, v, tolerance=config.projection_tolerance,
        velocity_tolerance=config.projection_tolerance / h,
        max_iterations=config.max_projection_iterations)
    nc = plant.nc
    nb = model.nbody - 1
    qpos_labels, dof_labels = coordinate_labels(model), velocity_labels(model)

    def zeros(*shape: int) -> NDArray[np.float64]:
        return np.zeros((T, *shape))

    rec = {
        k: zeros(nv)
        for k in ("tau", "tau_tasks", "tau_null", "tau_selection", "tau_c", "u", "udot")
    }
    rec_q, rec_lam = zeros(nq), zeros(nc)
    violation, drift, passive = zeros(), zeros(), zeros()
    body_pos, body_quat = zeros(nb, 3), zeros(nb, 4)
    per_task = [
        {
            "x": zeros(tt.task.goal_size),
            "x_desired": zeros(tt.task.goal_size),
            **{k: zeros(tt.task.dim) for k in ("v", "v_desired", "a_command", "a", "error", "f")},
            "tau": zeros(nv),
        }
        for tt in tasks
    ]
    violation[0], drift[0] = violation0, drift0
    tracked = [dataclasses.replace(tt, goal=FunctionGoal(tt.goal, tt.task)) for tt in tasks]
    levels = [LevelRows(plant, [tt]) for tt in tracked]

    loop = StepLoop(plant, np.arange(T) * h, q, v, durations=np.full(steps, h),
                    tolerance=config.projection_tolerance,
                    max_iterations=config.max_projection_iterations)
    for step in loop:
        k = step.k
        goals = [tt.goal(step.t) for tt in tracked]
        control = control_step(plant, levels, c_model, step.t, selection=selection,
                               tau0=config.tau0, rtol=config.rtol)
        result: ControllerResult = control.result
        if c_model is ConstraintModel.A:
            qdd = control.projection.accelerations(result.tau)
        else:
            qdd = hard_accelerations(plant, result.tau)

        rec_q[k], rec["u"][k], rec["udot"][k] = step.q, step.v, qdd
        rec["tau"][k], rec["tau_c"][k] = result.tau, result.tau_c
        rec["tau_tasks"][k], rec["tau_null"][k] = result.tau_tasks, result.tau_null
        rec["tau_selection"][k] = result.tau_selection
        if c_model is not ConstraintModel.NONE:  # 'none' has no multipliers: zeros
            rec_lam[k] = result.lam
        passive[k] = result.passive_residual
        body_pos[k] = plant.data.xpos[1:]
        body_quat[k] = plant.data.xquat[1:]
        for store, tt, goal, term, force in zip(
            per_task, tasks, goals, control.terms, result.tasks, strict=True
        ):
            task = tt.task
            store["x"][k] = task.value(plant)
            store["x_desired"][k] = np.asarray(goal.x, dtype=np.float64).reshape(-1)
            store["v"][k] = task.velocity(plant)
            store["v_desired"][k] = _selected(goal.v, task)
            store["a_command"][k] = term.acceleration
            store["a"][k] = task.jacobian(plant) @ qdd - task.bias(plant)
            store["error"][k] = task.error(plant, goal.x)
            store["f"][k] = force.f
            store["tau"][k] = force.tau
        if not step.last:
            step.drive(result.tau, a0=qdd)
    drift[1:], violation[1:] = loop.drift[1:], loop.violation[1:]

    body_names = tuple(
        name or f"body{b}"
        for b, name in enumerate(object_names(model, mujoco.mjtObj.mjOBJ_BODY))
        if b > 0
    )
    task_records = tuple(
        TaskRecord(name=tt.task.name, axes=tuple(tt.task.axes), **store)
        for tt, store in zip(tasks, per_task, strict=True)
    )
    metadata = {
        "constraint_model": c_model.value,
        "timestep": repr(h),
        "integrator": "rk4_hard_constraints_projected",
        "tau0": config.tau0,
        "selection": "all" if selection is None else "".join("1" if s else "0" for s in selection),
    }
    return SimulationResult(
        time=np.arange(T) * h,
        qpos_labels=qpos_labels,
        dof_labels=dof_labels,
        q=rec_q,
        u=rec["u"],
        udot=rec["udot"],
        tasks=task_records,
        tau=rec["tau"],
        tau_tasks=rec["tau_tasks"],
        tau_null=rec["tau_null"],
        tau_selection=rec["tau_selection"],
        tau_c=rec["tau_c"],
        constraint_labels=tuple(plant.constraint_labels),
        lam=rec_lam,
        constraint_violation=violation,
        constraint_drift=drift,
        passive_residual=passive,
        body_names=body_names,
        body_pos=body_pos,
        body_quat=body_quat,
        metadata=MappingProxyType(metadata),
    )
