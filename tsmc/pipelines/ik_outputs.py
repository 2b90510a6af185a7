"""The outputs of ``tsmc ik``: the run's result (:class:`IkRun`), its files and its report.

:func:`tsmc.pipelines.ik.run_ik` returns an :class:`IkRun`; :func:`write_ik` writes its
files (named by :func:`output_paths`), all or none (:func:`tsmc.io.atomic.output_set`),
the summary last.

Outputs (OUTDIR, default beside the trial; ``<trial>`` is the trial's file stem):
``<trial>_ik.mot`` (every OpenSim coordinate of the model by name, rotational ones in
degrees; derived joints of converted models are not coordinates and are not written),
``<trial>_marker_errors.sto``, ``<trial>_goals.sto``, ``<trial>_report.md`` and
``<trial>_summary.json``. Storage outputs are CSV with ``format='csv'`` (``_ik.csv``,
``_marker_errors.csv``); the goals are always a ``.sto`` (CSV cannot carry the task
descriptions). Numbers are written exactly (the shortest text that reads back to the same
float64) but in the goals, which have :data:`GOALS_DIGITS` significant digits.
"""

from __future__ import annotations

import json
import math
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import UnknownNameError
from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.frame_times import FrameTimes
from tsmc.io.goals import GoalSet, write_goals
from tsmc.io.storage import FORMATS, write_storage
from tsmc.reports.markers import MarkerErrors, marker_error_table
from tsmc.reports.quality import quality, quality_payload, report_lines

__all__ = [
    "GOALS_DIGITS",
    "SUMMARY_KEYS",
    "IkRun",
    "brief",
    "format_report",
    "output_paths",
    "write_ik",
]

SUMMARY_KEYS = (
    "method",
    "trial",
    "model",
    "frames",
    "markers_used",
    "marker_rms_mean_m",
    "marker_rms_max_m",
    "marker_error_max_m",
    "constraint_violation_max",
    "wall_s",
    "filter_hz",
    "marker_filter_hz",
    "frame_times",
)
"""Keys every ``_summary.json`` has (more may follow)."""

GOALS_DIGITS = 14
"""Significant digits of the goals file (relative error ≤ 5e-14, far below the markers'
resolution; a fixed number of digits formats faster than the exact shortest text of the
other outputs)."""

_WORST_FRAMES = 5


@dataclass(frozen=True, eq=False)
class IkRun:
    """The result of :func:`tsmc.pipelines.ik.run_ik`.

    Attributes:
        method: ``'tsdik'`` or ``'opt'``.
        trial: The trial file.
        model: The model file.
        time: ``(T,)`` [s] frame times.
        qpos: ``(T, nq)`` solved configurations.
        coordinates: ``(T, C)`` OpenSim coordinates (rad, m) indexed by time
            (:func:`tsmc.pipelines.ik.output_coordinates`).
        rotational: Names of the rotational columns of ``coordinates``.
        errors: Marker errors (OpenSim's definitions, :mod:`tsmc.reports.markers`).
        goals: Task goals at the frame times.
        task_errors: Task name → RMS tracking error over the frames (norm of the task
            error in its velocity coordinates [m or rad]; NaN where undefined).
        notes: What was dropped, approximated or left out.
        constraint_violation_max: Largest ``|φ|`` over the frames [m, rad].
        timings: Seconds per phase (``read``, ``solve``, ``errors``; TSDIK's own phases
            prefixed ``tsdik_``).
        iterations: ``(T,)`` optimisation iterations per frame (``opt``; TSDIK: the first
            frame only, the rest 0).
        started: ``time.perf_counter()`` when :func:`tsmc.pipelines.ik.run_ik` began to
            read the inputs [s]; :func:`write_ik` measures ``wall_s`` from it.
        frame_times: Where the frame times came from (:func:`tsmc.io.frame_times.frame_times`);
            ``None``: not recorded.
        filter_hz: Cutoff [Hz] of the kinematics filter of the coordinates the goals come
            from, or ``None``.
        marker_filter_hz: Low-pass cutoff of the markers the solvers tracked [Hz], or
            ``None``.
    """

    method: str
    trial: Path
    model: Path
    time: NDArray[np.float64]
    qpos: NDArray[np.float64]
    coordinates: pd.DataFrame
    rotational: tuple[str, ...]
    errors: MarkerErrors
    goals: GoalSet
    task_errors: Mapping[str, float]
    notes: tuple[str, ...]
    constraint_violation_max: float
    timings: Mapping[str, float]
    iterations: NDArray[np.int64]
    started: float
    frame_times: FrameTimes | None = None
    filter_hz: float | None = None
    marker_filter_hz: float | None = None

    def marker_peaks(self) -> dict[str, float | None]:
        """``marker_rms_max_m`` (the worst frame's RMS) and ``marker_error_max_m`` [m]."""
        return {"marker_rms_max_m": _finite(np.nanmax(self.errors.rms)),
                "marker_error_max_m": _finite(np.nanmax(self.errors.max))}

    def summary(self, wall_s: float) -> dict:
        """The ``_summary.json`` content (:data:`SUMMARY_KEYS` first), JSON-ready; its
        ``quality`` is :func:`tsmc.reports.quality.quality_payload` of the marker peaks."""
        rms = self.errors.rms
        return {
            "method": self.method,
            "trial": str(self.trial),
            "model": str(self.model),
            "frames": int(self.time.size),
            "markers_used": list(self.errors.names),
            "marker_rms_mean_m": _finite(np.nanmean(rms)),
            "marker_rms_max_m": _finite(np.nanmax(rms)),
            "marker_error_max_m": _finite(np.nanmax(self.errors.max)),
            "constraint_violation_max": float(self.constraint_violation_max),
            "wall_s": float(wall_s),
            "filter_hz": self.filter_hz,
            "marker_filter_hz": self.marker_filter_hz,
            "frame_times": None if self.frame_times is None else self.frame_times.summary(),
            "t0": float(self.time[0]),
            "t1": float(self.time[-1]),
            "timings_s": {k: float(v) for k, v in self.timings.items()},
            "iterations": int(self.iterations.sum()),
            "notes": list(self.notes),
            "quality": quality_payload(self.marker_peaks()),
            "command": "ik",
        }


def _finite(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


# ----------------------------------------------------------------------------- outputs


def output_paths(trial: str | Path, outdir: str | Path | None, *, format: str = "sto"
                 ) -> dict[str, Path]:
    """The output files of a trial: keys ``motion``, ``marker_errors``, ``goals``,
    ``report``, ``summary``."""
    trial = Path(trial)
    folder = Path(outdir) if outdir is not None else trial.parent
    stem = trial.stem
    storage = ".csv" if format == "csv" else ".sto"
    return {
        "motion": folder / f"{stem}_ik{'.csv' if format == 'csv' else '.mot'}",
        "marker_errors": folder / f"{stem}_marker_errors{storage}",
        "goals": folder / f"{stem}_goals.sto",
        "report": folder / f"{stem}_report.md",
        "summary": folder / f"{stem}_summary.json",
    }


def write_ik(run: IkRun, outdir: str | Path | None = None, *, format: str = "sto") -> dict:
    """Write every output of ``run`` into ``outdir``, all or none, the summary last.

    A failure or an interrupt leaves the folder as it was (:func:`tsmc.io.atomic.output_set`).

    Args:
        run: From :func:`tsmc.pipelines.ik.run_ik`.
        outdir: Output folder (default: beside the trial); files named by
            :func:`output_paths`.
        format: Storage format of the motion and the marker errors, ``'sto'`` or ``'csv'``.

    Returns:
        The summary written; ``wall_s`` spans ``run.started`` to just before the summary is
        written, ``outputs`` maps each key of :func:`output_paths` to its file.

    Raises:
        UnknownNameError: An unknown ``format`` (nothing is written).
    """
    if format not in FORMATS:
        raise UnknownNameError("storage format", str(format), FORMATS)
    paths = output_paths(run.trial, outdir, format=format)
    with output_set():
        write_storage(paths["motion"], run.coordinates, name="Coordinates", in_degrees=True,
                      rotational=run.rotational, format=format,
                      comments=("Units are S.I. units (second, meters, Newtons, ...)",
                                "Angles are in degrees."),
                      metadata=_motion_metadata(run))
        write_storage(paths["marker_errors"], marker_error_table(run.errors),
                      name="Model Marker Errors from IK", format=format)
        write_goals(paths["goals"], run.goals, digits=GOALS_DIGITS)
        with atomic_text(paths["report"]) as handle:
            handle.write(format_report(run))
        wall = _time.perf_counter() - run.started
        summary = run.summary(wall)
        summary["outputs"] = {k: str(v) for k, v in paths.items()}
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return summary


def _motion_metadata(run: IkRun) -> dict[str, str]:
    """Header lines of ``_ik.mot``: the method, the frame times' source and the markers'
    cutoff (``marker_filter_hz``, only when the markers were filtered). The coordinates
    are the solution, not low-passed: no ``filter_hz``, so that ``tsmc cmc`` filters them
    as measured kinematics (:func:`tsmc.io.kinematics_filter.cmc_filter`)."""
    metadata = {"tsmc_method": run.method}
    if run.frame_times is not None:
        metadata["frame_times"] = run.frame_times.used
    if run.marker_filter_hz is not None:
        metadata["marker_filter_hz"] = repr(run.marker_filter_hz)
    return metadata


# ----------------------------------------------------------------------------- report


def brief(run: IkRun) -> str:
    """A few lines for the terminal."""
    rms = run.errors.rms
    return (
        f"{run.method}: {run.time.size} frames {run.time[0]:.4g}–{run.time[-1]:.4g} s, "
        f"{len(run.errors.names)} markers; marker RMS mean {np.nanmean(rms) * 1e3:.2f} mm, "
        f"max {np.nanmax(rms) * 1e3:.2f} mm; largest marker error "
        f"{np.nanmax(run.errors.max) * 1e3:.2f} mm; constraint violation "
        f"{run.constraint_violation_max:.2g}"
    )


def format_report(run: IkRun) -> str:
    """The Markdown report: summary, per-marker errors, worst frames, tasks, quality,
    notes."""
    e = run.errors
    lines = [
        f"# IK report: {run.trial.name}",
        "",
        f"- method: `{run.method}`",
        f"- model: `{run.model}`",
        f"- frames: {run.time.size} ({run.time[0]:.4g}–{run.time[-1]:.4g} s)",
        f"- {run.frame_times.note if run.frame_times is not None else 'frame times: as given'}",
        "- goals: from the solved coordinates " + (
            "as solved (not filtered)" if run.filter_hz is None else
            f"low-passed at {run.filter_hz:g} Hz by OpenSim's kinematics filter (3rd-order "
            "Butterworth, forward and backward); `_ik.mot` holds them unfiltered"),
        "- markers tracked: " + ("as recorded (not filtered)" if run.marker_filter_hz is None
                                 else f"low-pass {run.marker_filter_hz:g} Hz (zero lag)")
        + "; marker errors against the markers as recorded",
        f"- markers used: {len(e.names)}",
        f"- marker RMS per frame: mean {np.nanmean(e.rms) * 1e3:.3f} mm, "
        f"max {np.nanmax(e.rms) * 1e3:.3f} mm",
        f"- largest marker error: {np.nanmax(e.max) * 1e3:.3f} mm",
        f"- constraint violation max: {run.constraint_violation_max:.3g}",
        "",
        "## Markers",
        "",
        "| marker | RMS [mm] | max [mm] | frames measured |",
        "|---|---:|---:|---:|",
    ]
    rms, largest = e.per_marker()
    measured = np.isfinite(e.distances).sum(axis=0)
    for k in np.argsort(-np.nan_to_num(rms, nan=-1.0)):
        lines.append(f"| {e.names[k]} | {rms[k] * 1e3:.2f} | {largest[k] * 1e3:.2f} | "
                     f"{measured[k]} |")
    lines += ["", "## Worst frames", "", "| time [s] | RMS [mm] | max [mm] | worst marker |",
              "|---:|---:|---:|---|"]
    order = np.argsort(-np.nan_to_num(e.rms, nan=-1.0))[:_WORST_FRAMES]
    for k in order:
        worst = e.names[e.worst[k]] if e.worst[k] >= 0 else "-"
        lines.append(f"| {e.time[k]:.4f} | {e.rms[k] * 1e3:.2f} | {e.max[k] * 1e3:.2f} | "
                     f"{worst} |")
    lines += ["", "## Tasks", "", "| task | type | target | priority | RMS tracking error |",
              "|---|---|---|---:|---:|"]
    for task in run.goals.tasks:
        s = task.spec
        value = run.task_errors.get(s.name, math.nan)
        shown = "-" if not math.isfinite(value) else f"{value:.3g}"
        lines.append(f"| {s.name} | {s.type} | {s.target} | {s.priority} | {shown} |")
    lines += ["", *report_lines(quality(run.marker_peaks()))]
    lines += ["## Notes (approximated, dropped, left out)", ""]
    lines += [f"- {note}" for note in run.notes] or ["- none"]
    lines += ["", "## Timings", ""]
    lines += [f"- {k}: {v:.3f} s" for k, v in run.timings.items()]
    return "\n".join(lines) + "\n"
