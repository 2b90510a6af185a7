"""The outputs of ``tsmc analyze``: :func:`write_analyze` writes an
:class:`~tsmc.pipelines.analyze.AnalysisResult`, all files or none.

Files (``ext`` = ``sto`` or ``csv``; :func:`output_names`): ``<name>_markers.trc`` (mm),
``<name>_body_kinematics.<ext>`` (``<body>_X/_Y/_Z`` [m], ``<body>_Ox/_Oy/_Oz`` [deg]),
``<name>_muscle_lengths.<ext>`` [m] and ``<name>_moment_arms_<coordinate>.<ext>`` per
independent coordinate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from tsmc.errors import InputError
from tsmc.io.atomic import output_set
from tsmc.io.marker_trajectory import MarkerTrajectory, TrcHeader
from tsmc.io.storage import resolve_format, write_storage
from tsmc.io.trc import write_trc
from tsmc.pipelines.analyze import AnalysisResult
from tsmc.pipelines.muscle_analysis import MuscleAnalysis, write_muscle_analysis

__all__ = ["output_names", "write_analyze"]

_AXES = ("X", "Y", "Z")
_ANGLE_AXES = ("Ox", "Oy", "Oz")


def output_names(result: AnalysisResult, name: str, *, format: str = "sto") -> tuple[str, ...]:
    """Names of the files :func:`write_analyze` makes (markers and paths only when present)."""
    ext = "csv" if format == "csv" else "sto"
    names = [f"{name}_markers.trc"] if result.markers else []
    names.append(f"{name}_body_kinematics.{ext}")
    if result.tendons:
        names.append(f"{name}_muscle_lengths.{ext}")
        names += [f"{name}_moment_arms_{c}.{ext}" for c in result.coordinates]
    return tuple(names)


def write_analyze(
    result: AnalysisResult, outdir: str | Path, *, name: str, format: str | None = None,
    muscles: MuscleAnalysis | None = None,
) -> tuple[Path, ...]:
    """Write every output of ``result`` to ``outdir``, all or nothing.

    A failure or an interrupt leaves ``outdir`` as it was
    (:func:`tsmc.io.atomic.output_set`).

    Args:
        result: From :func:`tsmc.pipelines.analyze.run_analyze`.
        outdir: Output folder (created).
        name: File name prefix, a plain file-name stem.
        format: ``'sto'`` or ``'csv'`` (default ``'sto'``).
        muscles: The muscle analysis of the same motion, written beside
            (:func:`tsmc.pipelines.muscle_analysis.write_muscle_analysis`).

    Returns:
        The files written, in the order of :func:`output_names`.

    Raises:
        InputError: ``name`` is not a plain file-name stem.
    """
    fmt = resolve_format("x.sto", format)
    if not name or name != name.strip() or any(c in name for c in "/\\\0\t\r\n"):
        raise InputError(f"output name {name!r} must be a plain file-name stem")
    outdir = Path(outdir)
    with output_set():
        written = _write_into(result, outdir, name, fmt)
        if muscles is not None:
            written += write_muscle_analysis(muscles, outdir, name, format=fmt)
    return tuple(written)


def _write_into(result: AnalysisResult, folder: Path, name: str, fmt: str) -> list[Path]:
    ext = fmt
    index = pd.Index(result.time, name="time")
    written: list[Path] = []
    if result.markers:
        path = folder / f"{name}_markers.trc"
        write_trc(path, _marker_trajectory(result, path.name), units="mm")
        written.append(path)
    angles = result.body_angles()
    columns: dict[str, NDArray[np.float64]] = {}
    for b, body in enumerate(result.bodies):
        for k, axis in enumerate(_AXES):
            columns[f"{body}_{axis}"] = result.body_positions[:, b, k]
        for k, axis in enumerate(_ANGLE_AXES):
            columns[f"{body}_{axis}"] = angles[:, b, k]
    rotational = [f"{body}_{axis}" for body in result.bodies for axis in _ANGLE_AXES]
    path = folder / f"{name}_body_kinematics.{ext}"
    write_storage(
        path,
        pd.DataFrame(columns, index=index),
        format=fmt,
        in_degrees=True,
        rotational=rotational,
        comments=("Body origins in ground [m]; body-fixed XYZ angles [deg]",),
    )
    written.append(path)
    if result.tendons:
        path = folder / f"{name}_muscle_lengths.{ext}"
        frame = pd.DataFrame(result.tendon_lengths, index=index, columns=list(result.tendons))
        write_storage(path, frame, format=fmt, comments=("Path lengths [m]",))
        written.append(path)
        for j, coordinate in enumerate(result.coordinates):
            path = folder / f"{name}_moment_arms_{coordinate}.{ext}"
            frame = pd.DataFrame(
                result.moment_arms[:, :, j], index=index, columns=list(result.tendons)
            )
            write_storage(
                path,
                frame,
                format=fmt,
                comments=(f"Moment arms -dL/d{coordinate} [m or m/m]",),
            )
            written.append(path)
    return written


def _marker_trajectory(result: AnalysisResult, file_name: str) -> MarkerTrajectory:
    T = result.time.size
    rate = 1.0 / float(np.median(np.diff(result.time))) if T > 1 else 0.0
    header = TrcHeader(
        path_file_type="4",
        file_name=file_name,
        data_rate=rate,
        camera_rate=rate,
        num_frames=T,
        num_markers=len(result.markers),
        units="m",
        orig_data_rate=rate,
        orig_data_start_frame=1,
        orig_num_frames=T,
    )
    return MarkerTrajectory(
        time=result.time,
        frames=np.arange(1, T + 1),
        labels=result.markers,
        positions=result.marker_positions,
        units="m",
        header=header,
    )
