"""External loads (OpenSim ``ExternalLoads``) applied to a plant as generalized forces.

Each enabled :class:`~tsmc.io.loads.ExternalForceSeries` names the body it acts on and the
frames its data are expressed in. At time t and the plant's state, with R_F the rotation
of the force frame, R_P and o_P those of the point frame (ground: identity and origin):

    F = R_F F_data,   M = R_F M_data,   p = o_P + R_P p_data        (ground frame)

and the generalized force is that of the wrench (F at p, plus the free moment M) on the
body, Jᵀ [M; F] with J the body's Jacobian at p (``mj_applyFT`` through
:meth:`tsmc.plant.Plant.wrench_to_generalized`). OpenSim's ``ground`` is MuJoCo's world
body. Data are interpolated linearly in time (:meth:`ExternalForceSeries.at`); filtering,
when wanted, is done when the file is read (``read_external_loads(lowpass_hz=...)``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.loads import ExternalForceSeries, ExternalLoads
from tsmc.plant.mujoco_compat import object_names
from tsmc.plant.plant import Plant

__all__ = ["AppliedForce", "AppliedLoads", "apply_external_loads"]

Sample = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
"""One force's data at one time: ``(force (3,), point (3,), torque (3,))`` in its frames."""

GROUND_NAMES = ("ground", "world")
"""Frame names that mean the ground (OpenSim's ``ground``, MuJoCo's ``world``)."""


@dataclass(frozen=True, eq=False)
class AppliedForce:
    """One external force resolved against a model.

    Attributes:
        series: The force's samples.
        body_id: Body the force acts on.
        force_frame_id: Body whose frame the force and torque are expressed in (0: ground).
        point_frame_id: Body whose frame the point is expressed in (0: ground).
    """

    series: ExternalForceSeries
    body_id: int
    force_frame_id: int
    point_frame_id: int


@dataclass(frozen=True, eq=False)
class AppliedLoads:
    """The enabled external forces of an ``ExternalLoads`` file, resolved against a model.

    Attributes:
        forces: One :class:`AppliedForce` per enabled force, in file order.
        source: Name of the loads file, for messages.
        notes: The settings of the ``ExternalLoads`` file not applied
            (:attr:`tsmc.io.loads.ExternalLoads.notes`).
    """

    forces: tuple[AppliedForce, ...]
    source: str
    notes: tuple[str, ...] = ()

    @property
    def time_range(self) -> tuple[float, float]:
        """``(first, last)`` time [s] covered by every force (``(-inf, inf)`` when none)."""
        if not self.forces:
            return (-np.inf, np.inf)
        return (max(f.series.time_range[0] for f in self.forces),
                min(f.series.time_range[1] for f in self.forces))

    def check_time_range(self, t0: float, t1: float) -> None:
        """Raise :class:`InputError` unless [t0, t1] [s] lies inside :attr:`time_range`;
        the one-line message names the file and both ranges."""
        first, last = self.time_range
        if t0 < first or t1 > last:
            raise InputError(
                f"{self.source}: the external loads cover {first:.6g}..{last:.6g} s but the "
                f"simulated window {t0:.6g}..{t1:.6g} s is outside them; valid: a window "
                f"inside {first:.6g}..{last:.6g} s (--t0/--t1), or loads that cover the window"
            )

    def wrenches(
        self, plant: Plant, t: float, *, sampled: Sequence[Sample] | None = None
    ) -> list[tuple[int, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]:
        """Ground-frame ``(body_id, force [N], torque [N m], point [m])`` of every force at t
        (``sampled``: each force's ``(force, point, torque)`` data at t, e.g. a row of
        :meth:`samples`, instead of interpolating them)."""
        data = plant.data
        out = []
        for i, applied in enumerate(self.forces):
            force, point, torque = applied.series.at(t) if sampled is None else sampled[i]
            if applied.force_frame_id:
                R = data.xmat[applied.force_frame_id].reshape(3, 3)  # noqa: N806
                force, torque = R @ force, R @ torque
            if applied.point_frame_id:
                b = applied.point_frame_id
                point = data.xpos[b] + data.xmat[b].reshape(3, 3) @ point
            out.append((applied.body_id, force, torque, point))
        return out

    def samples(self, t: NDArray[np.float64]) -> list[list[Sample]]:
        """Each force's data ``(force, point, torque)`` at each of the ``(T,)`` times t,
        interpolated at once: ``[k][i]`` is force i at t_k (for ``sampled``).

        Raises:
            InputError: A time is outside the data of a force.
        """
        at = [applied.series.at(t) for applied in self.forces]
        return [[(f[k], p[k], m[k]) for f, p, m in at] for k in range(t.size)]

    def generalized_force(self, plant: Plant, t: float, *,
                          sampled: Sequence[Sample] | None = None) -> NDArray[np.float64]:
        """``(nv,)`` [N, N m] generalized force of all loads at time t and the plant's state
        (``sampled``: as for :meth:`wrenches`).

        Raises:
            InputError: t is outside the data of a force.
        """
        total = np.zeros(plant.nv)
        for body_id, force, torque, point in self.wrenches(plant, t, sampled=sampled):
            total += plant.wrench_to_generalized(body_id, force=force, torque=torque,
                                                 point=point)
        return total


def _body(model: mujoco.MjModel, name: str, where: str) -> int:
    if name.lower() in GROUND_NAMES:
        return 0
    bodies = object_names(model, mujoco.mjtObj.mjOBJ_BODY)
    if name not in bodies:
        raise UnknownNameError("body", name, ("ground", *bodies[1:]), where=where)
    return bodies.index(name)


def apply_external_loads(model: mujoco.MjModel, loads: ExternalLoads) -> AppliedLoads:
    """Resolve the enabled forces of ``loads`` against the model's bodies.

    Raises:
        UnknownNameError: A force acts on, or is expressed in, a body the model lacks (the
            message lists the bodies).
        InputError: A force is applied to the ground.
    """
    resolved = []
    for series in loads.enabled():
        spec = series.spec
        where = f"ExternalForce '{spec.name}' of {loads.datafile.name}"
        body = _body(model, spec.applied_to_body, where)
        if body == 0:
            raise InputError(f"{where}: applied_to_body is the ground; valid: a moving body")
        resolved.append(AppliedForce(
            series=series,
            body_id=body,
            force_frame_id=_body(model, spec.force_expressed_in_body, where),
            point_frame_id=_body(model, spec.point_expressed_in_body, where),
        ))
    return AppliedLoads(tuple(resolved), str(loads.datafile.name), loads.notes)
