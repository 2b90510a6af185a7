"""Average residuals: of the motion by inverse dynamics (before the COM adjustment, as
OpenSim's ``RRATool`` computes them) and of the tracked run.

Inverse dynamics: at each sample time of the motion in the window of the averages, the
tracked coordinates take the splined (filtered) values, speeds and accelerations, and the
generalized forces τ_c of those coordinates follow from
:class:`~tsmc.pipelines.inverse_dynamics.motion.MotionDynamics` (the dependent joints from
their couplings, the external loads applied). The actuator forces f meet them,
Gᵀ B f = τ_c (B at the state, :class:`~tsmc.pipelines.rra.dynamics.ActuatorMatrix`), with
the least stress Σ (f / F_opt)² when the rows do not fix f (exact when every coordinate is
tracked and actuated). The ground-frame averages are

    F̄ = Σ_point residuals d_j f̄_j,    M̄ = Σ_torque residuals e_j f̄_j,

with f̄_j the trapezoidal time average (:func:`~tsmc.pipelines.rra.adjustment.time_average`)
and d_j, e_j the actuators' ground directions and axes.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.model.coordinates import HINGE
from tsmc.pipelines.cmc.actuators import Actuators
from tsmc.pipelines.inverse_dynamics.motion import CoordinateMotion, MotionDynamics
from tsmc.pipelines.rra.adjustment import time_average
from tsmc.pipelines.rra.dynamics import ActuatorMatrix
from tsmc.pipelines.rra.problem import RraProblem
from tsmc.plant import Plant
from tsmc.plant.mujoco_compat import object_names

__all__ = ["ground_axes", "inverse_dynamics_forces", "wrench_averages"]


def ground_axes(acts: Actuators) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(k, 3)`` unit ground directions of the point residuals and ``(k, 3)`` unit ground
    axes of the torque residuals (zero rows for the other actuators).

    Raises:
        InputError: A residual whose direction or axis is not global.
    """
    forces, moments = np.zeros((acts.dofs.size, 3)), np.zeros((acts.dofs.size, 3))
    for j in np.flatnonzero(acts.residual):
        spec = acts.specs[j]
        point = spec.kind == "point"
        if not (spec.force_is_global if point else spec.torque_is_global):
            raise InputError(f"residual actuator '{spec.name}': the COM adjustment needs its "
                             f"{'direction' if point else 'axis'} in the ground frame")
        axis = np.asarray(spec.direction if point else spec.axis, dtype=np.float64)
        (forces if point else moments)[j] = axis / np.linalg.norm(axis)
    return forces, moments


def wrench_averages(acts: Actuators, t: NDArray[np.float64], force: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(F̄ (3,) [N], M̄ (3,) [N m])`` of ``(T, k)`` actuator forces at ``(T,)`` times."""
    mean = time_average(t, force)
    forces, moments = ground_axes(acts)
    return forces.T @ mean, moments.T @ mean


def inverse_dynamics_forces(problem: RraProblem, plant: Plant) -> NDArray[np.float64]:
    """``(F, k)`` actuator forces [N, N m] at :attr:`RraProblem.frames` (module docstring);
    the plant is left at the last frame."""
    cmc = problem.cmc
    model = plant.model
    acts = cmc.actuators
    scale = 1.0 / acts.optimal_force
    matrix = ActuatorMatrix(plant, acts)
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    names = tuple(joints[model.dof_jntid[d]] for d in problem.tracked)
    x, v, a = problem.spline(problem.frames)
    motion = CoordinateMotion(names, tuple(int(model.jnt_type[model.dof_jntid[d]]) == HINGE
                                           for d in problem.tracked),
                              problem.frames, x, v, a, problem.config.filter_hz, Path(""))
    dynamics = MotionDynamics(plant, motion, cmc.loads)
    out = np.zeros((problem.frames.size, acts.dofs.size))
    for k in range(problem.frames.size):
        tau = dynamics.at(k)
        rows = (dynamics.G.T @ matrix(plant)) * scale
        out[k] = scale * np.linalg.lstsq(rows, tau, rcond=None)[0]
    return out
