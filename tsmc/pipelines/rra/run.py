"""``tsmc rra`` end to end: :func:`rra_inputs` resolves a setup and the options,
:func:`run_rra` reads the inputs and runs RRA, writing nothing; :func:`write_rra` writes
the outputs.

A run, as OpenSim's ``RRATool`` runs it:

1. the inputs are read and checked (:func:`~tsmc.pipelines.rra.problem.prepare_rra`;
   an adjusted body the model lacks is reported first);
2. with a body to adjust, the average residuals of the filtered motion by inverse
   dynamics (:func:`~tsmc.pipelines.rra.averages.inverse_dynamics_forces`) give its
   centre-of-mass shift and the recommended mass changes
   (:func:`~tsmc.pipelines.rra.adjustment.com_adjustment`);
3. the motion is tracked once, on the adjusted model
   (:func:`~tsmc.pipelines.rra.loop.simulate_rra`): its kinematics are the adjusted
   kinematics, its residuals the run's.
"""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from tsmc.defaults import DEFAULT_FILTER_HZ
from tsmc.errors import InputError
from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.ignored import OWN_OUTPUT_NAMES, ignored_notes
from tsmc.io.rra_setup import read_rra_setup
from tsmc.io.storage import write_storage
from tsmc.model.coordinates import HINGE, SLIDE
from tsmc.model.loading import OSIM_SUFFIX, load_mjcf_text, load_model_any
from tsmc.pipelines.cmc.run import trial_name
from tsmc.pipelines.rra.adjusted_model import (
    adjusted_mjcf_text,
    adjusted_mjmodel,
    adjusted_osim_text,
)
from tsmc.pipelines.rra.adjustment import com_adjustment
from tsmc.pipelines.rra.averages import inverse_dynamics_forces, wrench_averages
from tsmc.pipelines.rra.config import DEFAULT_STEPS, DEFAULT_TIME_WINDOW, RraConfig
from tsmc.pipelines.rra.loop import simulate_rra
from tsmc.pipelines.rra.problem import prepare_rra
from tsmc.pipelines.rra.result import RraResult
from tsmc.plant import Plant
from tsmc.plant.mujoco_compat import object_names

__all__ = ["RraInputs", "RraRun", "output_paths", "rra_inputs", "run_rra", "write_rra"]

_UNSET = object()


@dataclass(frozen=True)
class RraInputs:
    """Everything a run reads, resolved.

    Attributes:
        model: MJCF or ``.osim`` model.
        motion: Coordinates ``.mot``/``.sto``.
        tasks, actuators, external_loads, constraints: OpenSim files, or ``None``.
        config: Settings.
        com_body_source: Where the adjusted body was named (for the error message).
        notes: The settings of the setup that tsmc does not apply.
    """

    model: Path
    motion: Path
    tasks: Path | None
    actuators: Path | None
    external_loads: Path | None
    constraints: Path | None
    config: RraConfig
    com_body_source: str
    notes: tuple[str, ...] = ()


def _heaviest_body(model_path: Path) -> str:
    model = load_model_any(model_path)
    return object_names(model, mujoco.mjtObj.mjOBJ_BODY)[int(np.argmax(model.body_mass))]


def rra_inputs(
    *, setup: str | Path | None = None, model: str | Path | None = None,
    motion: str | Path | None = None, tasks: str | Path | None = None,
    actuators: str | Path | None = None, external_loads: str | Path | None = None,
    constraints: str | Path | None = None, t0: float | None = None,
    t1: float | None = None, time_window: float | None = None, steps: int = DEFAULT_STEPS,
    filter_hz: float | None | object = _UNSET, com_body: str | None | object = _UNSET,
    apply_mass_changes: bool = False,
) -> RraInputs:
    """The inputs of a run: each given argument, else the setup's value (paths relative to
    the setup file, as OpenSim resolves them), else the default.

    Defaults without a setup: Δ = :data:`~tsmc.pipelines.rra.config.DEFAULT_TIME_WINDOW`,
    filter :data:`tsmc.defaults.DEFAULT_FILTER_HZ`, the heaviest body
    adjusted. ``filter_hz=None`` and ``com_body=None`` mean none (not the default).

    Raises:
        FileFormatError: A malformed setup.
        InputError: No model or motion, or more than one force set file in the setup.
    """
    rra = None if setup is None else read_rra_setup(setup)
    if rra is not None and len(rra.force_set_files) > 1:
        raise InputError(f"{setup}: force_set_files names {len(rra.force_set_files)} files; "
                         "one actuator set is supported (give it with --actuators)")

    def pick(value, from_setup):
        return value if value is not None or rra is None else from_setup

    model = pick(model, None if rra is None else rra.model_file)
    motion = pick(motion, None if rra is None else rra.desired_kinematics_file)
    if model is None or motion is None:
        raise InputError("no " + ("model (--model)" if model is None else "motion (MOTION)")
                         + " given and no setup (--setup) names one")
    source = "--com-body"
    if com_body is _UNSET:
        if rra is None:
            com_body = _heaviest_body(Path(model))
        else:
            com_body = rra.adjusted_com_body if rra.adjust_com_to_reduce_residuals else None
            source = f"{rra.source}: adjusted_com_body"
    if filter_hz is _UNSET:
        filter_hz = DEFAULT_FILTER_HZ if rra is None else (
            rra.lowpass_cutoff_frequency if rra.lowpass_cutoff_frequency > 0 else None)
    use_setup_com_window = rra is not None and rra.initial_time_for_com_adjustment != -1.0
    config = RraConfig(
        t0=pick(t0, None if rra is None else rra.initial_time),
        t1=pick(t1, None if rra is None else rra.final_time),
        time_window=time_window if time_window is not None else (
            DEFAULT_TIME_WINDOW if rra is None else rra.cmc_time_window),
        steps=steps, filter_hz=filter_hz, com_body=com_body,
        com_t0=rra.initial_time_for_com_adjustment if use_setup_com_window else None,
        com_t1=rra.final_time_for_com_adjustment if use_setup_com_window else None,
        apply_mass_changes=apply_mass_changes)
    first_force_set = None if rra is None or not rra.force_set_files else rra.force_set_files[0]
    return RraInputs(
        model=Path(model), motion=Path(motion),
        tasks=_path(pick(tasks, None if rra is None else rra.task_set_file)),
        actuators=_path(pick(actuators, first_force_set)),
        external_loads=_path(pick(external_loads, None if rra is None
                                  else rra.external_loads_file)),
        constraints=_path(pick(constraints, None if rra is None else rra.constraints_file)),
        config=config, com_body_source=source,
        notes=() if rra is None else ignored_notes(rra.source, rra.ignored) + ignored_notes(
            rra.source, ("output_model_file",) if rra.output_model_file else (),
            reason=OWN_OUTPUT_NAMES))


def _path(value: str | Path | None) -> Path | None:
    return None if value is None else Path(value)


@dataclass(frozen=True, eq=False)
class RraRun:
    """A finished run, not yet written.

    Attributes:
        result: The run's results.
        inputs: What it read (the motion names the outputs, :func:`trial_name`).
        adjusted_osim: The adjusted ``.osim`` text (``None``: the model is not an
            ``.osim``, or no body was adjusted).
        adjusted_mjcf: The adjusted MJCF text (``None``: no body adjusted).
        started: ``time.perf_counter()`` when :func:`run_rra` began to read the inputs [s].
    """

    result: RraResult
    inputs: RraInputs
    adjusted_osim: str | None
    adjusted_mjcf: str | None
    started: float


def run_rra(inputs: RraInputs) -> RraRun:
    """Read the inputs, adjust the mass properties and track the motion (module
    docstring); nothing is written.

    Raises:
        TsmcError: A bad input (an adjusted body the model lacks before anything is
            computed) or a failure of the run.
    """
    started = _time.perf_counter()
    config = inputs.config
    model = load_model_any(inputs.model)
    plant = Plant(model)
    problem = prepare_rra(inputs.motion, plant, config=config, tasks=inputs.tasks,
                          external_loads=inputs.external_loads, actuators=inputs.actuators,
                          constraints=inputs.constraints, com_body_source=inputs.com_body_source)
    timings = {"read": _time.perf_counter() - started}
    adjustment, osim_text, mjcf_text, tracked_model = None, None, None, model
    if config.com_body is not None:
        clock = _time.perf_counter()
        acts = problem.cmc.actuators
        forces = inverse_dynamics_forces(problem, plant)
        force_avg, moment_avg = wrench_averages(acts, problem.frames, forces)
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, config.com_body)
        names = object_names(model, mujoco.mjtObj.mjOBJ_BODY)
        masses = {names[i]: float(model.body_mass[i]) for i in range(1, model.nbody)}
        adjustment = com_adjustment(config.com_body, float(model.body_mass[b]),
                                    model.body_ipos[b], force_avg, moment_avg,
                                    model.opt.gravity, masses)
        changes = ({name: change for name, _, change in adjustment.mass_change}
                   if config.apply_mass_changes else None)
        tracked_model = adjusted_mjmodel(model, config.com_body, adjustment.shift, changes)
        where = str(inputs.model)
        mjcf_text = adjusted_mjcf_text(load_mjcf_text(inputs.model), config.com_body,
                                       adjustment.shift, changes, where)
        if inputs.model.suffix.lower() == OSIM_SUFFIX:
            osim_text = adjusted_osim_text(inputs.model.read_text(encoding="utf-8"),
                                           config.com_body, adjustment.shift, changes, where)
        timings["adjustment"] = _time.perf_counter() - clock
    clock = _time.perf_counter()
    run = simulate_rra(problem, Plant(tracked_model))
    timings["tracking"] = _time.perf_counter() - clock
    ind = problem.cmc.independent
    coordinates = tuple(
        (object_names(model, mujoco.mjtObj.mjOBJ_JOINT)[model.dof_jntid[d]],
         int(model.jnt_qposadr[model.dof_jntid[d]]),
         int(model.jnt_type[model.dof_jntid[d]]) == HINGE)
        for d in ind if int(model.jnt_type[model.dof_jntid[d]]) in (HINGE, SLIDE))
    joints = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    tracked = tuple(joints[model.dof_jntid[d]] for d in problem.tracked)
    metadata = {"tsmc_mode": "rra", "time_window": repr(config.time_window),
                "filter_hz": "none" if config.filter_hz is None else repr(config.filter_hz),
                "adjusted_body": config.com_body or "none",
                "motion": inputs.motion.name}
    result = RraResult(run, problem.cmc.actuators, coordinates, tracked, adjustment,
                       config.apply_mass_changes, config.filter_hz, config.time_window,
                       timings, metadata,
                       notes=inputs.notes + (() if problem.cmc.loads is None
                                             else problem.cmc.loads.notes))
    return RraRun(result, inputs, osim_text, mjcf_text, started)


def output_names(trial: str, outdir: str | Path, *, mjcf: bool, osim: bool
                 ) -> dict[str, Path]:
    """The files :func:`write_rra` writes for ``trial`` into ``outdir``, in its order;
    ``mjcf``: with the adjusted model (a body was adjusted), ``osim``: also as ``.osim``
    (the model was one)."""
    outdir = Path(outdir)
    paths = {"kinematics_q": outdir / f"{trial}_rra_kinematics_q.sto",
             "actuation_force": outdir / f"{trial}_actuation_force.sto",
             "avg_residuals": outdir / f"{trial}_avg_residuals.txt"}
    if osim:
        paths["adjusted_osim"] = outdir / f"{trial}_adjusted_model.osim"
    if mjcf:
        paths["adjusted_mjcf"] = outdir / f"{trial}_adjusted_model.xml"
    paths["summary"] = outdir / f"{trial}_summary.json"
    paths["report"] = outdir / f"{trial}_report.md"
    return paths


def output_paths(run: RraRun, outdir: str | Path, *, trial: str | None = None
                 ) -> dict[str, Path]:
    """The files :func:`write_rra` writes, in its order (:func:`output_names`)."""
    return output_names(trial or trial_name(run.inputs.motion), outdir,
                        mjcf=run.adjusted_mjcf is not None,
                        osim=run.adjusted_osim is not None)


def write_rra(run: RraRun, outdir: str | Path, *, trial: str | None = None) -> dict:
    """Write the outputs of :func:`output_paths`, all or none
    (:func:`tsmc.io.atomic.output_set`).

    ``<trial>_rra_kinematics_q.sto`` holds the adjusted coordinates (degrees, as OpenSim's
    ``_Kinematics_q.sto``; readable by ``tsmc cmc`` as coordinate goals),
    ``_actuation_force.sto`` the actuator forces, ``_avg_residuals.txt`` the average
    residuals in OpenSim's form, ``_adjusted_model.osim``/``.xml`` the adjusted model.

    Returns:
        The summary written; its ``wall_s`` spans ``run.started`` to just before the
        summary is written [s].
    """
    result = run.result
    trial = trial or trial_name(run.inputs.motion)
    paths = output_paths(run, outdir, trial=trial)
    tables = result.tables()
    rotational = [name for name, _, rot in result.coordinates if rot]
    with output_set():
        write_storage(paths["kinematics_q"], tables["kinematics_q"],
                      name=f"{trial}_rra_kinematics_q", in_degrees=True, rotational=rotational,
                      metadata=result.metadata)
        write_storage(paths["actuation_force"], tables["actuation_force"],
                      name=f"{trial}_actuation_force", metadata=result.metadata)
        texts = [("avg_residuals", result.average_residuals_text()),
                 ("adjusted_osim", run.adjusted_osim), ("adjusted_mjcf", run.adjusted_mjcf)]
        for key, text in texts:
            if text is not None:
                with atomic_text(paths[key]) as handle:
                    handle.write(text)
        wall = _time.perf_counter() - run.started
        summary = result.summary(wall)
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        with atomic_text(paths["report"]) as handle:
            handle.write(result.report(wall, trial))
    return summary
