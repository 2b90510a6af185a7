"""``tsmc ik``: inverse kinematics of a marker trial, by TSDIK or by optimisation.

:func:`run_ik` reads the model (MJCF, or ``.osim`` converted on the fly), the trial (TRC)
and optionally an OpenSim IK setup, matches the trial's markers to the model's marker
sites by name, solves with the chosen method and returns an
:class:`~tsmc.pipelines.ik_outputs.IkRun`, writing nothing;
:func:`~tsmc.pipelines.ik_outputs.write_ik` writes it.

Methods:

* ``opt``: per-frame weighted least squares (:mod:`tsmc.solvers.ik_opt`), OpenSim's
  objective with the setup's marker weights and coordinate tasks.
* ``tsdik``: Task Space Dynamic Inverse Kinematics (:mod:`tsmc.pipelines.tsdik`), started
  from an ``opt`` solve of the first frame, with the setup's marker weights and coordinate
  tasks (in the level of the marker tasks, rows scaled by √weight); the goal velocities and
  accelerations of the marker tasks are those of the weighted least-squares fit of the
  markers (:attr:`tsmc.pipelines.tsdik_config.TsdikConfig.feedforward`).

Both methods write the goals of the same tasks
(:func:`tsmc.pipelines.tsdik_goals.task_plans`,
:func:`~tsmc.pipelines.tsdik_goals.task_spec`,
:func:`~tsmc.pipelines.tsdik_goals.coordinate_specs`): the task values of the solved motion
(positions, orientations and coordinates with their velocities and accelerations, by splines
of the solution at the frame times), not the markers TSDIK tracked. Those goals are what
``tsmc cmc`` can reach: measured markers are not (soft-tissue artefact and model mismatch:
walk1's R.Acromium is 78 mm from the model's in every frame of OpenSim's IK), so TSCMC on
them would track the IK's errors rather than its own; the markers stay in the trial and
their errors in ``_marker_errors.sto``.

Setup: marker tasks give the weights (``apply=false`` or weight 0 leave a marker out; a
setup lists the markers it uses, so markers it does not name are left out), coordinate
tasks (``default_value``: the model's default pose, ``manual_value``: the value given)
add terms to ``opt``, and ``time_range`` the frames; explicit ``t0``/``t1`` override it.

The output files and their formats: :mod:`tsmc.pipelines.ik_outputs`.

Frame times: :func:`tsmc.io.frame_times.frame_times` with ``times`` (default ``'auto'``:
exact times from ``DataRate`` when the TRC time column is a rounding of them); every output
is at the times chosen, and the report says which.

Filtering, as OpenSim's pipeline filters measured kinematics where it differentiates
them: the goals are derived from the solved coordinates low-passed at ``filter_hz`` by
OpenSim's kinematics filter (:func:`tsmc.io.filters.lowpass_iir`, default
:data:`tsmc.defaults.DEFAULT_FILTER_HZ`), the filter OpenSim's CMC and RRA apply to IK
coordinates at ``lowpass_cutoff_frequency`` 6 Hz. The coordinates written to ``_ik.mot``
are the solution itself, unfiltered as OpenSim's IK writes them (``tsmc cmc`` filters them
by default). ``marker_filter_hz`` optionally low-passes the markers the solvers track
(:func:`tsmc.io.loads.lowpass`); marker errors are always measured against the trial's
markers as recorded (unfiltered), as OpenSim's IK reports them.

Bad input (each an error before any output): the trial and the model share no marker,
the time range lies outside the data, a used marker is missing in every frame of the
range, the model has no marker sites, the setup names markers the model does not have,
a TRC in an unknown unit (:func:`tsmc.io.trc.read_trc`), ``times='rate'`` on a trial
without a positive ``DataRate`` or consecutive frames, a filter cutoff at or above the
Nyquist frequency of the frames.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.control.tasks import OrientationTask, PositionTask
from tsmc.defaults import DEFAULT_FILTER_HZ, METHODS, TIMES
from tsmc.errors import InputError, UnknownNameError
from tsmc.geometry.splines import OrientationSpline, PositionSpline
from tsmc.io.c3d import parse_rotation, read_c3d_markers
from tsmc.io.filters import lowpass_iir
from tsmc.io.frame_times import frame_times
from tsmc.io.goals import GoalSet, TaskGoals
from tsmc.io.ignored import OWN_OUTPUT_NAMES, ignored_notes
from tsmc.io.kinematics_filter import check_cutoff, sampling_rate
from tsmc.io.marker_trajectory import MarkerTrajectory
from tsmc.io.setups import IkSetup, read_ik_setup
from tsmc.io.trc import read_trc
from tsmc.markers import MarkerMatch, group_markers, match_markers, model_marker_sites
from tsmc.model.coordinates import rotational_coordinates
from tsmc.model.coupling import coordinate_scale, default_qpos, joint_equalities
from tsmc.model.keys import DEPENDENT_GROUP, DEPENDENT_TEXT, custom_text
from tsmc.model.loading import load_model_any
from tsmc.pipelines.ik_outputs import IkRun
from tsmc.pipelines.tsdik import run_tsdik
from tsmc.pipelines.tsdik_config import TsdikConfig
from tsmc.pipelines.tsdik_goals import coordinate_specs, frame_rows, task_plans, task_spec
from tsmc.reports.markers import marker_errors
from tsmc.solvers.ik_opt import OptIkConfig, solve_frame, solve_trajectory
from tsmc.solvers.ik_opt_problem import CoordinateTerm, build_problem

__all__ = [
    "IkConfig",
    "output_coordinates",
    "run_ik",
]

_TIME_TOLERANCE = 1e-6  # [s] frame times within this of t0/t1 are inside the range

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class IkConfig:
    """Settings of :func:`run_ik` (shared by the library and ``tsmc ik``).

    Attributes:
        method: ``'tsdik'`` or ``'opt'``.
        t0: Start time [s]; ``None``: the setup's, else the trial's first frame.
        t1: End time [s]; ``None``: the setup's, else the trial's last frame.
        constraint_model: TSDIK's controller constraint model ``'A'``, ``'B'`` or ``'none'``.
        filter_hz: Cutoff [Hz] of OpenSim's kinematics filter applied to the solved
            coordinates before the goals are derived (module notes), or ``None`` (not
            filtered); below the Nyquist frequency of the frames.
        marker_filter_hz: Zero-lag low-pass cutoff of the markers the solvers track [Hz]
            (both methods), or ``None`` (default: tracked as recorded).
        times: Frame times (:data:`tsmc.defaults.TIMES`, :func:`tsmc.io.frame_times.frame_times`).
        max_gap: Longest marker gap bridged by splines [s] (goals, filtering).
        rotate: Lab-to-model rotation of a ``.c3d`` trial's markers
            (:func:`tsmc.io.c3d.parse_rotation`, e.g. ``x:-90``); ``None``: as recorded.
        opt: Settings of the optimisation solver (also the first frame of TSDIK).
    """

    method: str = "tsdik"
    t0: float | None = None
    t1: float | None = None
    constraint_model: str = "A"
    filter_hz: float | None = DEFAULT_FILTER_HZ
    marker_filter_hz: float | None = None
    times: str = "auto"
    max_gap: float = 0.1
    rotate: str | None = None
    opt: OptIkConfig = field(default_factory=OptIkConfig)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise UnknownNameError("IK method", str(self.method), METHODS)
        if self.times not in TIMES:
            raise UnknownNameError("frame-time mode", str(self.times), TIMES)
        for name in ("t0", "t1"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise InputError(f"{name} must be a finite time [s], got {value!r}")
        for name in ("filter_hz", "marker_filter_hz"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise InputError(f"the {name} cutoff must be > 0 Hz, got {value!r}")
        if not (math.isfinite(self.max_gap) and self.max_gap >= 0.0):
            raise InputError(f"max_gap must be >= 0 s, got {self.max_gap!r}")


# ----------------------------------------------------------------------------- inputs


def output_coordinates(model: mujoco.MjModel) -> tuple[str, ...]:
    """Joints written to ``_ik.mot``: every hinge and slide that is an OpenSim coordinate.

    Converted models list their derived joints (SpatialTransform axes that are functions of
    a coordinate) and their coupled coordinates in the custom text
    ``tsmc_dependent_joints``; the derived ones are in joint group 3 and are left out.
    Ball and free joints have no OpenSim coordinate and are left out too.
    """
    listed = set(custom_text(model, DEPENDENT_TEXT).split())
    scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    names = []
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if not name or int(model.jnt_type[j]) not in scalar:
            continue
        if name in listed and int(model.jnt_group[j]) == DEPENDENT_GROUP:
            continue
        names.append(name)
    return tuple(names)


def _ignored_settings(setup: IkSetup) -> list[str]:
    """Report lines for the settings of ``setup`` that tsmc does not read or not apply."""
    given = [("constraint_weight", math.isfinite(setup.constraint_weight),
              "the model's constraints are enforced exactly"),
             ("accuracy", setup.accuracy != 1e-5, "TSDIK's own tolerances apply"),
             ("output_motion_file", setup.output_motion_file is not None, OWN_OUTPUT_NAMES)]
    notes = list(ignored_notes(setup.source, setup.ignored))
    for tag, present, reason in given:
        if present:
            notes += ignored_notes(setup.source, (tag,), reason=reason)
    return notes


def _setup_weights(
    setup: IkSetup, model_markers: Mapping[str, int]
) -> dict[str, float]:
    weights = {t.name: (t.weight if t.apply else 0.0) for t in setup.marker_tasks}
    absent = [name for name, w in weights.items() if w > 0.0 and name not in model_markers]
    if absent:
        shown = ", ".join(list(model_markers)[:12]) + (", …" if len(model_markers) > 12 else "")
        raise InputError(
            f"{setup.source}: the setup names markers the model does not have: "
            f"{', '.join(absent)}; model markers: {shown}"
        )
    return weights


def _coordinate_terms(setup: IkSetup | None, model: mujoco.MjModel) -> list[CoordinateTerm]:
    if setup is None:
        return []
    default = default_qpos(model)
    joints = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    terms = []
    for task in setup.coordinate_tasks:
        if not task.apply or task.weight == 0.0:
            continue
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, task.name)
        if jid < 0:
            raise UnknownNameError("coordinate", task.name, joints, where=str(setup.source))
        if task.value_type == "from_file":
            raise InputError(
                f"{setup.source}: coordinate task '{task.name}' takes its value from a "
                "coordinate file, which tsmc ik does not read; valid value types here: "
                "default_value, manual_value"
            )
        if task.value_type == "manual_value":
            target = task.value
        else:
            scale = coordinate_scale(model, task.name)
            target = float(default[model.jnt_qposadr[jid]]) / scale
        terms.append(CoordinateTerm(task.name, task.weight, target))
    return terms


def _filtered(time: NDArray, targets: NDArray, cutoff: float, max_gap: float) -> NDArray:
    out = np.empty_like(targets)
    for k in range(targets.shape[1]):
        x, _, _ = PositionSpline(time, targets[:, k], max_gap=max_gap, cutoff_hz=cutoff)(time)
        out[:, k] = x
    return out


# ----------------------------------------------------------------------------- goals


def filtered_motion(model: mujoco.MjModel, time: NDArray[np.float64],
                    qpos: NDArray[np.float64], cutoff_hz: float) -> NDArray[np.float64]:
    """``(T, nq)`` the motion ``qpos`` low-passed by OpenSim's kinematics filter
    (:func:`tsmc.io.filters.lowpass_iir`) column by column, the four components of each
    ball or free joint's quaternion renormalised (hemisphere-aligned to the previous
    frame first, so that q and −q do not cancel)."""
    qpos = np.array(qpos, dtype=np.float64)
    free, ball = mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL
    quaternions = [int(model.jnt_qposadr[j]) + (3 if model.jnt_type[j] == free else 0)
                   for j in range(model.njnt) if model.jnt_type[j] in (free, ball)]
    for adr in quaternions:
        quat = qpos[:, adr:adr + 4]
        flips = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0.0, -1.0, 1.0))
        quat[1:] *= flips[:, None]
    out = lowpass_iir(time, qpos, cutoff_hz)
    for adr in quaternions:
        out[:, adr:adr + 4] /= np.linalg.norm(out[:, adr:adr + 4], axis=1, keepdims=True)
    return out


def _kinematic_goals(
    problem, model: mujoco.MjModel, plans, tsdik_config: TsdikConfig, time: NDArray,
    qpos: NDArray, max_gap: float, source: str, method: str, frame_source: str,
    filter_hz: float | None,
) -> GoalSet:
    """Goals of the marker and coordinate tasks from the solved kinematics (splines → v, a),
    low-passed first at ``filter_hz`` (:func:`filtered_motion`; ``None``: as solved).

    The tasks are TSDIK's (:func:`tsmc.pipelines.tsdik_goals.task_spec`,
    :func:`~tsmc.pipelines.tsdik_goals.coordinate_specs`): the marker task plans, then one
    ``<joint>_coordinate`` task per coordinate of ``tsdik_config``.
    """
    bodies = list(dict.fromkeys(p.body for p in plans if p.type != PositionTask.kind))
    sites = list(dict.fromkeys(p.site for p in plans if p.type == PositionTask.kind))
    body_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
    site_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites]
    n = time.size
    if filter_hz is not None:
        qpos = filtered_motion(model, time, qpos, filter_hz)
    site_pos = np.empty((n, len(sites), 3))
    body_pos = np.empty((n, len(bodies), 3))
    body_quat = np.empty((n, len(bodies), 4))
    data = problem.data
    for k, q in enumerate(qpos):
        problem.kinematics(q)
        site_pos[k] = data.site_xpos[site_ids]
        body_pos[k] = data.xpos[body_ids]
        body_quat[k] = data.xquat[body_ids]
    coordinate_tasks = coordinate_specs(plans, tsdik_config)
    adrs = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, spec.target)]
            for spec in coordinate_tasks]
    # one spline through every position and coordinate series (the solved motion has no
    # gaps): site positions, body positions, then the coordinates
    stacked = np.hstack([site_pos.reshape(n, -1), body_pos.reshape(n, -1), qpos[:, adrs]])
    px, pv, pa = PositionSpline(time, stacked, max_gap=max_gap)(time)
    site_col = {name: slice(3 * k, 3 * k + 3) for k, name in enumerate(sites)}
    body_col = {name: slice(3 * (len(sites) + k), 3 * (len(sites) + k) + 3)
                for k, name in enumerate(bodies)}
    tasks = []
    for plan in plans:
        spec = task_spec(plan, tsdik_config)
        if plan.type == PositionTask.kind:
            cols = site_col[plan.site]
            x, v, a = px[:, cols], pv[:, cols], pa[:, cols]
        else:
            quat, w, alpha = OrientationSpline(time, body_quat[:, bodies.index(plan.body)],
                                               max_gap=max_gap)(time)
            if plan.type == OrientationTask.kind:
                x, v, a = quat, w, alpha
            else:
                cols = body_col[plan.body]
                x = np.hstack([quat, px[:, cols]])
                v, a = np.hstack([w, pv[:, cols]]), np.hstack([alpha, pa[:, cols]])
        tasks.append(TaskGoals(spec, x, v, a))
    first = 3 * (len(sites) + len(bodies))
    for k, spec in enumerate(coordinate_tasks):
        col = slice(first + k, first + k + 1)
        tasks.append(TaskGoals(spec, px[:, col], pv[:, col], pa[:, col]))
    metadata = {"source": source, "method": method, "goals": "task values of the solved motion",
                "frame_times": frame_source}
    if filter_hz is not None:
        metadata["filter_hz"] = repr(filter_hz)
    if tsdik_config.filter_hz is not None:
        metadata["marker_filter_hz"] = repr(tsdik_config.filter_hz)
    return GoalSet(time.copy(), tuple(tasks), metadata)


# ----------------------------------------------------------------------------- run


def run_ik(
    model_path: str | Path | mujoco.MjModel,
    trial: str | Path | MarkerTrajectory,
    *,
    setup: str | Path | IkSetup | None = None,
    config: IkConfig = IkConfig(),
    progress: Progress | None = None,
) -> IkRun:
    """Solve the IK of ``trial`` on the model (see :mod:`tsmc.pipelines.ik`); nothing is written.

    Args:
        model_path: MJCF or ``.osim`` model (:func:`tsmc.model.loading.load_model_any`),
            or a loaded MuJoCo model (named ``<MjModel>`` in the outputs).
        trial: The ``.trc`` or ``.c3d`` file, or markers already read (positions in metres; named by
            their header's file name, as OpenSim writes it into a TRC file).
        setup: Optional OpenSim IK setup file, or one read (weights, coordinate tasks,
            time range).
        config: Settings; ``config.t0``/``t1`` override the setup's time range.
        progress: Optional ``progress(done, total)`` over the frames.

    Returns:
        The frozen :class:`~tsmc.pipelines.ik_outputs.IkRun`; its ``started`` is the
        ``time.perf_counter()`` at the call, from which
        :func:`~tsmc.pipelines.ik_outputs.write_ik` measures ``wall_s``.

    Raises:
        TsmcError: Bad input (listed in :mod:`tsmc.pipelines.ik`), unreadable files, a
            failed solve.
    """
    started = tick = _time.perf_counter()
    if isinstance(model_path, mujoco.MjModel):
        model, model_path = model_path, Path("<MjModel>")
    else:
        model_path = Path(model_path)
        model = load_model_any(model_path)
    if isinstance(trial, MarkerTrajectory):
        markers, trial = trial, Path(trial.header.file_name or "markers.trc")
        if markers.units != "m":
            raise InputError(f"{trial.name}: marker positions must be in metres, got "
                             f"'{markers.units}' (read_trc converts them)")
    else:
        trial = Path(trial)
        markers = (read_c3d_markers(trial, rotation=parse_rotation(config.rotate))
                   if trial.suffix.lower() == ".c3d" else read_trc(trial))
    timing = frame_times(markers, mode=config.times)
    markers = timing.apply(markers)
    ik_setup = setup if isinstance(setup, IkSetup) or setup is None else read_ik_setup(setup)
    source = trial.name
    model_markers = model_marker_sites(model)
    if not model_markers:
        raise InputError(f"{model_path}: the model has no marker sites (sites that no "
                         "tendon passes through, named as the trial's markers)")
    weights = _setup_weights(ik_setup, model_markers) if ik_setup is not None else None
    match = match_markers(model, markers.labels, weights=weights, source=source)
    t_setup = ik_setup.time_range if ik_setup is not None else (-math.inf, math.inf)
    t0 = config.t0 if config.t0 is not None else t_setup[0]
    t1 = config.t1 if config.t1 is not None else t_setup[1]
    t0 = float(markers.time[0]) if not math.isfinite(t0) else t0
    t1 = float(markers.time[-1]) if not math.isfinite(t1) else t1
    rows = frame_rows(markers.time, t0, t1, source=source, tolerance=_TIME_TOLERANCE)
    time = markers.time[rows]
    targets = markers.positions[rows][:, list(match.trc_columns)]
    never = [n for k, n in enumerate(match.names) if not np.isfinite(targets[:, k]).all(1).any()]
    if never:
        raise InputError(
            f"{source}: markers missing in every frame of [{time[0]:g}, {time[-1]:g}] s: "
            f"{', '.join(never)} (give them weight 0 in a setup, or choose another range)"
        )
    for cutoff in (config.filter_hz, config.marker_filter_hz):
        check_cutoff(cutoff, sampling_rate(time), source=source)
    terms = _coordinate_terms(ik_setup, model)
    problem = build_problem(model, sites=match.names, weights=match.weights,
                            coordinate_terms=terms)
    notes = match.notes()
    if ik_setup is not None:
        notes += _ignored_settings(ik_setup)
    targets_used = targets if config.marker_filter_hz is None else _filtered(
        time, targets, config.marker_filter_hz, config.max_gap)
    for k, name in enumerate(match.names):
        missing = int((~np.isfinite(targets[:, k]).all(1)).sum())
        if missing:
            notes.append(f"marker {name} missing in {missing} of {time.size} frames")
    timings = {"read": _time.perf_counter() - tick}

    tick = _time.perf_counter()
    tsdik_config = TsdikConfig(constraint_model=config.constraint_model,
                               filter_hz=config.marker_filter_hz, max_gap=config.max_gap,
                               coordinates={t.joint: (t.target, t.weight) for t in terms})
    # the task set TSDIK uses: both methods write its goals
    plans = task_plans(model, group_markers(model, match), tsdik_config)
    if config.method == "opt":
        result = solve_trajectory(problem, targets_used, config=config.opt, progress=progress)
        qpos, iterations = result.qpos, result.iterations
        violation = result.constraint_violation_max
        if not result.converged.all():
            bad = np.flatnonzero(~result.converged)
            notes.append(f"optimisation did not converge in {bad.size} frames (first at "
                         f"t = {time[bad[0]]:.4g} s); their solution is the best iterate")
        task_errors = None
    else:
        qpos, iterations, violation, _, task_errors, tsdik_notes, tsdik_timings = (
            _run_tsdik(model, markers, problem, targets_used[0], time, weights, match,
                       config, tsdik_config, progress)
        )
        notes += tsdik_notes
        timings.update({f"tsdik_{k}": v for k, v in tsdik_timings.items()})
    goals = _kinematic_goals(problem, model, plans, tsdik_config, time, qpos, config.max_gap,
                             source, config.method, timing.used, config.filter_hz)
    if task_errors is None:
        task_errors = {t.spec.name: 0.0 for t in goals.tasks}
        notes.append("opt tracks markers, not tasks: its task errors are zero by construction")
    notes.append("the goals file holds the task values of the solved motion (reachable "
                 "goals for tsmc cmc); the markers themselves are in the trial")
    timings["solve"] = _time.perf_counter() - tick

    tick = _time.perf_counter()
    model_positions = np.array([problem.site_positions(q) for q in qpos])
    errors = marker_errors(time, match.names, model_positions, targets)
    names = output_coordinates(model)
    derived = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, e.joint1)
               for e in joint_equalities(model)]
    left_out = [n for n in derived if n not in names]
    if left_out:
        notes.append(f"{len(left_out)} derived joints are not OpenSim coordinates and are not "
                     "written: " + ", ".join(left_out))
    columns = {}
    for name in names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        columns[name] = qpos[:, model.jnt_qposadr[jid]] / coordinate_scale(model, name)
    scaled = [n for n in names if coordinate_scale(model, n) != 1.0]
    if scaled:
        notes.append("coordinates whose joint carries a multiple of the coordinate "
                     "(written as the coordinate's value, in radians as OpenSim writes "
                     "Coupled coordinates): " + ", ".join(scaled))
    coordinates = pd.DataFrame(columns, index=pd.Index(time.copy(), name="time"))
    rotational = tuple(n for n in rotational_coordinates(model) if n in columns)
    timings["errors"] = _time.perf_counter() - tick
    return IkRun(
        method=config.method, trial=trial, model=model_path, time=time.copy(), qpos=qpos,
        coordinates=coordinates, rotational=rotational, errors=errors, goals=goals,
        task_errors=MappingProxyType(dict(task_errors)), notes=tuple(notes),
        constraint_violation_max=float(violation), timings=MappingProxyType(timings),
        iterations=np.asarray(iterations, dtype=np.int64), started=started,
        frame_times=timing, filter_hz=config.filter_hz,
        marker_filter_hz=config.marker_filter_hz,
    )


def _run_tsdik(model, markers: MarkerTrajectory, problem, first_targets, time, weights,
               match: MarkerMatch, config: IkConfig, tsdik_config: TsdikConfig,
               progress: Progress | None):
    first = solve_frame(problem, first_targets, default_qpos(model),
                        max_iterations=config.opt.first_iterations, config=config.opt)
    if progress is not None:
        progress(0, time.size)
    result = run_tsdik(model, markers, q0=first.qpos, t0=float(time[0]), t1=float(time[-1]),
                       weights=weights, config=tsdik_config)
    if result.time.size != time.size or not np.allclose(result.time, time, atol=1e-9):
        raise InputError("TSDIK returned other frame times than the trial's range")
    if progress is not None:
        progress(time.size, time.size)
    iterations = np.zeros(time.size, dtype=np.int64)
    iterations[0] = first.iterations
    task_errors = {}
    for name, err in result.task_errors.items():
        norms = np.linalg.norm(err, axis=1)
        task_errors[name] = float(np.sqrt(np.nanmean(norms**2))) if np.isfinite(norms).any() \
            else math.nan
    matched = set(match.notes())  # already in run_ik's notes
    notes = [n for n in result.notes if n not in matched]
    return (result.qpos, iterations, result.constraint_violation_max, result.goals,
            task_errors, notes, dict(result.timings))

