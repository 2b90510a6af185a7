"""An RRA run's inputs, read and checked: :class:`RraProblem` from :func:`prepare_rra`.

The motion, task set, external loads and actuator set are read as joint-space CMC reads
them (:func:`tsmc.pipelines.cmc.problem.prepare_cmc` under torque actuation, with the
control interval Δ): one coordinate task per tracked coordinate with its kp, kv and
weight, the RRA actuators as residuals on the root DoFs and coordinate actuators
elsewhere. The tracked coordinates are filtered as OpenSim's RRA filters them (padded,
then its FIR low-pass, :func:`tsmc.io.fir.lowpass_fir`) and splined (interpolating
quintic over the padded samples, :class:`~tsmc.geometry.quintic.QuinticSpline`); the
initial state is the spline's at t0, the dependent DoFs assembled on the constraints. As
OpenSim, the run ends at t1 − Δ, whose controls aim at t1. Each actuator's force bounds are
its control bounds times its optimal force, the control bounds those of the control
constraint set when it names the actuator, else the actuator's own
``min_control``/``max_control``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.geometry.quintic import QuinticSpline
from tsmc.io.fir import lowpass_fir
from tsmc.io.rra_setup import read_control_constraints
from tsmc.io.storage import read_storage, storage_column_kind, storage_column_name
from tsmc.model.coordinates import HINGE
from tsmc.pipelines.cmc.config import PROJECTION_TOLERANCE, CmcConfig
from tsmc.pipelines.cmc.problem import CmcProblem, prepare_cmc
from tsmc.pipelines.rra.config import RraConfig
from tsmc.plant import Plant
from tsmc.plant.mujoco_compat import object_names
from tsmc.plant.reduction import assemble_dependent

__all__ = ["RraProblem", "prepare_rra"]


@dataclass(frozen=True, eq=False)
class RraProblem:
    """A validated RRA run: built by :func:`prepare_rra`, run by
    :func:`tsmc.pipelines.rra.loop.simulate_rra`.

    Attributes:
        cmc: The goals, loads, actuators, DoFs, window and initial state.
        config: Settings.
        spline: The filtered tracked coordinates, one column per tracked DoF.
        tracked: ``(n,)`` DoF of each tracked coordinate; tracked_qpos: ``(n,)`` its
            position address.
        kp, kv: ``(n,)`` gains [1/s², 1/s]; weight: ``(n,)`` task weights [1].
        lower, upper: ``(k,)`` actuator force bounds [N or N m].
        frames: ``(F,)`` the motion's sample times in the window of the averages [s].
    """

    cmc: CmcProblem
    config: RraConfig
    spline: QuinticSpline
    tracked: NDArray[np.int64]
    tracked_qpos: NDArray[np.int64]
    kp: NDArray[np.float64]
    kv: NDArray[np.float64]
    weight: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    frames: NDArray[np.float64]


def _filtered_spline(motion: str | Path, plant: Plant, names: list[str],
                     cutoff_hz: float | None) -> tuple[NDArray[np.float64], QuinticSpline]:
    """``(times, spline)``: the motion's sample times and the spline of its ``names``
    columns (SI units), filtered by :func:`~tsmc.io.fir.lowpass_fir` when a cutoff is
    given."""
    model = plant.model
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    hinges = {n for j, n in enumerate(joints) if int(model.jnt_type[j]) == HINGE}
    data, _ = read_storage(motion, rotational=lambda c: storage_column_name(c) in hinges)
    columns = {storage_column_name(c): i for i, c in enumerate(data.columns)
               if storage_column_kind(c) in ("", "value")}
    times = data.index.to_numpy(dtype=np.float64)
    values = data.iloc[:, [columns[n] for n in names]].to_numpy(dtype=np.float64)
    if cutoff_hz is None:
        return times, QuinticSpline(times, values)
    padded_t, filtered = lowpass_fir(times, values, cutoff_hz, source=str(motion))
    return times, QuinticSpline(padded_t, filtered)


def check_body(model: mujoco.MjModel, body: str | None, *, where: str) -> None:
    """Raise :class:`UnknownNameError` (listing the bodies) unless ``body`` is a moving body
    of the model with mass (``None`` passes)."""
    if body is None:
        return
    bodies = object_names(model, mujoco.mjtObj.mjOBJ_BODY)[1:]
    if body not in bodies:
        raise UnknownNameError("body", body, bodies, where=where)
    if not model.body_mass[bodies.index(body) + 1] > 0.0:
        raise InputError(f"{where}: body '{body}' has no mass; valid: a body with mass")


def prepare_rra(motion: str | Path, plant: Plant, *, config: RraConfig,
                tasks: str | Path | None = None, external_loads: str | Path | None = None,
                actuators: str | Path | None = None, constraints: str | Path | None = None,
                com_body_source: str = "adjusted COM body") -> RraProblem:
    """Read and check every input of a run (nothing is simulated or written).

    Args:
        motion: Coordinates ``.mot``/``.sto``.
        plant: The model's plant (its state is overwritten).
        config: Settings.
        tasks: OpenSim CMC task set (which coordinates, kp, kv, weights).
        external_loads: OpenSim ExternalLoads XML.
        actuators: OpenSim actuator force set (residuals and coordinate actuators).
        constraints: OpenSim control constraint set (``ControlSet``).
        com_body_source: Where ``config.com_body`` came from, for the error message.

    Raises:
        UnknownNameError: ``config.com_body`` is not a body of the model (checked first)
            or a control constraint names no actuator.
        FileFormatError, InputError: A bad input (see ``prepare_cmc``), no actuator set,
            or a window of the averages outside the run's.
    """
    check_body(plant.model, config.com_body, where=com_body_source)
    if actuators is None:
        raise InputError("RRA needs an actuator set with point and torque residual "
                         "actuators (--actuators, or the setup's force_set_files)")
    cmc_config = CmcConfig(actuation="torque", t0=config.t0, t1=config.t1,
                           control_interval=config.time_window, steps_per_interval=1,
                           kinematics_lowpass_hz=None)
    cmc = prepare_cmc(motion, plant, config=cmc_config, tasks=tasks,
                      external_loads=external_loads, actuators=actuators)
    level = cmc.levels[0]
    tracked = np.array([tr.task.dof_adr for tr in level], dtype=np.int64)
    tracked_qpos = np.array([tr.task.qpos_adr for tr in level], dtype=np.int64)
    times, spline = _filtered_spline(motion, plant, [tr.task.joint for tr in level],
                                     config.filter_hz)
    q0, v0 = plant.model.qpos0.copy(), np.zeros(plant.nv)
    x, v, _ = spline(cmc.t0)
    q0[tracked_qpos], v0[tracked] = x, v
    q0, v0 = assemble_dependent(plant, q0, v0, cmc.dependent, cmc.independent,
                                tolerance=PROJECTION_TOLERANCE)
    if cmc.intervals < 2:
        raise InputError(f"the window {cmc.t0:.6g} s + {cmc.intervals} x "
                         f"{config.time_window:g} s is shorter than two time windows")
    cmc = dataclasses.replace(cmc, q0=q0, v0=v0, intervals=cmc.intervals - 1)
    kp = np.array([float(tr.kp) for tr in level])
    kv = np.array([float(tr.kd) for tr in level])
    weight = np.array([float(tr.weight) for tr in level])
    acts = cmc.actuators
    control_low = np.array([sp.min_control for sp in acts.specs])
    control_high = np.array([sp.max_control for sp in acts.specs])
    if constraints is not None:
        for bound in read_control_constraints(constraints):
            if bound.name not in acts.names:
                raise UnknownNameError("actuator", bound.name, acts.names,
                                       where=f"{constraints}")
            j = acts.names.index(bound.name)
            control_low[j], control_high[j] = bound.lower, bound.upper
    t_end = cmc.t0 + (cmc.intervals + 1) * config.time_window
    first = cmc.t0 if config.com_t0 is None else config.com_t0
    last = t_end if config.com_t1 is None else config.com_t1
    if not (cmc.t0 - 1e-9 <= first < last <= t_end + 1e-9):
        raise InputError(f"the window of the averages {first:.6g}..{last:.6g} s is empty or "
                         f"outside the run's {cmc.t0:.6g}..{t_end:.6g} s")
    frames = times[(times >= first - 1e-9) & (times <= last + 1e-9)]
    if frames.size < 2:
        raise InputError(f"{motion}: fewer than 2 samples in the window of the averages "
                         f"{first:.6g}..{last:.6g} s")
    return RraProblem(cmc, config, spline, tracked, tracked_qpos, kp, kv, weight,
                      control_low * acts.optimal_force, control_high * acts.optimal_force,
                      frames)
