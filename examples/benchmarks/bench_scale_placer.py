"""Benchmark: OpenSim 4.6's marker placement against tsmc's and the shipped model's.

Two comparisons on ``gait2354/subject01_Setup_Scale.xml``, run on copies of the setup's
files in a temporary folder (OpenSim writes beside its setup):

1. OpenSim 4.6's ``ScaleTool`` with the setup as given and with its IK coordinate tasks
   switched off (``<apply> false``), and ``tsmc scale`` (``run_scale``) with them off,
   each against the shipped ``subject01_simbody.osim``.
2. For both setups, OpenSim's MarkerPlacer step re-run through OpenSim's Python API on
   OpenSim's scaled model (``subject01_scaledOnly.osim``), as
   ``MarkerPlacer::processModel`` does it (static frames averaged with ``averageRow``, the
   setup's marker weights and coordinate references, ``InverseKinematicsSolver.assemble``
   from the default pose, markers moved onto the averaged positions), at IK accuracies
   from OpenSim's default (1e-4) down to 1e-8, against tsmc's placed markers of the same
   setup and against the shipped model; for the setup as given also started from tsmc's
   static pose instead of the default one.

Distances are per marker [mm], reported as the largest of the four torso markers (placed
by the three lumbar angles alone) and the largest of the others; the objective is the
placer's weighted sum of squared marker errors [m²] plus the coordinate tasks' weighted
squared errors [rad²] at the solved pose.

Run: ``python examples/benchmarks/bench_scale_placer.py``; the last stdout line is one
JSON object.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import opensim

from tsmc.pipelines.scale import run_scale

ROOT = Path(__file__).resolve().parents[2]
SETUP_FILES = ("subject01_Setup_Scale.xml", "gait2354_simbody.osim",
               "gait2354_Scale_MarkerSet.xml", "subject01_static.trc")
TORSO = ("Top.Head", "Sternum", "R.Acromium", "L.Acromium")
ACCURACIES = (None, 1e-5, 1e-6, 1e-7, 1e-8)  # None: OpenSim's default (1e-4)


def _gait() -> Path:
    return Path(os.environ.get("TSMC_SHARED_DATA", ROOT.parent / "shared" / "data")) / "gait2354"


def _markers(root: ET.Element) -> dict[str, np.ndarray]:
    return {m.get("name"): np.array(m.findtext("location").split(), float)
            for m in root.iter("Marker")}


def _distances(ours: dict, theirs: dict) -> dict[str, float]:
    """Largest distance [mm] of the torso markers and of the others."""
    d = {n: 1e3 * float(np.linalg.norm(ours[n] - p)) for n, p in theirs.items()}
    return {"torso_mm": max(d[n] for n in TORSO),
            "others_mm": max(v for n, v in d.items() if n not in TORSO)}


def _copy(folder: Path, coordinate_tasks: bool) -> Path:
    folder.mkdir()
    for name in SETUP_FILES:
        shutil.copy(_gait() / name, folder)
    setup = folder / SETUP_FILES[0]
    if not coordinate_tasks:
        tree = ET.parse(setup)
        for task in tree.getroot().iter("IKCoordinateTask"):
            task.find("apply").text = "false"
        tree.write(setup)
    return setup


def _tasks(setup: Path):
    root = ET.parse(setup).getroot()
    weights = {t.get("name"): float(t.findtext("weight")) for t in root.iter("IKMarkerTask")
               if t.findtext("apply").strip() == "true"}
    coordinates = [(t.get("name"), float(t.findtext("weight")), t.findtext("value_type").strip(),
                    float(t.findtext("value"))) for t in root.iter("IKCoordinateTask")
                   if t.findtext("apply").strip() == "true"]
    t0, t1 = (float(v) for v in root.find(".//MarkerPlacer/time_range").text.split())
    return weights, coordinates, t0, t1


def _opensim_placer(model_path: Path, setup: Path, accuracy: float | None,
                    initial: dict[str, float] | None = None):
    """OpenSim's placer step: placed marker locations by name and the objective.

    ``initial`` (rad, m by coordinate) replaces the default pose the IK starts from; the
    ``default_value`` coordinate tasks keep the model's default values as targets."""
    weights, coordinate_tasks, t0, t1 = _tasks(setup)
    model = opensim.Model(str(model_path))
    table = opensim.TimeSeriesTableVec3(str(setup.parent / SETUP_FILES[3]))
    mean = table.averageRow(t0, t1)
    for row in range(table.getNumRows() - 1, -1, -1):
        table.removeRowAtIndex(row)
    to_m = 1e-3 if table.getTableMetaDataString("Units") == "mm" else 1.0
    table.appendRow(t0, opensim.RowVectorVec3(
        [opensim.Vec3(*(to_m * mean[k][i] for i in range(3))) for k in range(mean.size())]))
    table.removeTableMetaDataKey("Units")
    table.addTableMetaDataString("Units", "m")
    state = model.initSystem()
    state.setTime(t0)
    marker_weights = opensim.SetMarkerWeights()
    for name, weight in weights.items():
        marker_weights.cloneAndAppend(opensim.MarkerWeight(name, weight))
    references = opensim.SimTKArrayCoordinateReference()
    coordinates = model.getCoordinateSet()
    targets = {}
    for name, weight, value_type, value in coordinate_tasks:
        targets[name] = value if value_type == "manual_value" else \
            coordinates.get(name).getValue(state)
        reference = opensim.CoordinateReference(name, opensim.Constant(targets[name]))
        reference.setWeight(weight)
        references.push_back(reference)
    solver = opensim.InverseKinematicsSolver(
        model, opensim.MarkersReference(table, marker_weights), references, float("inf"))
    for name, value in (initial or {}).items():
        coordinates.get(name).setValue(state, value, False)
    if accuracy is not None:
        solver.setAccuracy(accuracy)
    solver.assemble(state)
    model.realizePosition(state)
    squared = opensim.SimTKArrayDouble()
    solver.computeCurrentSquaredMarkerErrors(squared)
    objective = sum(weights.get(solver.getMarkerNameForIndex(k), 1.0) * squared.getElt(k)
                    for k in range(squared.size()))
    objective += sum(w * (coordinates.get(n).getValue(state) - targets[n]) ** 2
                     for n, w, _, _ in coordinate_tasks)
    labels, row = list(table.getColumnLabels()), table.getRowAtIndex(0)
    placed = {}
    for k in range(model.getMarkerSet().getSize()):
        marker = model.getMarkerSet().get(k)
        if marker.getName() in labels and not marker.get_fixed():
            p = row[labels.index(marker.getName())]
            local = model.getGround().findStationLocationInAnotherFrame(
                state, opensim.Vec3(p[0], p[1], p[2]), marker.getParentFrame())
            placed[marker.getName()] = np.array([local[0], local[1], local[2]])
    return placed, float(objective)


def main() -> None:
    opensim.Logger.setLevelString("error")
    shipped = _markers(ET.parse(_gait() / "subject01_simbody.osim").getroot())
    result: dict = {"vs_shipped": {}, "opensim_accuracy_vs_tsmc": {}}
    with tempfile.TemporaryDirectory(prefix="bench-placer-") as scratch:
        for label, tasks in (("as given", True), ("coordinate tasks off", False)):
            setup = _copy(Path(scratch) / label.replace(" ", "_"), tasks)
            tsmc_run = run_scale(setup)
            opensim.ScaleTool(str(setup)).run()
            theirs = _markers(ET.parse(setup.parent / "subject01_simbody.osim").getroot())
            result["vs_shipped"][f"OpenSim 4.6, {label}"] = _distances(theirs, shipped)
            result["vs_shipped"][f"tsmc, {label}"] = _distances(
                _markers(ET.fromstring(tsmc_run.placed_osim)), shipped)
            ours = _markers(ET.fromstring(tsmc_run.placed_osim))
            starts = [(a, None, "") for a in ACCURACIES]
            if tasks:
                tsmc_pose = {k: float(v) for k, v in tsmc_run.static_pose.iloc[0].items()}
                starts += [(a, tsmc_pose, ", from tsmc's pose") for a in (None, 1e-8)]
            for accuracy, initial, start in starts:
                placed, objective = _opensim_placer(
                    setup.parent / "subject01_scaledOnly.osim", setup, accuracy, initial)
                key = f"{label}, accuracy {accuracy or 'default 1e-4'}{start}"
                result["opensim_accuracy_vs_tsmc"][key] = {
                    **_distances(placed, ours), "objective": objective,
                    "vs_shipped": _distances(placed, shipped)}
    for label, d in result["vs_shipped"].items():
        print(f"{label:36s} vs shipped: torso {d['torso_mm']:6.2f} mm, others "
              f"{d['others_mm']:5.2f} mm")
    for label, d in result["opensim_accuracy_vs_tsmc"].items():
        print(f"OpenSim placer, {label:58s} vs tsmc: torso {d['torso_mm']:6.2f} mm, others "
              f"{d['others_mm']:5.2f} mm; vs shipped: torso {d['vs_shipped']['torso_mm']:6.2f}"
              f" mm, others {d['vs_shipped']['others_mm']:5.2f} mm; objective "
              f"{d['objective']:.6f}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
