"""``tsmc so`` end to end: :func:`static_optimization` reads the inputs (an OpenSim
``AnalyzeTool`` setup with a ``StaticOptimization`` analysis, and the options) and solves
every frame (:func:`~tsmc.pipelines.static_optimization.frames.solve_frames`), writing
nothing; :func:`write_static_optimization` writes OpenSim's files.

The muscles are the model's OpenSim muscles (:class:`~tsmc.muscles.muscle_set.MuscleSet`,
ForceSet order) on its muscle actuators, bounded by their minimum activation and 1 (their
``min_control``, ``max_control``); the actuators are the enabled ones of the actuator set,
bounded by their ``min_control``/``max_control``. The kinematics and the generalized forces
are those of inverse dynamics (:mod:`tsmc.pipelines.inverse_dynamics.motion`).
"""

from __future__ import annotations

import json
import math
import time as _time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.dynamics_setup import read_so_setup
from tsmc.io.ignored import notes_section
from tsmc.io.setups import read_actuator_set
from tsmc.io.storage import resolve_format, write_storage
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.pipelines.inverse_dynamics.motion import MotionDynamics
from tsmc.pipelines.inverse_dynamics.run import UNSET, load_inputs
from tsmc.pipelines.static_optimization.frames import (
    FrameProblems,
    FrameSolutions,
    build_frames,
    check_actuators,
    rigid_tendon,
    solve_frames,
)
from tsmc.plant.mujoco_compat import object_names
from tsmc.reports.quality import quality, quality_payload, report_lines

__all__ = ["SoResult", "output_paths", "static_optimization", "write_static_optimization"]


@dataclass(frozen=True, eq=False)
class SoResult:
    """Static optimisation of a motion.

    Attributes:
        times: ``(F,)`` [s].
        muscles: ``(m,)`` muscle names; actuators: ``(k,)`` the set's actuator names.
        problems: Every frame's problem (and the external loads).
        solutions: The solutions (controls, forces, residuals, convergence).
        load_labels: The labels of ``solutions.loads`` as OpenSim's ForceReporter writes
            them (``<body>_<force>_Fx … _pz … _Tz``, ground frame).
        lower, upper: ``(m + k,)`` the control bounds.
        physiology: Whether F_cap has force–length–velocity.
        inputs: ``{name: path}`` of the files read; name: the trial.
        timings: Wall times of the stages [s]; started: ``perf_counter()`` at the start.
        notes: The settings of the setup and loads files that tsmc does not apply.
        kinds: ``(k,)`` each actuator's kind (``'coordinate'``, ``'point'``, ``'torque'``);
            targets: ``(k,)`` its coordinate or body.
        coordinates: ``(n,)`` the coordinates of ``problems.b``'s columns.
    """

    times: NDArray[np.float64]
    muscles: tuple[str, ...]
    actuators: tuple[str, ...]
    problems: FrameProblems
    solutions: FrameSolutions
    load_labels: tuple[str, ...]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    physiology: bool
    inputs: dict[str, str]
    name: str
    timings: dict[str, float]
    started: float
    notes: tuple[str, ...] = ()
    kinds: tuple[str, ...] = ()
    targets: tuple[str, ...] = ()
    coordinates: tuple[str, ...] = ()

    def tables(self) -> dict[str, pd.DataFrame]:
        """``activation`` (muscle activations, then actuator controls) and ``force``
        (muscle and actuator forces, then the external loads)."""
        index = pd.Index(self.times, name="time")
        columns = [*self.muscles, *self.actuators]
        force = np.hstack([self.solutions.forces, self.problems.loads])
        return {"activation": pd.DataFrame(self.solutions.controls, index=index,
                                           columns=columns),
                "force": pd.DataFrame(force, index=index, columns=[*columns, *self.load_labels])}

    def residuals_and_reserves(self) -> dict:
        """The summary keys :mod:`tsmc.reports.quality` reads: the peak |force| of the
        point actuators (``residual_force_max_N``) and of the torque actuators
        (``residual_moment_max_Nm``), and the coordinate actuator whose peak |force| is the
        largest share of the peak |τ_c| of its coordinate (``reserve_share_max``)."""
        peaks = np.abs(self.solutions.forces[:, len(self.muscles):]).max(axis=0)
        out: dict = {"residual_force_max_N": {}, "residual_moment_max_Nm": {},
                     "reserve_share_max": None}
        best = -1.0
        for j, (name, kind) in enumerate(zip(self.actuators, self.kinds, strict=True)):
            if kind == "point":
                out["residual_force_max_N"][name] = float(peaks[j])
            elif kind == "torque":
                out["residual_moment_max_Nm"][name] = float(peaks[j])
            elif self.targets[j] in self.coordinates:
                joint = float(np.abs(self.problems.b[:, self.coordinates.index(
                    self.targets[j])]).max())
                share = peaks[j] / joint if joint > 0.0 else math.inf
                if share > best:
                    best = share
                    out["reserve_share_max"] = {
                        "reserve": name, "reserve_max": float(peaks[j]),
                        "joint_torque_max": joint,
                        "share": float(share) if math.isfinite(share) else None}
        return out

    def summary(self, wall: float) -> dict:
        """The ``_summary.json`` content; its ``quality`` is
        :func:`tsmc.reports.quality.quality_payload` of :meth:`residuals_and_reserves`."""
        sol = self.solutions
        m = len(self.muscles)
        failed = [float(t) for t, ok in zip(self.times, sol.converged, strict=True) if not ok]
        reserves = np.abs(sol.forces[:, m:])
        worst = {name: float(v) for name, v in zip(self.actuators, reserves.max(axis=0),
                                                    strict=True)}
        return {
            "command": "so", "frames": int(self.times.size), "t0": float(self.times[0]),
            "t1": float(self.times[-1]), "muscles": m, "actuators": len(self.actuators),
            "use_muscle_physiology": self.physiology, "failed_frames": failed,
            "max_equilibrium_residual": float(sol.residual.max()),
            "max_abs_actuator_force": worst,
            "activation_range": [float(sol.controls[:, :m].min()),
                                 float(sol.controls[:, :m].max())],
            "inputs": self.inputs, "timings_s": self.timings, "wall_s": wall,
            "quality": quality_payload(self.residuals_and_reserves()),
        }

    def report(self, wall: float) -> str:
        """The ``_report.md`` text: the worst actuator use and the failed frames."""
        summary = self.summary(wall)
        sol = self.solutions
        m = len(self.muscles)
        lines = [f"# tsmc so: {self.name}", "",
                 f"{summary['frames']} frames, {self.times[0]:.4f}..{self.times[-1]:.4f} s, "
                 f"{m} muscles, {len(self.actuators)} actuators, muscle physiology "
                 f"{'on' if self.physiology else 'off'}; {wall:.3f} s.", "",
                 f"Failed frames: {len(summary['failed_frames'])}"
                 + (" (" + ", ".join(f"{t:.4f}" for t in summary['failed_frames']) + " s)"
                    if summary["failed_frames"] else ""), "",
                 f"Largest equilibrium residual: {summary['max_equilibrium_residual']:.3g} "
                 "N m or N.", "", "## Actuators (reserves, residuals), by peak abs force", "",
                 "| actuator | peak abs force | at [s] | RMS |", "|---|---:|---:|---:|"]
        forces = sol.forces[:, m:]
        for j in np.argsort(-np.abs(forces).max(axis=0)):
            column = np.abs(forces[:, j])
            lines.append(f"| {self.actuators[j]} | {column.max():.3f} | "
                         f"{self.times[int(np.argmax(column))]:.4f} | "
                         f"{np.sqrt(np.mean(column ** 2)):.3f} |")
        lines += ["", "## Muscles, by peak activation", "",
                  "| muscle | peak activation | mean |", "|---|---:|---:|"]
        for i in np.argsort(-sol.controls[:, :m].max(axis=0))[:10]:
            lines.append(f"| {self.muscles[i]} | {sol.controls[:, i].max():.3f} | "
                         f"{sol.controls[:, i].mean():.3f} |")
        lines += ["", *report_lines(quality(self.residuals_and_reserves()))]
        lines += notes_section(self.notes)
        return "\n".join(lines) + "\n"


def _load_labels(dynamics: MotionDynamics) -> tuple[str, ...]:
    """OpenSim's ForceReporter labels of the external loads (``<body>_<force>_Fx`` …)."""
    if dynamics.loads is None:
        return ()
    bodies = object_names(dynamics.plant.model, mujoco.mjtObj.mjOBJ_BODY)
    return tuple(f"{bodies[f.body_id]}_{f.series.spec.name}_{c}" for f in dynamics.loads.forces
                 for c in ("Fx", "Fy", "Fz", "px", "py", "pz", "Tx", "Ty", "Tz"))


def static_optimization(
    motion: str | Path | None = None, *, model: str | Path | None = None,
    external_loads: str | Path | None | object = UNSET,
    actuators: str | Path | None | object = UNSET, setup: str | Path | None = None,
    filter_hz: float | None | object = UNSET, t0: float | None = None,
    t1: float | None = None, use_muscle_physiology: bool | None = None,
) -> SoResult:
    """OpenSim's static optimisation of a motion (module docstring).

    Each argument given overrides the setup's value; without either, the defaults: filter
    :data:`tsmc.defaults.DEFAULT_FILTER_HZ`, no loads, no actuator set, the whole motion,
    muscle physiology on. ``None`` for the loads, actuators or filter means none.

    Raises:
        FileFormatError: A malformed input file.
        InputError: No model or motion, a model without muscles, an activation exponent
            other than 2, or inputs that do not fit each other.
    """
    started = _time.perf_counter()
    spec = None if setup is None else read_so_setup(setup)
    if spec is not None and spec.activation_exponent != 2.0:
        raise InputError(f"{setup}: activation_exponent {spec.activation_exponent:g} is not "
                         "supported; valid: 2")
    if actuators is UNSET:
        files = () if spec is None else spec.force_set_files
        if len(files) > 1:
            raise InputError(f"{setup}: force_set_files names {len(files)} files; one "
                             "actuator set is supported (give it with --actuators)")
        actuators = files[0] if files else None
    if use_muscle_physiology is None:
        use_muscle_physiology = True if spec is None else spec.use_muscle_physiology
    loaded = load_inputs(spec, model=model, motion=motion, external_loads=external_loads,
                         filter_hz=filter_hz, t0=t0, t1=t1)
    plant, coordinates, loads = loaded.plant, loaded.motion, loaded.loads
    mj = plant.model
    muscles = MuscleSet.from_mjmodel(mj)
    if muscles.m == 0:
        raise InputError(f"{loaded.files['model']}: the model has no OpenSim muscles "
                         "(converted muscle records) to optimise")
    names = object_names(mj, mujoco.mjtObj.mjOBJ_ACTUATOR)
    missing = [n for n in muscles.names if n not in names]
    if missing:
        raise InputError(f"{loaded.files['model']}: muscle '{missing[0]}' has no muscle "
                         "actuator")
    ids = np.array([names.index(n) for n in muscles.names], dtype=np.int64)
    specs = () if actuators is None else tuple(s for s in read_actuator_set(actuators)
                                               if s.enabled)
    check_actuators(mj, specs, str(actuators))
    lower = np.concatenate([np.maximum(muscles.minimum_activation, 0.0),
                            [s.min_control for s in specs]])
    upper = np.concatenate([np.ones(muscles.m), [s.max_control for s in specs]])
    read = _time.perf_counter()
    dynamics = MotionDynamics(plant, coordinates, loads)
    problems = build_frames(dynamics, rigid_tendon(muscles) if use_muscle_physiology
                            else muscles, ids, specs, physiology=use_muscle_physiology)
    solutions = solve_frames(problems, lower=lower, upper=upper)
    solved = _time.perf_counter()
    inputs = dict(loaded.files)
    if actuators is not None:
        inputs["actuators"] = str(actuators)
    name = spec.name if spec is not None and spec.name else Path(loaded.files['motion']).stem
    timings = {"read": read - started, "solve": solved - read}
    return SoResult(coordinates.times, muscles.names, tuple(s.name for s in specs),
                    problems, solutions, _load_labels(dynamics), lower, upper,
                    use_muscle_physiology, inputs, name, timings,
                    started, loaded.notes, tuple(s.kind for s in specs),
                    tuple(s.target for s in specs), tuple(coordinates.names))


def output_paths(result: SoResult, outdir: str | Path, *, trial: str | None = None,
                 format: str | None = None) -> dict[str, Path]:
    """The files :func:`write_static_optimization` writes, in its order."""
    outdir = Path(outdir)
    trial = trial or result.name
    suffix = "." + resolve_format("x.sto", format)
    return {"activation": outdir / f"{trial}_StaticOptimization_activation{suffix}",
            "force": outdir / f"{trial}_StaticOptimization_force{suffix}",
            "summary": outdir / f"{trial}_summary.json",
            "report": outdir / f"{trial}_report.md"}


def write_static_optimization(result: SoResult, outdir: str | Path, *,
                              trial: str | None = None, format: str | None = None) -> dict:
    """Write OpenSim's ``_StaticOptimization_activation`` and ``_force`` files (header
    names *Static Optimization* and *ModelForces*), the summary and the report, all or
    none.

    Returns:
        The summary written (``wall_s`` from reading the inputs to writing it [s]).
    """
    paths = output_paths(result, outdir, trial=trial, format=format)
    tables = result.tables()
    with output_set():
        write_storage(paths["activation"], tables["activation"], name="Static Optimization",
                      format=format, metadata={"tsmc_mode": "so"})
        write_storage(paths["force"], tables["force"], name="ModelForces", format=format,
                      metadata={"tsmc_mode": "so"})
        wall = _time.perf_counter() - result.started
        summary = result.summary(wall)
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        with atomic_text(paths["report"]) as handle:
            handle.write(result.report(wall))
    return summary
