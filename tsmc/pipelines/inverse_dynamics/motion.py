"""A motion's generalized forces by inverse dynamics, as OpenSim's ``InverseDynamicsTool``
computes them.

**Coordinates.** The OpenSim coordinates of a model are its joints that no joint equality
sets (a converted model's derived joints, e.g. the knee translations of a CustomJoint, are
set by :class:`~tsmc.model.coupling.Coupling`), in OpenSim's multibody-tree order for an
``.osim`` model (its ``Coordinate`` elements in file order, which is that order for files
that list parent joints before their children) and in MuJoCo's joint order otherwise. A
coordinate the motion lacks keeps its default value.

**Kinematics.** The motion's columns (radians and metres) are low-pass filtered as OpenSim
filters them (padded by half their length, :func:`~tsmc.io.filters.lowpass_iir_padded`),
then splined by an interpolating quintic spline over the padded samples
(:class:`~tsmc.geometry.quintic.QuinticSpline`): q, q̇ and q̈ of each coordinate at
every sample time of the window are the spline's value and derivatives.

**Dynamics.** At each frame the dependent joints follow from the coordinates,
q̇ = G q̇_c with G = ∂q/∂q_c (:meth:`Coupling.matrix`), the dependent accelerations from
the equalities differentiated twice (:meth:`Coupling.accelerations`, which meets the
equality rows J_c q̈ = b of :attr:`tsmc.plant.Plant.b`), all frames at once, and the
coordinates' generalized forces are

    τ_c = Gᵀ (M q̈ + f − τ_e),

with f the bias forces (gravity, Coriolis and passive forces, Eq. 8) and τ_e the external
loads' generalized force (:class:`~tsmc.plant.loads.AppliedLoads`). The derived joints move
with their coordinate as inside an OpenSim CustomJoint, so Gᵀ gives the force along the
coordinate's mobility, which is what OpenSim reports (it ignores constraint forces).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.geometry.quintic import QuinticSpline
from tsmc.io.filters import lowpass_iir_padded
from tsmc.io.plausibility import check_coordinate_ranges, check_values
from tsmc.io.storage import read_storage, storage_column_kind, storage_column_name
from tsmc.model.coordinates import HINGE, SLIDE, rotational_coordinates
from tsmc.model.coupling import Coupling, default_qpos
from tsmc.model.keys import DEPENDENT_TEXT, custom_text
from tsmc.model.loading import OSIM_SUFFIX
from tsmc.plant import Plant
from tsmc.plant.loads import AppliedLoads
from tsmc.plant.mujoco_compat import object_names

__all__ = ["CoordinateMotion", "MotionDynamics", "model_coordinates", "read_motion"]

_COORDINATE = re.compile(r"<Coordinate\s+name\s*=\s*[\"']([^\"']+)")
"""An ``.osim`` file's coordinates, in file order (within their joints, joints in order)."""
_TIME_SLACK = 1e-6
"""[s] a sample this close outside the window counts as inside (rounded time stamps)."""


def model_coordinates(model: mujoco.MjModel, source: str | Path | None = None
                      ) -> tuple[str, ...]:
    """The model's OpenSim coordinates in output order (module docstring); ``source`` the
    ``.osim`` file the model was converted from, for OpenSim's order.

    Raises:
        InputError: A ball or free joint (not an OpenSim coordinate).
    """
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    dependent = set(custom_text(model, DEPENDENT_TEXT).split())
    dependent |= {joints[model.dof_jntid[d]] for d in range(model.nv)} - {
        joints[model.dof_jntid[d]] for d in Coupling(model).independent}
    names = []
    for j, name in enumerate(joints):
        if name in dependent:
            continue
        if int(model.jnt_type[j]) not in (HINGE, SLIDE):
            raise InputError(f"joint '{name}' is a ball or free joint; inverse dynamics needs "
                             "one hinge or slide joint per coordinate (as tsmc convert makes "
                             "them)")
        names.append(name)
    if source is not None and Path(source).suffix.lower() == OSIM_SUFFIX:
        text = Path(source).read_text(encoding="utf-8", errors="replace")
        order = {n: i for i, n in enumerate(_COORDINATE.findall(text))}
        names.sort(key=lambda n: order.get(n, len(order)))
    return tuple(names)


@dataclass(frozen=True, eq=False)
class CoordinateMotion:
    """A motion's coordinates, filtered and splined, at its frames.

    Attributes:
        names: ``(n,)`` the coordinates (:func:`model_coordinates`).
        rotational: ``(n,)`` whether each is rotational (OpenSim's motion type).
        times: ``(F,)`` the motion's sample times in the window [s].
        q, qd, qdd: ``(F, n)`` coordinates [rad, m], speeds and accelerations at them.
        filter_hz: The low-pass cutoff [Hz] (``None``: not filtered).
        source: The motion file.
    """

    names: tuple[str, ...]
    rotational: tuple[bool, ...]
    times: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    filter_hz: float | None
    source: Path


def read_motion(path: str | Path, model: mujoco.MjModel, names: tuple[str, ...], *,
                filter_hz: float | None, t0: float | None = None,
                t1: float | None = None) -> CoordinateMotion:
    """Read, filter and spline a coordinates file (module docstring).

    Args:
        path: ``.mot``/``.sto`` coordinates (degrees or radians as its header says).
        model: The model.
        names: The coordinates (:func:`model_coordinates`).
        filter_hz: Low-pass cutoff [Hz], ``None``: not filtered.
        t0, t1: The window [s] (``None``: the motion's first or last time).

    Raises:
        FileFormatError: A malformed file, or a NaN, implausible or far out-of-range
            coordinate (:mod:`tsmc.io.plausibility`).
        UnknownNameError, InputError: No coordinate column, times not increasing, a
            window with no sample or a cutoff the samples cannot take.
    """
    path = Path(path)
    rotational = set(rotational_coordinates(model))
    data, header = read_storage(path, rotational=lambda c: storage_column_name(c) in rotational)
    columns = {storage_column_name(c): i for i, c in enumerate(data.columns)
               if storage_column_kind(c) in ("", "value")}
    if not set(columns) & set(names):
        raise InputError(f"{path}: no column names a coordinate of the model; coordinates: "
                         + ", ".join(names[:12]) + (", …" if len(names) > 12 else ""))
    times = data.index.to_numpy(dtype=np.float64)
    if times.size < 2 or np.any(np.diff(times) <= 0.0):
        raise InputError(f"{path}: a motion needs 2 or more strictly increasing times")
    given = [n for n in names if n in columns]
    picked = [columns[n] for n in given]
    table = data.to_numpy(dtype=np.float64)
    chosen = table[:, picked]
    first_line = header.first_data_line or None
    check_values(path, chosen, [str(data.columns[k]) for k in picked], first_line,
                 gaps="a motion has no gaps (fill them first)", columns=picked)
    check_coordinate_ranges(path, model, chosen, given, picked, first_line)
    default = default_qpos(model)
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    values = np.column_stack([
        table[:, columns[n]] if n in columns
        else np.full(times.size, default[model.jnt_qposadr[joints.index(n)]])
        for n in names])
    if filter_hz is None:
        spline = QuinticSpline(times, values)
    else:
        spline = QuinticSpline(*lowpass_iir_padded(times, values, filter_hz))
    first = times[0] if t0 is None else max(t0, times[0])
    last = times[-1] if t1 is None else min(t1, times[-1])
    frames = times[(times >= first - _TIME_SLACK) & (times <= last + _TIME_SLACK)]
    if frames.size == 0:
        raise InputError(f"{path}: no sample in the window {first:.6g}..{last:.6g} s "
                         f"(the motion covers {times[0]:.6g}..{times[-1]:.6g} s)")
    q, qd, qdd = spline(frames)
    return CoordinateMotion(names, tuple(n in rotational for n in names), frames, q, qd, qdd,
                            filter_hz, path)


class MotionDynamics:
    """The plant at each frame of a motion and the coordinates' generalized forces there
    (module docstring).

    Args:
        plant: The model's plant (its state is overwritten).
        motion: The motion, its coordinates the model's.
        loads: The external loads, or ``None``.

    Attributes:
        G: ``(nv, n)`` ∂q̇/∂q̇_c at the last frame :meth:`at` or :meth:`forces` set, columns in
            ``motion.names`` order.
        wrenches: The external loads at that frame, ground-frame ``(body, force [N],
            torque [N m], point [m])`` each (:meth:`AppliedLoads.wrenches`).

    Raises:
        InputError: The loads do not cover the motion's frames, or the model has closed
            loops (connect or weld equalities).
    """

    def __init__(self, plant: Plant, motion: CoordinateMotion,
                 loads: AppliedLoads | None) -> None:
        model = plant.model
        if loads is not None:
            loads.check_time_range(float(motion.times[0]), float(motion.times[-1]))
        self.plant, self.motion, self.loads = plant, motion, loads
        self._coupling = Coupling(model)
        joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
        ids = [joints.index(n) for n in motion.names]
        self._qpos = np.array([model.jnt_qposadr[j] for j in ids], dtype=np.int64)
        self._dofs = np.array([model.jnt_dofadr[j] for j in ids], dtype=np.int64)
        ind = self._coupling.independent
        where = {int(d): i for i, d in enumerate(ind)}
        self._columns = np.array([where[int(d)] for d in self._dofs], dtype=np.int64)
        self._scale = self._coupling.scale[self._columns]
        dependent = model.nv - ind.size
        plant.set_state(default_qpos(model), np.zeros(model.nv))
        if plant.nc != dependent:
            raise InputError("inverse dynamics supports joint equalities (derived joints and "
                             f"coordinate couplers) only; the model has {plant.nc} constraint "
                             f"rows for {dependent} dependent joints (closed loops)")
        poses = np.tile(default_qpos(model), (motion.times.size, 1))
        poses[:, self._qpos] = self._scale * motion.q
        self._poses = self._coupling.complete(poses)  # (F, nq), every frame at once
        self._G = self._coupling.matrix(self._poses)[:, :, self._columns]  # (F, nv, n)
        self._qvel = np.einsum("fvn,fn->fv", self._G, motion.qd)
        qacc = np.zeros((motion.times.size, model.nv))
        qacc[:, self._dofs] = self._scale * motion.qdd
        self._qacc = self._coupling.accelerations(self._poses, self._qvel, qacc)
        self._samples = None if loads is None else loads.samples(motion.times)
        self.G = np.zeros((model.nv, len(motion.names)))
        self.wrenches: list = []

    def at(self, k: int) -> NDArray[np.float64]:
        """``(n,)`` τ_c [N m, N] at frame k; the plant is left at the frame's state."""
        plant = self._write(k)
        plant.update()
        return self._coordinate_forces(k, plant.M @ self._qacc[k] + plant.f)

    def forces(self) -> NDArray[np.float64]:
        """``(F, n)`` τ_c [N m, N] at every frame, as :meth:`at` but with only the kinematics
        of each frame (:meth:`Plant.update_kinematics`, M q̈ + f by
        :meth:`Plant.inverse_dynamics`); the plant is left at the last frame's kinematics."""
        out = np.empty((self.motion.times.size, len(self.motion.names)))
        for k in range(out.shape[0]):
            plant = self._write(k)
            plant.update_kinematics()
            out[k] = self._coordinate_forces(k, plant.inverse_dynamics(self._qacc[k]))
        return out

    def _write(self, k: int) -> Plant:
        """The plant with frame k's q and q̇ written to its data (the motion's frames are
        finite: not re-checked)."""
        data = self.plant.data
        data.qpos[:] = self._poses[k]
        data.qvel[:] = self._qvel[k]
        return self.plant

    def _coordinate_forces(self, k: int, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gᵀ (τ − τ_e) at frame k from τ = M q̈ + f; sets :attr:`G` and :attr:`wrenches`."""
        plant = self.plant
        self.wrenches = [] if self.loads is None else self.loads.wrenches(
            plant, float(self.motion.times[k]), sampled=self._samples[k])
        for body, force, torque, point in self.wrenches:
            tau -= plant.wrench_to_generalized(body, force=force, torque=torque, point=point)
        self.G = self._G[k]
        return self.G.T @ tau
