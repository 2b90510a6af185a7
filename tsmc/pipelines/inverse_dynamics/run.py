"""``tsmc id`` end to end: :func:`inverse_dynamics` reads the inputs (an OpenSim
``InverseDynamicsTool`` setup and the options) and computes the generalized forces,
writing nothing; :func:`write_inverse_dynamics` writes them as OpenSim does.

The forces are those of :class:`~tsmc.pipelines.inverse_dynamics.motion.MotionDynamics` at
every sample of the motion in the window; no actuator force enters (MuJoCo's
``qfrc_actuator`` is not part of f), so the muscles are excluded, as OpenSim's setups
exclude them (``forces_to_exclude Muscles``).
"""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.defaults import DEFAULT_FILTER_HZ
from tsmc.errors import InputError
from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.dynamics_setup import IdSetup, SoSetup, read_id_setup
from tsmc.io.ignored import OWN_OUTPUT_NAMES, ignored_notes, notes_section
from tsmc.io.loads import read_external_loads
from tsmc.io.storage import resolve_format, write_storage
from tsmc.model.loading import load_model_any
from tsmc.pipelines.inverse_dynamics.motion import (
    CoordinateMotion,
    MotionDynamics,
    model_coordinates,
    read_motion,
)
from tsmc.plant import Plant
from tsmc.plant.loads import AppliedLoads, apply_external_loads

__all__ = ["UNSET", "IdResult", "MotionInputs", "inverse_dynamics", "load_inputs", "output_labels",
           "output_paths", "write_inverse_dynamics"]

UNSET = object()
"""An option not given: the setup's value, else the default."""


def output_labels(motion: CoordinateMotion) -> tuple[str, ...]:
    """OpenSim's column of each coordinate: ``<coord>_moment`` (rotational) or
    ``<coord>_force``."""
    return tuple(f"{n}_{'moment' if rot else 'force'}"
                 for n, rot in zip(motion.names, motion.rotational, strict=True))


@dataclass(frozen=True, eq=False)
class IdResult:
    """Generalized forces of a motion.

    Attributes:
        times: ``(F,)`` [s].
        labels: ``(n,)`` OpenSim's column names (:func:`output_labels`).
        forces: ``(F, n)`` [N m, N].
        motion: The filtered motion.
        inputs: ``{name: path}`` of the files read.
        timings: Wall times of the stages [s].
        started: ``time.perf_counter()`` when the inputs began to be read [s].
        notes: The settings of the setup and loads files that tsmc does not apply.
    """

    times: NDArray[np.float64]
    labels: tuple[str, ...]
    forces: NDArray[np.float64]
    motion: CoordinateMotion
    inputs: dict[str, str]
    timings: dict[str, float] = field(default_factory=dict)
    started: float = 0.0
    notes: tuple[str, ...] = ()

    def table(self) -> pd.DataFrame:
        """The forces indexed by time, one column per label."""
        return pd.DataFrame(self.forces, index=pd.Index(self.times, name="time"),
                            columns=list(self.labels))

    def summary(self, wall: float) -> dict:
        """The ``_summary.json`` content (peak |force| per column, wall time [s])."""
        peak = np.max(np.abs(self.forces), axis=0)
        return {
            "command": "id", "frames": int(self.times.size),
            "t0": float(self.times[0]), "t1": float(self.times[-1]),
            "filter_hz": self.motion.filter_hz, "inputs": self.inputs,
            "peak_abs": {label: float(v) for label, v in zip(self.labels, peak, strict=True)},
            "timings_s": self.timings, "wall_s": wall,
        }

    def report(self, wall: float, trial: str) -> str:
        """The ``_report.md`` text."""
        filt = ("not filtered" if self.motion.filter_hz is None
                else f"low-pass {self.motion.filter_hz:g} Hz (OpenSim's IIR filter)")
        lines = [f"# tsmc id: {trial}", "",
                 f"{self.times.size} frames, {self.times[0]:.4f}..{self.times[-1]:.4f} s, "
                 f"coordinates {filt}; {wall:.3f} s.", "",
                 "| input | file |", "|---|---|",
                 *(f"| {k} | {v} |" for k, v in self.inputs.items()), "",
                 "| column | min | max | RMS |", "|---|---:|---:|---:|"]
        for j, label in enumerate(self.labels):
            column = self.forces[:, j]
            lines.append(f"| {label} | {column.min():.3f} | {column.max():.3f} | "
                         f"{np.sqrt(np.mean(column ** 2)):.3f} |")
        lines += notes_section(self.notes)
        return "\n".join(lines) + "\n"


@dataclass(frozen=True, eq=False)
class MotionInputs:
    """What a run of ``tsmc id`` or ``tsmc so`` reads, loaded.

    Attributes:
        plant: The model's plant.
        motion: The filtered motion at its frames.
        loads: The applied external loads, or ``None``.
        files: ``{"model", "motion", "external_loads", "setup": path}`` of those read.
        notes: The settings of the setup and loads files that tsmc does not apply.
    """

    plant: Plant
    motion: CoordinateMotion
    loads: AppliedLoads | None
    files: dict[str, str]
    notes: tuple[str, ...] = ()


def _ignored_settings(spec: IdSetup | SoSetup) -> tuple[str, ...]:
    """Report lines for the settings of ``spec`` that tsmc does not read or not apply."""
    notes = ignored_notes(spec.source, spec.ignored)
    if isinstance(spec, IdSetup):
        if spec.forces_to_exclude != ("Muscles",):
            notes += ignored_notes(spec.source, ("forces_to_exclude",),
                                   reason="no actuator force enters; the muscles are excluded")
        if spec.output_gen_force_file != "inverse_dynamics.sto":
            notes += ignored_notes(spec.source, ("output_gen_force_file",),
                                   reason=OWN_OUTPUT_NAMES)
    return notes


def load_inputs(spec: IdSetup | SoSetup | None, *, model: str | Path | None,
                motion: str | Path | None, external_loads: str | Path | None | object = UNSET,
                filter_hz: float | None | object = UNSET, t0: float | None = None,
                t1: float | None = None) -> MotionInputs:
    """Resolve the model, motion, loads, cutoff and window (each given argument, else the
    setup's value, else the default: no loads, :data:`tsmc.defaults.DEFAULT_FILTER_HZ`,
    the whole motion) and load them.

    Raises:
        InputError: No model or motion; TsmcError: a file that cannot be read or does
            not fit the model.
    """
    model = model if model is not None or spec is None else spec.model_file
    motion = motion if motion is not None or spec is None else spec.coordinates_file
    if model is None or motion is None:
        raise InputError("no " + ("model (--model)" if model is None else "motion (MOTION)")
                         + " given and no setup (--setup) names one")
    if external_loads is UNSET:
        external_loads = None if spec is None else spec.external_loads_file
    if filter_hz is UNSET:
        filter_hz = DEFAULT_FILTER_HZ if spec is None else spec.filter_hz
    if spec is not None:
        t0 = spec.t0 if t0 is None and np.isfinite(spec.t0) else t0
        t1 = spec.t1 if t1 is None and np.isfinite(spec.t1) else t1
    mj = load_model_any(Path(model))
    names = model_coordinates(mj, model)
    coordinates = read_motion(motion, mj, names, filter_hz=filter_hz, t0=t0, t1=t1)
    window = (float(coordinates.times[0]), float(coordinates.times[-1]))
    loads = (None if external_loads is None else apply_external_loads(
        mj, read_external_loads(external_loads, window=window)))
    files = {"model": str(model), "motion": str(motion)}
    if external_loads is not None:
        files["external_loads"] = str(external_loads)
    if spec is not None:
        files["setup"] = str(spec.source)
    notes = (() if spec is None else _ignored_settings(spec)) + (
        () if loads is None else loads.notes)
    return MotionInputs(Plant(mj), coordinates, loads, files, notes)


def inverse_dynamics(
    motion: str | Path | None = None, *, model: str | Path | None = None,
    external_loads: str | Path | None | object = UNSET, setup: str | Path | None = None,
    filter_hz: float | None | object = UNSET, t0: float | None = None,
    t1: float | None = None,
) -> IdResult:
    """OpenSim's inverse dynamics of a motion on the plant (module docstring).

    Each argument given overrides the setup's value; without either, the defaults: filter
    :data:`tsmc.defaults.DEFAULT_FILTER_HZ`, no external loads, the whole motion.
    ``filter_hz=None`` and ``external_loads=None`` mean none.

    Raises:
        FileFormatError: A malformed setup, model, motion or loads file.
        InputError: No model or motion, or inputs that do not fit each other.
    """
    started = _time.perf_counter()
    spec = None if setup is None else read_id_setup(setup)
    inputs = load_inputs(spec, model=model, motion=motion, external_loads=external_loads,
                         filter_hz=filter_hz, t0=t0, t1=t1)
    read = _time.perf_counter()
    dynamics = MotionDynamics(inputs.plant, inputs.motion, inputs.loads)
    forces = dynamics.forces()
    coordinates = inputs.motion
    return IdResult(coordinates.times, output_labels(coordinates), forces, coordinates,
                    inputs.files,
                    {"read": read - started, "dynamics": _time.perf_counter() - read}, started,
                    inputs.notes)


def output_paths(result: IdResult, outdir: str | Path, *, trial: str | None = None,
                 format: str | None = None) -> dict[str, Path]:
    """The files :func:`write_inverse_dynamics` writes, in its order."""
    outdir = Path(outdir)
    trial = trial or Path(result.inputs["motion"]).stem
    suffix = "." + resolve_format("x.sto", format)
    return {"forces": outdir / f"{trial}_inverse_dynamics{suffix}",
            "summary": outdir / f"{trial}_summary.json",
            "report": outdir / f"{trial}_report.md"}


def write_inverse_dynamics(result: IdResult, outdir: str | Path, *, trial: str | None = None,
                           format: str | None = None) -> dict:
    """Write the forces (OpenSim's ``inverse_dynamics.sto`` layout, header name *Inverse
    Dynamics Generalized Forces*), the summary and the report, all or none.

    Returns:
        The summary written (``wall_s`` from reading the inputs to writing it [s]).
    """
    paths = output_paths(result, outdir, trial=trial, format=format)
    trial = trial or Path(result.inputs["motion"]).stem
    with output_set():
        write_storage(paths["forces"], result.table(),
                      name="Inverse Dynamics Generalized Forces", format=format,
                      metadata={"tsmc_mode": "id"})
        wall = _time.perf_counter() - result.started
        summary = result.summary(wall)
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        with atomic_text(paths["report"]) as handle:
            handle.write(result.report(wall, trial))
    return summary
