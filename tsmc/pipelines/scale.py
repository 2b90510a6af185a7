"""``tsmc scale``: OpenSim's ScaleTool — scale a generic model to a subject, place markers.

:func:`run_scale` follows the steps of a ``ScaleTool`` setup (:mod:`tsmc.io.scale_setup`):

1. The generic ``.osim`` gets the marker set file's markers (replacing its own); without
   a marker set file its own markers are used.
2. **Measurements.** For each marker pair the experimental distance, averaged over the
   frames of the scaling time range where both markers are present, is divided by the
   distance of the model markers in the generic model's default pose; a measurement's
   factor is the mean of its pairs' ratios and applies to the axes its ``BodyScale``\\s
   name. **Manual scales** set a body's three factors. The steps run in the
   ``scaling_order``; a later step overwrites an earlier one for the same body. Bodies
   not named keep 1.
3. The geometry and the masses are scaled (:mod:`tsmc.osim.scale_model`); each muscle's
   optimal fibre length and tendon slack length are multiplied by its path length in the
   scaled model over that in the generic model, both in the default pose (path lengths of
   the converted MJCF tendons).
4. **Marker placement.** The static trial's markers, averaged over the placer's time
   range, are fitted by one frame of IK (:func:`tsmc.pipelines.ik.run_ik`, ``opt``) with
   the setup's marker weights and coordinate tasks; then every marker that is not
   ``fixed`` and was measured is moved, in its body's frame, onto the experimental
   position. ``max_marker_movement`` only checks the averaged frames (a note names each
   marker that moves more, as OpenSim warns); model markers the static trial does not
   name are left out of the placed model, as OpenSim's MarkerPlacer deletes them.

Nothing is written here; :func:`tsmc.pipelines.scale_outputs.write_scale` writes the run.
"""

from __future__ import annotations

import math
import tempfile
import time as _time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.ignored import ignored_notes
from tsmc.io.marker_trajectory import METRES_PER_UNIT, MarkerTrajectory
from tsmc.io.scale_setup import ScaleSetup, read_scale_setup
from tsmc.io.setups import IkSetup
from tsmc.io.trc import read_trc
from tsmc.model.coupling import default_qpos
from tsmc.model.loading import load_mjcf_text
from tsmc.osim.scale_model import (
    GROUND,
    MarkerSpec,
    bodies,
    read_marker_set,
    remove_markers,
    replace_markers,
    scale_geometry,
    scale_masses,
    scale_muscle_lengths,
    set_marker_locations,
)
from tsmc.pipelines.ik import IkConfig, run_ik


@dataclass(frozen=True, eq=False)
class ScaleRun:
    """The result of :func:`run_scale`.

    Attributes:
        setup: the setup.
        body_factors: ``(3,)`` scale factors by body, ``ground`` first, in body order.
        measured: each applied measurement's factor, by name.
        muscle_ratios: path-length ratio (scaled / generic) by muscle.
        masses: [kg] body masses of the scaled model, by body.
        scaled_osim: the scaled model's ``.osim`` text (markers not moved).
        placed_osim: the model with the markers placed, or ``None`` without placement.
        mjcf: the MJCF of the final model (placed when there is placement).
        static_pose: ``(1, C)`` the placement IK's coordinates (rad, m), or ``None``.
        rotational: the rotational columns of ``static_pose``.
        marker_errors: [m] distance of each model marker from the experimental one after
            the IK (before the markers are moved), by marker.
        moved: [m] how far each placed marker moved, by marker.
        notes: names the setup gives that the model does not have, and similar.
        wall_s: [s] wall time.
    """

    setup: ScaleSetup
    body_factors: dict[str, NDArray[np.float64]]
    measured: dict[str, float]
    muscle_ratios: dict[str, float]
    masses: dict[str, float]
    scaled_osim: str
    placed_osim: str | None
    mjcf: str
    static_pose: pd.DataFrame | None
    rotational: tuple[str, ...]
    marker_errors: dict[str, float]
    moved: dict[str, float]
    notes: tuple[str, ...]
    wall_s: float


def _compile(root: ET.Element, folder: Path, name: str) -> tuple[str, mujoco.MjModel]:
    """The MJCF text and model of an ``.osim`` tree (converted through the cache)."""
    path = folder / name
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)
    xml = load_mjcf_text(path)
    return xml, mujoco.MjModel.from_xml_string(xml)


def _posed(model: mujoco.MjModel, qpos: NDArray[np.float64]) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)
    return data


def _body_pose(model: mujoco.MjModel, data: mujoco.MjData, body: str
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        valid = [model.body(b).name for b in range(model.nbody)]
        raise UnknownNameError("body", body, valid)
    return data.xpos[bid].copy(), data.xmat[bid].reshape(3, 3).copy()


def _marker_ground(model, data, marker: MarkerSpec) -> NDArray[np.float64]:
    p_body, R_ground_body = _body_pose(model, data, marker.body)
    return p_body + R_ground_body @ np.asarray(marker.location)


def measurement_factors(setup: ScaleSetup, markers: MarkerTrajectory,
                        model_points: dict[str, NDArray[np.float64]], notes: list[str]
                        ) -> dict[str, float]:
    """Each applied measurement's factor (see :mod:`tsmc.pipelines.scale`).

    Args:
        setup: the setup.
        markers: the scaling trial in metres.
        model_points: ``(3,)`` [m] model marker positions in the default pose.
        notes: where skipped pairs are reported.
    """
    rows = (markers.time >= setup.scaling_time_range[0] - 1e-9) & (
        markers.time <= setup.scaling_time_range[1] + 1e-9)
    if not rows.any():
        raise InputError(f"{setup.source}: no frame of {markers.header.file_name} in the "
                         f"time range {setup.scaling_time_range}")
    factors = {}
    for measurement in setup.measurements:
        if not measurement.apply:
            continue
        ratios = []
        for a, b in measurement.marker_pairs:
            missing = [n for n in (a, b) if n not in model_points or n not in markers.labels]
            if missing:
                notes.append(f"measurement {measurement.name}: pair {a}-{b} skipped, "
                             f"{', '.join(missing)} not in the model and the trial")
                continue
            gap = markers.marker(a)[rows] - markers.marker(b)[rows]
            distances = np.linalg.norm(gap, axis=1)
            distances = distances[np.isfinite(distances)]
            model_distance = float(np.linalg.norm(model_points[a] - model_points[b]))
            if distances.size == 0 or model_distance == 0.0:
                notes.append(f"measurement {measurement.name}: pair {a}-{b} skipped, "
                             "not measured in the time range")
                continue
            ratios.append(float(distances.mean()) / model_distance)
        if not ratios:
            raise InputError(f"{setup.source}: measurement '{measurement.name}' has no "
                             "usable marker pair")
        factors[measurement.name] = float(np.mean(ratios))
    return factors


def body_scale_factors(setup: ScaleSetup, body_names: list[str], measured: dict[str, float],
                       notes: list[str]) -> dict[str, NDArray[np.float64]]:
    """``(3,)`` factors for ``ground`` and every body, from the steps in order."""
    factors = {name: np.ones(3) for name in [GROUND, *body_names]}
    for step in setup.scaling_order:
        if step == "measurements":
            for measurement in setup.measurements:
                if measurement.name not in measured:
                    continue
                for body, axes in measurement.body_axes:
                    if body not in factors:
                        notes.append(f"measurement {measurement.name}: body {body} is "
                                     "not in the model")
                        continue
                    for axis in axes:
                        factors[body]["XYZ".index(axis)] = measured[measurement.name]
        else:
            for scale in setup.manual_scales:
                if not scale.apply:
                    continue
                if scale.segment not in factors:
                    notes.append(f"manual scale: body {scale.segment} is not in the model")
                    continue
                factors[scale.segment] = np.array(scale.scales, dtype=np.float64)
    return factors


def static_markers(setup: ScaleSetup, notes: list[str] | None = None) -> MarkerTrajectory:
    """The placer's markers averaged over its time range, as a two-frame trajectory
    (both frames the mean).

    With ``setup.max_marker_movement`` set, each marker whose largest per-axis range
    (max − min of x, y or z over the averaged frames, in the trial file's units, as
    OpenSim's ``MarkerData::averageFrames`` measures it) exceeds it gets a note appended
    to ``notes``; the mean is used all the same.
    """
    source = setup.placer_marker_file or setup.scaling_marker_file
    if source is None:
        raise InputError(f"{setup.source}: the MarkerPlacer names no marker_file")
    trial = read_trc(source)
    t0, t1 = setup.placer_time_range
    rows = (trial.time >= t0 - 1e-9) & (trial.time <= t1 + 1e-9)
    if not rows.any():
        raise InputError(f"{source}: no frame in the placer's time range [{t0}, {t1}] s")
    window = trial.positions[rows]
    limit = setup.max_marker_movement
    if limit is not None and notes is not None:
        missing = np.isnan(window)
        spread = (np.where(missing, -np.inf, window).max(axis=0)
                  - np.where(missing, np.inf, window).min(axis=0)).max(axis=1)
        spread = spread / METRES_PER_UNIT[trial.header.units]  # (M,) in the file's units
        notes.extend(f"static trial: marker {name} moves {spread[k]:.4g} "
                     f"{trial.header.units} over [{t0}, {t1}] s (max_marker_movement "
                     f"{limit:g}); averaged all the same"
                     for k, name in enumerate(trial.labels) if spread[k] > limit)
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(window, axis=0)
    t = float(trial.time[rows][0])
    step = 1.0 / trial.header.data_rate if trial.header.data_rate > 0 else 0.01
    # the IK solves frame ranges of two or more frames: the mean twice
    return MarkerTrajectory(np.array([t, t + step]), np.array([1, 2]), trial.labels,
                            np.stack([mean, mean]), "m", trial.header)


def run_scale(setup_path: str | Path) -> ScaleRun:
    """Run the ScaleTool setup ``setup_path`` (see :mod:`tsmc.pipelines.scale`).

    Raises:
        TsmcError: unreadable or inconsistent inputs, a failed IK.
    """
    started = _time.perf_counter()
    setup = read_scale_setup(setup_path)
    notes: list[str] = list(ignored_notes(setup.source, setup.ignored))
    root = ET.parse(setup.model_file).getroot()
    if setup.marker_set_file:
        markers = read_marker_set(setup.marker_set_file)
        if markers:
            replace_markers(root, markers)
    else:  # the generic model's own markers
        markers = read_marker_set(setup.model_file) if root.find(
            "Model/MarkerSet") is not None else ()
    body_names = list(bodies(root))
    with tempfile.TemporaryDirectory(prefix="tsmc-scale-") as folder:
        _, generic = _compile(root, Path(folder), "generic.osim")
        q0 = default_qpos(generic)
        data = _posed(generic, q0)
        points = {m.name: _marker_ground(generic, data, m) for m in markers}
        lengths0 = {generic.tendon(k).name: float(data.ten_length[k])
                    for k in range(generic.ntendon)}
        measured: dict[str, float] = {}
        if setup.scaling_apply and "measurements" in setup.scaling_order:
            if setup.scaling_marker_file is None:
                raise InputError(f"{setup.source}: measurements need the ModelScaler's "
                                 "marker_file")
            measured = measurement_factors(setup, read_trc(setup.scaling_marker_file),
                                           points, notes)
        factors = body_scale_factors(setup, body_names, measured, notes) \
            if setup.scaling_apply else {name: np.ones(3) for name in [GROUND, *body_names]}
        scale_geometry(root, factors)
        scale_masses(root, factors, mass=setup.mass,
                     preserve_mass_distribution=setup.preserve_mass_distribution)
        _, scaled = _compile(root, Path(folder), "scaled_geometry.osim")
        data = _posed(scaled, default_qpos(scaled))
        ratios = {scaled.tendon(k).name: float(data.ten_length[k]) / lengths0[
            scaled.tendon(k).name] for k in range(scaled.ntendon)
            if lengths0.get(scaled.tendon(k).name, 0.0) > 0.0}
        scale_muscle_lengths(root, ratios)
        scaled_text = ET.tostring(root, encoding="unicode")
        masses = {name: float(body.findtext("mass") or 0.0) for name, body in
                  bodies(root).items()}
        pose, rotational, errors, moved, placed = None, (), {}, {}, None
        if setup.placer_apply and markers:  # muscle lengths do not change the kinematics
            pose, rotational, errors, moved = _place_markers(setup, scaled, markers, root,
                                                             notes)
            placed = ET.tostring(root, encoding="unicode")
        mjcf, _ = _compile(root, Path(folder), "final.osim")
    return ScaleRun(setup, factors, measured, ratios, masses, scaled_text, placed, mjcf,
                    pose, rotational, errors, moved, tuple(notes),
                    _time.perf_counter() - started)


def _place_markers(setup: ScaleSetup, model: mujoco.MjModel,
                   markers: tuple[MarkerSpec, ...], root: ET.Element, notes: list[str]):
    """Fit the static pose, move the unfixed markers and drop those the static trial
    does not name (changes ``root``)."""
    frame = static_markers(setup, notes)
    ik_setup = IkSetup(source=setup.source, name=setup.name, model_file=setup.model_file,
                       model_file_raw="", marker_file=frame.header.file_name and Path(
                           frame.header.file_name), marker_file_raw="",
                       output_motion_file=None, output_motion_file_raw="",
                       time_range=(-math.inf, math.inf), constraint_weight=math.inf,
                       accuracy=1e-5, marker_tasks=setup.marker_tasks,
                       coordinate_tasks=setup.coordinate_tasks)
    run = run_ik(model, frame, setup=ik_setup,
                 config=IkConfig(method="opt", filter_hz=None, times="column"))
    data = _posed(model, run.qpos[0])
    measured = {name: frame.positions[0, k] for k, name in enumerate(frame.labels)
                if np.isfinite(frame.positions[0, k]).all()}
    errors, moved, locations = {}, {}, {}
    for marker in markers:
        if marker.name not in measured:
            continue
        p_exp = measured[marker.name]
        p_body, R_ground_body = _body_pose(model, data, marker.body)
        scaled_location = _scaled_location(root, marker.name)
        p_model = p_body + R_ground_body @ scaled_location
        errors[marker.name] = float(np.linalg.norm(p_model - p_exp))
        if marker.fixed:
            continue
        target = R_ground_body.T @ (p_exp - p_body)
        locations[marker.name] = target
        moved[marker.name] = float(np.linalg.norm(target - scaled_location))
    set_marker_locations(root, locations)
    absent = [m.name for m in markers if m.name not in frame.labels]
    if absent:
        remove_markers(root, absent)
        source = setup.placer_marker_file or setup.scaling_marker_file
        notes.append(f"markers not in the static trial {source}, left out of the placed "
                     f"model: {', '.join(absent)}")
    return run.coordinates, run.rotational, errors, moved


def _scaled_location(root: ET.Element, name: str) -> NDArray[np.float64]:
    for node in root.iter("Marker"):
        if node.get("name") == name:
            return np.array(node.findtext("location").split(), dtype=np.float64)
    raise UnknownNameError("marker", name, [n.get("name", "") for n in root.iter("Marker")])


__all__ = ["ScaleRun", "body_scale_factors", "measurement_factors", "run_scale",
           "static_markers"]
