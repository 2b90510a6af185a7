"""OpenSim's static optimisation, frame by frame: the problem at each frame and its solve.

At each frame of the motion (:class:`~tsmc.pipelines.inverse_dynamics.motion.MotionDynamics`
gives the plant's state and the coordinates' generalized forces τ_c) the controls
x = [a; u] of the m muscles and k actuators of the actuator set solve

    minimise    Σ xᵢ²                                 (OpenSim's Σ xᵢᵖ, p = 2)
    subject to  Gᵀ (R F_cap a + B diag(F_opt) u) = τ_c    (one row per coordinate)
                min_control ≤ x ≤ max_control

with R = −(∂L/∂q)ᵀ the muscles' moment arms, G = ∂q/∂q_c and B the generalized force of
each actuator at unit force: a unit column on a coordinate actuator's DoF, Jᵀ d for a
point actuator along d at its point, J_ωᵀ e for a torque actuator about e (against the
ground). The acceleration constraints of OpenSim (forward dynamics with the controls
equal to the splined accelerations) are these rows multiplied by M⁻¹, the same feasible
set.

The muscle force per unit activation F_cap is OpenSim's
``calcInextensibleTendonActiveFiberForce`` at a = 1 with ``use_muscle_physiology``: the
active fibre force along a rigid tendon, F0 f_L(l̃) f_V(ṽ) cos α, with the fibre length
and velocity from the path alone (each muscle class's rigid-tendon state,
``ignore_tendon_compliance``); without it, F0. Passive fibre forces are not applied, as in
OpenSim's static optimisation. The problem is solved by Newton's method on its dual
(:func:`~tsmc.solvers.dual_newton.solve_dual_newton`), warm-started from the previous
frame's multipliers, with each row scaled by its largest coefficient.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.setups import ActuatorSpec
from tsmc.muscles.muscle_set import MUSCLE_TYPES, MuscleSet, model_class
from tsmc.pipelines.inverse_dynamics.motion import MotionDynamics
from tsmc.plant import Plant, mujoco_compat
from tsmc.plant.mujoco_compat import object_names
from tsmc.solvers.dual_newton import solve_dual_newton

__all__ = ["FrameProblems", "FrameSolutions", "actuator_columns", "build_frames",
           "check_actuators", "muscle_capacity", "rigid_tendon", "solve_frames"]

_RIGID_FLAG = "ignore_tendon_compliance"
_TOLERANCE = 1e-9
"""Largest residual of a scaled equilibrium row accepted [1]."""
_MAX_STEPS = 100
_UNBOUNDED = 1e6
"""|control| standing for an infinite control bound (1e6 × F_opt, out of any reach)."""


@dataclass(frozen=True)
class FrameSolutions:
    """The solutions at every frame.

    Attributes:
        controls: ``(F, m + k)`` x: muscle activations, then actuator controls.
        forces: ``(F, m + k)`` muscle forces a F_cap [N] and actuator forces u F_opt
            [N or N m].
        residual: ``(F,)`` max |Gᵀ(…) − τ_c| [N m or N] of each frame.
        converged: ``(F,)`` whether each frame's solve met its rows.
        iterations: ``(F,)`` Newton steps.
    """

    controls: NDArray[np.float64]
    forces: NDArray[np.float64]
    residual: NDArray[np.float64]
    converged: NDArray[np.bool_]
    iterations: NDArray[np.int64]


def rigid_tendon(muscles: MuscleSet) -> MuscleSet:
    """The same muscles with rigid tendons (``ignore_tendon_compliance`` set).

    Raises:
        InputError: A muscle class without a rigid-tendon form (its name listed).
    """
    rows = []
    for name, (code, row) in zip(muscles.names, muscles.rows(), strict=True):
        parameters = getattr(model_class(code), "PARAMETERS", None)
        if parameters is None or _RIGID_FLAG not in parameters:
            raise InputError(f"muscle '{name}' ({MUSCLE_TYPES[code]}) has no "
                             "rigid-tendon form for the muscle physiology; valid: "
                             "--no-muscle-physiology, or Thelen2003, Millard2012 or "
                             "DeGrooteFregly2016 muscles")
        row = row.copy()
        row[parameters.index(_RIGID_FLAG)] = 1.0
        rows.append(row)
    return MuscleSet.from_rows(muscles.names, muscles.types, rows)


def muscle_capacity(muscles: MuscleSet, length: NDArray[np.float64],
                    speed: NDArray[np.float64], *, physiology: bool) -> NDArray[np.float64]:
    """``(F, m)`` F_cap [N] at path lengths [m] and lengthening speeds [m/s] ``(F, m)``
    (module docstring); ``muscles`` with rigid tendons (:func:`rigid_tendon`) when
    ``physiology``."""
    f0 = muscles.parameter("max_isometric_force")
    if not physiology:
        return np.broadcast_to(f0, length.shape).copy()
    state = muscles.equilibrium(length, speed, np.ones_like(length))
    return np.nan_to_num(state.active_fiber_force * np.cos(state.pennation_angle))


def actuator_columns(plant: Plant, specs: Sequence[ActuatorSpec]) -> NDArray[np.float64]:
    """``(nv, k)`` B diag(F_opt) at the plant's state (module docstring)."""
    model, data = plant.model, plant.data
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    out = np.zeros((plant.nv, len(specs)))
    jac_p, jac_r = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for j, spec in enumerate(specs):
        if spec.kind == "coordinate":
            out[model.jnt_dofadr[joints.index(spec.target)], j] = spec.optimal_force
            continue
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.target)
        frame = data.xmat[body].reshape(3, 3)
        if spec.kind == "point":
            point = np.asarray(spec.point, dtype=np.float64)
            world = point if spec.point_is_global else data.xpos[body] + frame @ point
            direction = np.asarray(spec.direction, dtype=np.float64)
            direction = direction if spec.force_is_global else frame @ direction
            mujoco.mj_jac(model, data, jac_p, None, world, body)
            out[:, j] = jac_p.T @ direction / np.linalg.norm(direction)
        else:
            axis = np.asarray(spec.axis, dtype=np.float64)
            axis = axis if spec.torque_is_global else frame @ axis
            mujoco.mj_jac(model, data, None, jac_r, data.xpos[body], body)
            out[:, j] = jac_r.T @ axis / np.linalg.norm(axis)
        out[:, j] *= spec.optimal_force
    return out


def check_actuators(model: mujoco.MjModel, specs: Sequence[ActuatorSpec], where: str) -> None:
    """Raise unless every actuator's coordinate or body is in the model and every point
    or torque actuator acts against the ground.

    Raises:
        UnknownNameError: A coordinate or body the model lacks (listing the valid ones).
        InputError: A torque actuator between two bodies.
    """
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    bodies = object_names(model, mujoco.mjtObj.mjOBJ_BODY)
    for spec in specs:
        at = f"{where}, actuator '{spec.name}'"
        if spec.kind == "coordinate" and spec.target not in joints:
            raise UnknownNameError("coordinate", spec.target, joints, where=at)
        if spec.kind != "coordinate" and spec.target not in bodies:
            raise UnknownNameError("body", spec.target, bodies[1:], where=at)
        if spec.body_b is not None and spec.body_b.lower() not in ("ground", "world"):
            raise InputError(f"{at}: torque actuators act against the ground here; "
                             f"bodyB '{spec.body_b}' is not supported")


@dataclass(frozen=True)
class FrameProblems:
    """The problem of every frame (module docstring), built, not solved.

    Attributes:
        A: ``(F, n, m + k)`` Gᵀ [R diag(F_cap), B diag(F_opt)] [N m or N per control].
        b: ``(F, n)`` τ_c [N m or N].
        capacity: ``(F, m)`` F_cap [N].
        optimal_force: ``(k,)`` F_opt of the actuators [N or N m].
        loads: ``(F, 9 e)`` each external force's ground-frame force [N], point [m] and
            torque [N m] (:attr:`MotionDynamics.wrenches`).
    """

    A: NDArray[np.float64]  # noqa: N815 - the matrix symbol
    b: NDArray[np.float64]
    capacity: NDArray[np.float64]
    optimal_force: NDArray[np.float64]
    loads: NDArray[np.float64]


def build_frames(dynamics: MotionDynamics, muscles: MuscleSet, ids: NDArray[np.int64],
                 specs: Sequence[ActuatorSpec], *, physiology: bool) -> FrameProblems:
    """The problem of the module docstring at every frame of ``dynamics``.

    Args:
        dynamics: The motion on the plant.
        muscles: The muscles (rigid tendons when ``physiology``), in ``ids`` order.
        ids: ``(m,)`` their muscle actuators in the model.
        specs: The k enabled actuators of the set.
        physiology: Whether F_cap has force–length–velocity (OpenSim's
            ``use_muscle_physiology``).
    """
    plant = dynamics.plant
    frames = dynamics.motion.times.size
    arms, taus, lengths, speeds, act_rows, loads = [], [], [], [], [], []
    for k in range(frames):
        taus.append(dynamics.at(k))
        G = dynamics.G  # noqa: N806
        moment = mujoco_compat.actuator_moment(plant.model, plant.data)[ids]
        arms.append(-(moment @ G).T)
        act_rows.append(G.T @ actuator_columns(plant, specs))
        lengths.append(plant.data.actuator_length[ids])
        speeds.append(plant.data.actuator_velocity[ids])
        loads.append(np.concatenate([np.concatenate([force, point, torque])
                                     for _, force, torque, point in dynamics.wrenches]
                                    or [np.zeros(0)]))
    capacity = muscle_capacity(muscles, np.array(lengths), np.array(speeds),
                               physiology=physiology)
    A = np.concatenate([np.array(arms) * capacity[:, None, :], np.array(act_rows)],  # noqa: N806
                       axis=2)
    return FrameProblems(A, np.array(taus), capacity,
                         np.array([s.optimal_force for s in specs], dtype=np.float64),
                         np.array(loads))


def solve_frames(problems: FrameProblems, *, lower: NDArray[np.float64],
                 upper: NDArray[np.float64]) -> FrameSolutions:
    """Solve every frame's problem, each from the previous frame's multipliers.

    Args:
        problems: From :func:`build_frames`.
        lower, upper: ``(m + k,)`` control bounds (infinite ones: ±:data:`_UNBOUNDED`).
    """
    frames, _, n = problems.A.shape
    controls = np.zeros((frames, n))
    residual, converged = np.zeros(frames), np.zeros(frames, dtype=bool)
    iterations = np.zeros(frames, dtype=np.int64)
    weights, multipliers = np.ones(n), None
    lower, upper = np.maximum(lower, -_UNBOUNDED), np.minimum(upper, _UNBOUNDED)
    for k in range(frames):
        A, b = problems.A[k], problems.b[k]  # noqa: N806
        row_max = np.abs(A).max(axis=1)
        row_scale = 1.0 / np.where(row_max > 0.0, row_max, 1.0)
        result = solve_dual_newton(A * row_scale[:, None], b * row_scale, weights, lower,
                                   upper, multipliers=multipliers, tolerance=_TOLERANCE,
                                   max_iter=_MAX_STEPS)
        if result.converged:
            multipliers = result.multipliers
        controls[k] = result.x
        residual[k] = float(np.abs(A @ result.x - b).max())
        converged[k], iterations[k] = result.converged, result.iterations
    scale = np.concatenate([problems.capacity, np.broadcast_to(
        problems.optimal_force, (frames, problems.optimal_force.size))], axis=1)
    return FrameSolutions(controls, controls * scale, residual, converged, iterations)
