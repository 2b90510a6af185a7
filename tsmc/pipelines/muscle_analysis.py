"""OpenSim's MuscleAnalysis over a motion: fibre and tendon states of every muscle.

From the path lengths L (T, m) of :func:`tsmc.pipelines.analyze.run_analyze`, their rates
L̇ = dL/dt (the not-a-knot cubic spline of L over time, :mod:`tsmc.geometry.cubic`, so a
motion sampled at its frames gives the speeds its spline has), and the activations
(a constant, or the ``activation`` columns of an OpenSim states file interpolated
linearly to the motion's times), each muscle's fibre is put at its fibre–tendon
equilibrium (:meth:`~tsmc.muscles.muscle_set.MuscleSet.equilibrium`, OpenSim's
``equilibrateMuscles``) at every row. The muscles are those the model records (a model
converted from ``.osim``); a muscle without an equilibrium at a row is NaN there.

Files, named as OpenSim's MuscleAnalysis names them (``<name>_MuscleAnalysis_<output>``):
``FiberLength``, ``NormalizedFiberLength``, ``TendonLength``, ``FiberVelocity``,
``PennationAngle`` (degrees), ``ActiveFiberForce``, ``PassiveFiberForce`` and
``TendonForce``, one column per muscle.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.geometry.cubic import NotAKnotSpline
from tsmc.io.storage import read_storage, write_storage
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.muscles.state import Equilibrium
from tsmc.pipelines.analyze import AnalysisResult

__all__ = ["MuscleAnalysis", "OUTPUTS", "muscle_activations", "run_muscle_analysis",
           "write_muscle_analysis"]

OUTPUTS = {
    "FiberLength": ("fiber_length", "Fibre lengths [m]"),
    "NormalizedFiberLength": ("normalized_fiber_length", "Fibre lengths / optimal [-]"),
    "TendonLength": ("tendon_length", "Tendon lengths [m]"),
    "FiberVelocity": ("fiber_velocity", "Fibre lengthening velocities [m/s]"),
    "PennationAngle": ("pennation_angle", "Pennation angles [deg]"),
    "ActiveFiberForce": ("active_fiber_force", "Active fibre forces along the fibre [N]"),
    "PassiveFiberForce": ("passive_fiber_force", "Passive fibre forces along the fibre [N]"),
    "TendonForce": ("tendon_force", "Tendon forces [N]"),
}
"""Output file suffix → (:class:`~tsmc.muscles.state.Equilibrium` field, description)."""


@dataclass(frozen=True, eq=False)
class MuscleAnalysis:
    """Muscle states over a motion.

    Attributes:
        time: ``(T,)`` [s].
        muscles: ``(m,)`` muscle names (ForceSet order).
        mt_length: ``(T, m)`` path lengths [m].
        mt_speed: ``(T, m)`` lengthening speeds [m/s].
        activation: ``(T, m)`` activations used.
        equilibrium: Fibre–tendon equilibrium, every field ``(T, m)``.
    """

    time: NDArray[np.float64]
    muscles: tuple[str, ...]
    mt_length: NDArray[np.float64]
    mt_speed: NDArray[np.float64]
    activation: NDArray[np.float64]
    equilibrium: Equilibrium


def muscle_activations(states: str | Path, muscles: tuple[str, ...],
                       time: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(T, m)`` activations from an OpenSim states file at ``time`` [s].

    A muscle's column is ``/forceset/<muscle>/activation`` (OpenSim 4) or
    ``<muscle>.activation`` (OpenSim 3); values between the file's rows are linear
    interpolations, and the file must cover ``time``.

    Raises:
        InputError: A muscle without an activation column, or times outside the file.
    """
    table, _ = read_storage(states)
    columns = {}
    for muscle in muscles:
        for label in (f"/forceset/{muscle}/activation", f"{muscle}.activation"):
            if label in table.columns:
                columns[muscle] = label
                break
        else:
            raise InputError(f"{states}: no activation column for muscle '{muscle}' "
                             f"(expected /forceset/{muscle}/activation or {muscle}.activation)")
    t = table.index.to_numpy(dtype=np.float64)
    if time[0] < t[0] - 1e-9 or time[-1] > t[-1] + 1e-9:
        raise InputError(f"{states}: covers {t[0]:g}..{t[-1]:g} s, the motion "
                         f"{time[0]:g}..{time[-1]:g} s")
    return np.stack([np.interp(time, t, table[columns[m]].to_numpy(dtype=np.float64))
                     for m in muscles], axis=1)


def run_muscle_analysis(muscles: MuscleSet, paths: AnalysisResult, *,
                        activation: float | NDArray[np.float64]) -> MuscleAnalysis:
    """Fibre–tendon equilibrium of every recorded muscle along a motion.

    Args:
        muscles: The model's muscles (:meth:`MuscleSet.from_mjmodel`).
        paths: The motion's path lengths (:func:`~tsmc.pipelines.analyze.run_analyze`);
            each muscle's path is the tendon of its name.
        activation: One activation for all, or ``(T, m)`` (:func:`muscle_activations`).

    Raises:
        InputError: No muscles, a muscle without a path, fewer than two rows, or an
            activation outside [0, 1].
    """
    if not muscles.m:
        raise InputError("the model records no OpenSim muscles (a model converted from "
                         ".osim does)")
    index = {name: k for k, name in enumerate(paths.tendons)}
    lost = [m for m in muscles.names if m not in index]
    if lost:
        raise InputError(f"muscle '{lost[0]}' has no path (tendon) in the model")
    if paths.time.size < 2:
        raise InputError("a muscle analysis needs at least two rows (for the speeds)")
    columns = [index[m] for m in muscles.names]
    L = paths.tendon_lengths[:, columns]  # noqa: N806
    V = NotAKnotSpline(paths.time, L)(paths.time, 1)  # noqa: N806
    a = np.broadcast_to(np.asarray(activation, dtype=np.float64), L.shape).copy()
    if not np.all((a >= 0.0) & (a <= 1.0)):
        raise InputError("activations must lie in [0, 1]")
    return MuscleAnalysis(paths.time.copy(), muscles.names, L, V, a,
                          muscles.equilibrium(L, V, a))


def write_muscle_analysis(result: MuscleAnalysis, folder: str | Path, name: str, *,
                          format: str = "sto") -> list[Path]:
    """Write the :data:`OUTPUTS` files into ``folder``; returns their paths."""
    folder = Path(folder)
    index = pd.Index(result.time, name="time")
    written = []
    for suffix, (field, description) in OUTPUTS.items():
        values = getattr(result.equilibrium, field)
        degrees = suffix == "PennationAngle"
        frame = pd.DataFrame(np.degrees(values) if degrees else values, index=index,
                             columns=list(result.muscles))
        path = folder / f"{name}_MuscleAnalysis_{suffix}.{format}"
        write_storage(path, frame, format=format, in_degrees=degrees,
                      comments=(description,))
        written.append(path)
    return written
