"""Divergence guards of the simulation loops: stop at the first non-finite or runaway state.

A loop calls :func:`check_state` at every control time and :func:`check_errors` on the
tracking errors it computes; both raise :class:`~tsmc.errors.DivergenceError` naming the
time, the coordinate or task, the value and the likely cause. The limits are far beyond
anything a tracked human motion reaches, so they only catch runs that have already failed:

* :data:`SPEED_LIMIT`: 1,000 rad/s or m/s on any DoF (the fastest human joint motions,
  e.g. the shoulder's internal rotation in throwing, stay below 150 rad/s);
* :data:`ERROR_LIMITS`: a task error of 1 m on a position, or 2π rad on an angle (an angle
  error beyond a full turn is no longer a tracking error).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import DivergenceError

SPEED_LIMIT = 1e3
ERROR_LIMITS = {"m": 1.0, "rad": 2.0 * math.pi}

__all__ = ["ERROR_LIMITS", "SPEED_LIMIT", "check_coordinate_errors", "check_errors",
           "check_forces", "check_state", "dof_name"]


def dof_name(model: mujoco.MjModel, dof: int) -> str:
    """The name of the joint of DoF ``dof`` (with the DoF's index within a multi-DoF joint)."""
    joint = int(model.dof_jntid[dof])
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint) or f"joint {joint}"
    first = int(model.jnt_dofadr[joint])
    width = int(np.sum(model.dof_jntid == joint))
    return name if width == 1 else f"{name}[{dof - first}]"


def _coordinate_name(model: mujoco.MjModel, index: int) -> str:
    joint = int(np.searchsorted(model.jnt_qposadr, index, side="right") - 1)
    joint = max(joint, 0)
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint) or f"joint {joint}"
    width = (model.jnt_qposadr[joint + 1] if joint + 1 < model.njnt else model.nq) \
        - model.jnt_qposadr[joint]
    return name if width == 1 else f"{name}[{index - model.jnt_qposadr[joint]}]"


def check_state(model: mujoco.MjModel, t: float, q: NDArray[np.float64],
                v: NDArray[np.float64], *, cause: str = "gains too high for the time step "
                "(--kp/--kd) or a goal that jumps?") -> None:
    """Raise when (q, q̇) at ``t`` is not finite or a DoF moves faster than :data:`SPEED_LIMIT`.

    Args:
        model: The plant's model (for the names).
        t: Time [s].
        q: ``(nq,)`` positions.
        v: ``(nv,)`` velocities [rad/s, m/s].
        cause: The likely cause the message gives.

    Raises:
        DivergenceError: The first offending coordinate, its value and ``cause``.
    """
    bad_q = np.flatnonzero(~np.isfinite(q))
    if bad_q.size:
        raise DivergenceError(
            f"coordinate '{_coordinate_name(model, int(bad_q[0]))}' is {q[bad_q[0]]}: {cause}",
            t=t)
    with np.errstate(invalid="ignore"):
        bad_v = np.flatnonzero(~(np.abs(v) <= SPEED_LIMIT))
    if bad_v.size:
        dof = int(bad_v[np.argmax(np.nan_to_num(np.abs(v[bad_v]), nan=np.inf))])
        raise DivergenceError(
            f"coordinate '{dof_name(model, dof)}' speed {v[dof]:.3g} (limit {SPEED_LIMIT:g} "
            f"rad/s or m/s): {cause}", t=t)


def check_errors(t: float, errors: NDArray[np.float64],
                 parts: Sequence[tuple[str, str, Sequence[int]]], *,
                 cause: str = "goal unreachable?") -> None:
    """Raise when a task part's error norm at ``t`` is not finite or exceeds its limit.

    Args:
        t: Time [s].
        errors: The stacked task errors (the columns of ``parts``).
        parts: ``(name, unit, columns)`` per task part
            (:func:`~tsmc.control.levels.error_layout`).
        cause: The likely cause the message gives.

    Raises:
        DivergenceError: The first part beyond :data:`ERROR_LIMITS`, with its error.
    """
    by_unit: dict[str, list[int]] = {}
    for _, unit, columns in parts:
        if unit in ERROR_LIMITS:
            by_unit.setdefault(unit, []).extend(columns)
    with np.errstate(over="ignore", invalid="ignore"):
        # every part of a unit is within the limit when all its columns together are
        if all(float(np.sum(np.square(errors[columns]))) <= 0.99 * ERROR_LIMITS[unit] ** 2
               for unit, columns in by_unit.items()):
            return
    for name, unit, columns in parts:
        limit = ERROR_LIMITS.get(unit)
        if limit is None or not len(columns):
            continue
        with np.errstate(over="ignore", invalid="ignore"):
            norm = float(np.sqrt(np.sum(np.square(errors[list(columns)]))))
        if not norm <= limit:
            shown = name if ":" in name or "/" not in name else name.split("/")[0]
            raise DivergenceError(
                f"task '{shown}' error {norm:.3g} {unit} (limit {limit:.3g} {unit}): {cause}",
                t=t)


def check_forces(model: mujoco.MjModel, t: float, forces: NDArray[np.float64], what: str, *,
                 cause: str = "gains too high (--kp/--kd) or a goal that jumps?") -> None:
    """Raise when the ``(nv,)`` generalized ``forces`` (or accelerations) named ``what``
    are not finite at ``t``.

    Raises:
        DivergenceError: The first non-finite DoF and ``cause``.
    """
    bad = np.flatnonzero(~np.isfinite(forces))
    if bad.size:
        raise DivergenceError(
            f"{what} on '{dof_name(model, int(bad[0]))}' is {forces[bad[0]]}: {cause}", t=t)


def check_coordinate_errors(model: mujoco.MjModel, t: float, errors: NDArray[np.float64],
                            dofs: NDArray[np.int64], *, cause: str = "goal unreachable?"
                            ) -> None:
    """:func:`check_errors` for ``(n,)`` errors of the scalar coordinates of DoFs ``dofs``
    (the unit of a slide's is metres, else radians).

    Raises:
        DivergenceError: The first coordinate error beyond :data:`ERROR_LIMITS`.
    """
    slide = int(mujoco.mjtJoint.mjJNT_SLIDE)
    parts = [(dof_name(model, int(d)), "m" if int(model.jnt_type[model.dof_jntid[d]]) == slide
              else "rad", (i,)) for i, d in enumerate(dofs)]
    check_errors(t, errors, parts, cause=cause)
