"""``tsmc c3d``: a C3D trial as OpenSim's input files (markers, ground reactions, loads).

:func:`export_c3d` reads the trial (:func:`tsmc.io.c3d.read_c3d`) and writes, all or none
(:func:`tsmc.io.atomic.output_set`), into OUTDIR (``<trial>`` is the file's stem):

* ``<trial>.trc``: the markers, gaps written as ``NaN`` (never zeros);
* ``<trial>_grf.mot`` (``.csv`` with ``format='csv'``): per plate ``k`` (1-based) the
  columns ``<p>ground_force_v{x,y,z}`` [N], ``<p>ground_force_p{x,y,z}`` [m] and
  ``<p>ground_torque_{x,y,z}`` [N m], ``<p>`` empty for plate 1 and ``k-1_`` after it
  (the names of OpenSim's example files), sampled at the analog rate;
* ``<trial>_grf.xml``: an ``ExternalLoads`` with one ``ExternalForce`` per plate, force
  and point in ``ground``, applied to ``bodies[(k - 1) % len(bodies)]``;
* ``<trial>_report.md`` and ``<trial>_summary.json``.

With ``point='origin'`` the point is the plate's surface centre and the torque the moment
about it. With ``point='cop'`` the point is the centre of pressure and the torque the free
moment; in the samples where the normal force is below the COP threshold the force and
the torque are written as zero and the point as the plate centre, so an unloaded plate
applies nothing.
"""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.c3d import DEFAULT_COP_THRESHOLD, C3dTrial, parse_rotation, read_c3d
from tsmc.io.force_plates import PlateWrench
from tsmc.io.loads import ExternalForceSpec, write_external_loads
from tsmc.io.marker_trajectory import METRES_PER_UNIT
from tsmc.io.storage import FORMATS, write_storage
from tsmc.io.trc import write_trc

POINTS = ("cop", "origin")
"""Where the ground reaction is applied: centre of pressure or plate centre."""


@dataclass(frozen=True)
class C3dConfig:
    """Settings of :func:`export_c3d` (shared by the library and ``tsmc c3d``).

    Attributes:
        point: ``cop`` or ``origin`` (:data:`POINTS`).
        cop_threshold: [N] normal force below which a plate counts as unloaded.
        rotate: lab-to-output rotation spec (:func:`tsmc.io.c3d.parse_rotation`).
        bodies: bodies the plates' forces act on, in turn.
        marker_units: unit of the TRC (``mm``, ``cm``, ``m``); ``None``: the C3D's.
        format: ``sto`` or ``csv`` for the ground reactions.
    """

    point: str = "cop"
    cop_threshold: float = DEFAULT_COP_THRESHOLD
    rotate: str | None = None
    bodies: tuple[str, ...] = ("calcn_r", "calcn_l")
    marker_units: str | None = None
    format: str = "sto"

    def __post_init__(self) -> None:
        if self.point not in POINTS:
            raise UnknownNameError("force point", self.point, POINTS)
        if self.format not in FORMATS:
            raise UnknownNameError("format", self.format, FORMATS)
        if self.marker_units is not None and self.marker_units not in METRES_PER_UNIT:
            raise UnknownNameError("unit", self.marker_units, METRES_PER_UNIT)
        if not self.bodies or not all(b and b == b.strip() for b in self.bodies):
            raise InputError(f"bodies must be non-empty names, got {list(self.bodies)}")
        if not self.cop_threshold >= 0.0:
            raise InputError(f"the COP threshold must be >= 0 N, got {self.cop_threshold}")


def output_paths(trial: str | Path, outdir: str | Path, *, format: str = "sto"
                 ) -> dict[str, Path]:
    """The files :func:`export_c3d` writes for ``trial`` into ``outdir``, by role."""
    stem, folder = Path(trial).stem, Path(outdir)
    return {
        "markers": folder / f"{stem}.trc",
        "grf": folder / f"{stem}_grf.{'csv' if format == 'csv' else 'mot'}",
        "external_loads": folder / f"{stem}_grf.xml",
        "report": folder / f"{stem}_report.md",
        "summary": folder / f"{stem}_summary.json",
    }


def _prefix(number: int) -> str:
    return "" if number == 1 else f"{number - 1}_"


def grf_table(plates: tuple[PlateWrench, ...], time: np.ndarray, *, point: str
              ) -> pd.DataFrame:
    """The ground reactions as a storage table (see :mod:`tsmc.pipelines.c3d_export`).

    Args:
        plates: the plates' wrenches, ``S`` samples each.
        time: ``(S,)`` [s].
        point: ``cop`` or ``origin``.

    Returns:
        ``(S, 9 · plates)`` columns ``<p>ground_force_v*``, ``_p*``, ``<p>ground_torque_*``.
    """
    columns: dict[str, np.ndarray] = {}
    for wrench in plates:
        p = _prefix(wrench.plate.number)
        if point == "cop":
            on = wrench.loaded[:, None]
            force = np.where(on, wrench.force, 0.0)
            where, torque = wrench.cop, wrench.free_moment
        else:
            force = wrench.force
            where = np.broadcast_to(wrench.plate.centre, force.shape)
            torque = wrench.moment
        for k, axis in enumerate("xyz"):
            columns[f"{p}ground_force_v{axis}"] = force[:, k]
        for k, axis in enumerate("xyz"):
            columns[f"{p}ground_force_p{axis}"] = where[:, k]
        for k, axis in enumerate("xyz"):
            columns[f"{p}ground_torque_{axis}"] = torque[:, k]
    return pd.DataFrame(columns, index=pd.Index(time, name="time"))


def external_load_specs(plates: tuple[PlateWrench, ...], bodies: tuple[str, ...]
                        ) -> tuple[ExternalForceSpec, ...]:
    """One ``ExternalForce`` per plate naming the :func:`grf_table` columns."""
    specs = []
    for wrench in plates:
        number, p = wrench.plate.number, _prefix(wrench.plate.number)
        specs.append(ExternalForceSpec(
            name=f"plate{number}", applied_to_body=bodies[(number - 1) % len(bodies)],
            force_expressed_in_body="ground", point_expressed_in_body="ground",
            force_identifier=f"{p}ground_force_v", point_identifier=f"{p}ground_force_p",
            torque_identifier=f"{p}ground_torque_", data_source_name="Unassigned",
            disabled=False))
    return tuple(specs)


def _summary(trial: C3dTrial, config: C3dConfig, paths: dict[str, Path], wall: float
             ) -> dict:
    markers = trial.markers
    gaps = {} if markers is None else {
        label: int((~np.isfinite(markers.positions[:, k]).all(1)).sum())
        for k, label in enumerate(markers.labels)}
    return {
        "trial": str(trial.path),
        "markers": 0 if markers is None else len(markers.labels),
        "marker_frames": 0 if markers is None else int(markers.time.size),
        "marker_rate_hz": None if markers is None else markers.header.data_rate,
        "marker_units": None if markers is None else (config.marker_units or markers.units),
        "marker_gaps": {k: v for k, v in gaps.items() if v},
        "analog_samples": int(trial.analog_time.size),
        "plates": [{
            "number": w.plate.number, "type": w.plate.type,
            "centre_m": [float(x) for x in w.plate.centre],
            "peak_force_n": float(np.linalg.norm(w.force, axis=1).max(initial=0.0)),
            "loaded_samples": int(w.loaded.sum()),
        } for w in trial.plates],
        "point": config.point,
        "cop_threshold_n": config.cop_threshold,
        "rotation": trial.rotation.tolist(),
        "wall_s": wall,
        "outputs": {role: str(path) for role, path in paths.items()},
    }


def format_report(summary: dict) -> str:
    """The ``_report.md`` text of a :func:`export_c3d` summary."""
    lines = [f"# C3D import of {Path(summary['trial']).name}", "",
             f"- markers: {summary['markers']} over {summary['marker_frames']} frames at "
             f"{summary['marker_rate_hz']} Hz ({summary['marker_units']})",
             f"- force plates: {len(summary['plates'])}, {summary['analog_samples']} analog "
             f"samples; point: {summary['point']}, COP threshold "
             f"{summary['cop_threshold_n']:g} N", "",
             "| plate | type | centre [m] | peak force [N] | loaded samples |",
             "|---|---|---|---|---|"]
    for p in summary["plates"]:
        centre = ", ".join(f"{x:.4f}" for x in p["centre_m"])
        lines.append(f"| {p['number']} | {p['type']} | {centre} | {p['peak_force_n']:.1f} "
                     f"| {p['loaded_samples']} |")
    gaps = summary["marker_gaps"]
    lines += ["", f"Markers with gaps (frames missing, written as NaN): {len(gaps)}", ""]
    lines += [f"- {name}: {count}" for name, count in sorted(gaps.items())]
    return "\n".join(lines) + "\n"


def export_c3d(trial: str | Path, outdir: str | Path, *, config: C3dConfig = C3dConfig()
               ) -> dict:
    """Read ``trial`` and write its OpenSim files (see :mod:`tsmc.pipelines.c3d_export`).

    Returns:
        The summary written to ``_summary.json``.

    Raises:
        TsmcError: an unreadable or malformed C3D, no markers or no force plate in it.
    """
    started = _time.perf_counter()
    data = read_c3d(trial, rotation=parse_rotation(config.rotate),
                    cop_threshold=config.cop_threshold, require_plates=True)
    if data.markers is None:
        raise InputError(f"{trial}: the file has no markers (POINT:USED is 0)")
    paths = output_paths(trial, outdir, format=config.format)
    with output_set():
        write_trc(paths["markers"], data.markers, units=config.marker_units)
        write_storage(paths["grf"], grf_table(data.plates, data.analog_time,
                                              point=config.point),
                      format=config.format, name=paths["grf"].name)
        write_external_loads(paths["external_loads"],
                             external_load_specs(data.plates, config.bodies),
                             datafile=paths["grf"].name, name=Path(trial).stem)
        summary = _summary(data, config, paths, _time.perf_counter() - started)
        with atomic_text(paths["report"]) as handle:
            handle.write(format_report(summary))
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return summary


__all__ = ["POINTS", "C3dConfig", "export_c3d", "external_load_specs", "format_report",
           "grf_table", "output_paths"]
