"""The outputs of ``tsmc scale``: the files OpenSim's ScaleTool writes, and a report.

:func:`write_scale` writes a :class:`~tsmc.pipelines.scale.ScaleRun` into OUTDIR, all or
none (:func:`tsmc.io.atomic.output_set`), under the names the setup gives (``<name>`` is
the ScaleTool's name; the defaults when the setup gives none are in brackets):

* the scaled model, markers not moved, ``output_model_file`` (``<name>_scaled.osim``);
* the scale factors, ``output_scale_file`` (``<name>_scaleSet_applied.xml``): one
  ``<Scale>`` per body, ground first, as OpenSim writes it;
* with marker placement: the placed model, the MarkerPlacer's ``output_model_file``
  (``<name>_placed.osim``), and the static pose, its ``output_motion_file``
  (``<name>_static_pose.mot``, coordinates, rotational ones in degrees; ``.csv`` with
  ``format='csv'``);
* the MJCF of the final model (the placed one if any), named as it with ``.xml``;
* ``<name>_marker_errors.sto``: each marker's distance from the experimental one after the
  static IK and how far it was moved [m];
* ``<name>_report.md`` and ``<name>_summary.json``.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.storage import write_storage
from tsmc.pipelines.scale import ScaleRun


def output_paths(run_name: str, setup, outdir: str | Path, *, format: str = "sto"
                 ) -> dict[str, Path]:
    """The files :func:`write_scale` writes, by role (see :mod:`tsmc.pipelines.scale_outputs`).

    Args:
        run_name: the ScaleTool's name (``subject01``).
        setup: the :class:`~tsmc.io.scale_setup.ScaleSetup`.
        outdir: the output folder.
        format: ``sto`` or ``csv`` for the static pose.
    """
    folder = Path(outdir)
    name = run_name or "model"
    paths = {
        "scaled_model": folder / Path(setup.output_model_file or f"{name}_scaled.osim").name,
        "scale_set": folder / Path(setup.output_scale_file
                                   or f"{name}_scaleSet_applied.xml").name,
    }
    final = paths["scaled_model"]
    if setup.placer_apply:
        paths["placed_model"] = folder / Path(setup.output_placed_model_file
                                              or f"{name}_placed.osim").name
        motion = Path(setup.output_motion_file or f"{name}_static_pose.mot").name
        if format == "csv":
            motion = Path(motion).with_suffix(".csv").name
        paths["static_pose"] = folder / motion
        final = paths["placed_model"]
    paths["mjcf"] = final.with_suffix(".xml")
    paths["marker_errors"] = folder / f"{name}_marker_errors.sto"
    paths["report"] = folder / f"{name}_report.md"
    paths["summary"] = folder / f"{name}_summary.json"
    return paths


def scale_set_xml(run: ScaleRun) -> str:
    """The ``ScaleSet`` document of the applied factors (OpenSim's layout)."""
    root = ET.Element("OpenSimDocument", Version="40000")
    scale_set = ET.SubElement(root, "ScaleSet", name="ScaleSet")
    objects = ET.SubElement(scale_set, "objects")
    for body, factors in run.body_factors.items():
        node = ET.SubElement(objects, "Scale")
        ET.SubElement(node, "scales").text = " " + " ".join(f"{v:.6g}" for v in factors)
        ET.SubElement(node, "segment").text = body
        ET.SubElement(node, "apply").text = "true"
    ET.SubElement(scale_set, "groups")
    ET.indent(root, space="\t")
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(root, "unicode") + "\n"


def _summary(run: ScaleRun, paths: dict[str, Path]) -> dict:
    errors = np.array(list(run.marker_errors.values()))
    return {
        "setup": str(run.setup.source),
        "subject": run.setup.name,
        "mass_kg": sum(run.masses.values()),
        "measurements": run.measured,
        "body_scale_factors": {b: [float(x) for x in f] for b, f in run.body_factors.items()},
        "markers_placed": len(run.moved),
        "marker_error_rms_m": float(np.sqrt(np.mean(errors**2))) if errors.size else None,
        "marker_error_max_m": float(errors.max()) if errors.size else None,
        "marker_moved_max_m": max(run.moved.values(), default=None),
        "muscle_length_ratio_range": [min(run.muscle_ratios.values(), default=1.0),
                                      max(run.muscle_ratios.values(), default=1.0)],
        "notes": list(run.notes),
        "wall_s": run.wall_s,
        "outputs": {role: str(path) for role, path in paths.items()},
    }


def format_report(summary: dict, run: ScaleRun) -> str:
    """The ``_report.md`` text: scale factors, masses and the marker errors."""
    lines = [f"# Scale of {summary['subject'] or 'the model'}", "",
             f"- setup: {summary['setup']}",
             f"- total mass: {summary['mass_kg']:.4f} kg", "",
             "| body | scale x | scale y | scale z | mass [kg] |", "|---|---|---|---|---|"]
    for body, factors in run.body_factors.items():
        mass = run.masses.get(body)
        shown = "" if mass is None else f"{mass:.4f}"
        lines.append(f"| {body} | " + " | ".join(f"{v:.6f}" for v in factors) + f" | {shown} |")
    if run.marker_errors:
        lines += ["", f"Static pose: marker error RMS {summary['marker_error_rms_m'] * 1e3:.2f}"
                  f" mm, max {summary['marker_error_max_m'] * 1e3:.2f} mm (before the markers "
                  "are moved)", "", "| marker | error [mm] | moved [mm] |", "|---|---|---|"]
        for name, error in sorted(run.marker_errors.items(), key=lambda kv: -kv[1]):
            moved = run.moved.get(name)
            lines.append(f"| {name} | {error * 1e3:.2f} | "
                         f"{'fixed' if moved is None else f'{moved * 1e3:.2f}'} |")
    if run.notes:
        lines += ["", "Notes:", ""] + [f"- {note}" for note in run.notes]
    return "\n".join(lines) + "\n"


def write_scale(run: ScaleRun, outdir: str | Path, *, format: str = "sto") -> dict:
    """Write the outputs of ``run`` into ``outdir`` (all or none).

    Returns:
        The summary written to ``_summary.json``.
    """
    paths = output_paths(run.setup.name, run.setup, outdir, format=format)
    header = '<?xml version="1.0" encoding="UTF-8" ?>\n'
    with output_set():
        with atomic_text(paths["scaled_model"]) as handle:
            handle.write(header + run.scaled_osim + "\n")
        with atomic_text(paths["scale_set"]) as handle:
            handle.write(scale_set_xml(run))
        if run.placed_osim is not None:
            with atomic_text(paths["placed_model"]) as handle:
                handle.write(header + run.placed_osim + "\n")
        if run.static_pose is not None and "static_pose" in paths:
            write_storage(paths["static_pose"], run.static_pose.iloc[:1], in_degrees=True,
                          rotational=run.rotational, format=format, name="static pose")
        with atomic_text(paths["mjcf"]) as handle:
            handle.write(run.mjcf)
        names = sorted(run.marker_errors)
        table = pd.DataFrame(
            {**{f"{n}_error": [run.marker_errors[n]] for n in names},
             **{f"{n}_moved": [run.moved.get(n, 0.0)] for n in names}},
            index=pd.Index([0.0], name="time"))
        if names:
            write_storage(paths["marker_errors"], table, name="marker errors",
                          comments=["Units are metres: error after the static IK, then "
                                    "how far the marker was moved"])
        else:
            paths.pop("marker_errors")
        summary = _summary(run, paths)
        with atomic_text(paths["report"]) as handle:
            handle.write(format_report(summary, run))
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return summary


__all__ = ["format_report", "output_paths", "scale_set_xml", "write_scale"]
