"""The figures of a command's run: from its result in memory (``--plot``) or from its
output folder (``tsmc plot RESULT_DIR``), written as PNG files beside the outputs.

Both paths hand the figure modules the same tables: the ones the command writes
(``CmcResult.tables()`` and the like), or the same files read back. A reference (``ik
--reference q.mot``, ``cmc --reference controls.sto --reference-forces
Actuation_force.sto``) is compared with the result by
:func:`tsmc.reports.compare.compare_frames`, whose RMS and r title the panels.

:func:`write_figures` writes through :func:`tsmc.io.atomic.output_set`, so a command that
draws inside its output set publishes its PNG files with its other outputs, or none of
them.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tsmc.defaults import DEFAULT_ROTATIONAL
from tsmc.errors import FileFormatError, InputError
from tsmc.io.atomic import output_set
from tsmc.io.storage import read_storage
from tsmc.plots.figures import require_matplotlib, save_figures

__all__ = [
    "COMMANDS",
    "ResultFolder",
    "analyze_plots",
    "compare_plots",
    "cmc_plots",
    "command_of",
    "ik_plots",
    "plot_folder",
    "read_result_folder",
    "summary_stem",
    "write_figures",
]

COMMANDS = ("ik", "cmc", "rra", "id", "so", "batch")
"""Commands whose output folder :func:`plot_folder` draws."""

STUDY_TABLE = "study_summary.json"


def summary_stem(path: str | Path) -> str:
    """The file stem of a run's outputs: ``<stem>_summary.json`` → ``<stem>``."""
    return Path(path).name[: -len("_summary.json")]


def write_figures(figures: Sequence[tuple[str, Any]], folder: str | Path) -> list[Path]:
    """Write ``(file name, figure)`` pairs as PNG files into ``folder``, all or none."""
    with output_set():
        return save_figures(figures, folder)


def _degrees(frame: pd.DataFrame, rotational: Sequence[str]) -> pd.DataFrame:
    """``frame`` with its ``rotational`` columns converted from radians to degrees."""
    out = frame.copy()
    columns = [c for c in rotational if c in out.columns]
    out[columns] = np.degrees(out[columns].to_numpy(dtype=np.float64))
    return out


def _rotational(columns: Sequence[str]) -> list[str]:
    """The columns :data:`tsmc.defaults.DEFAULT_ROTATIONAL` calls angles."""
    pattern = re.compile(DEFAULT_ROTATIONAL, re.IGNORECASE)
    return [c for c in columns if pattern.search(c)]


def _statistics(ours: pd.DataFrame, reference: pd.DataFrame, what: str
                ) -> tuple[dict[str, float], dict[str, float]]:
    """``(rms, r)`` per column of ``reference`` on ours (same units), by
    :func:`tsmc.reports.compare.compare_frames` (reference interpolated onto ours)."""
    from tsmc.reports.compare import compare_frames

    try:
        result = compare_frames(ours, reference, angles=False, label_a="tsmc",
                                label_b=what)
    except InputError as exc:
        raise InputError(f"{what}: cannot be compared with the result: {exc}") from None
    return ({c.name: c.rms for c in result.columns}, {c.name: c.r for c in result.columns})


def read_reference(path: str | Path, *, rotational: Sequence[str] = ()) -> pd.DataFrame:
    """A reference storage file with its ``rotational`` columns in degrees."""
    frame, header = read_storage(path, to_radians=False)
    return frame if header.in_degrees else _degrees(frame, rotational)


def ik_plots(errors: pd.DataFrame, motion_deg: pd.DataFrame, *, stem: str,
             rotational: Sequence[str], reference: str | Path | None = None
             ) -> list[tuple[str, Any]]:
    """The IK figures (:func:`tsmc.plots.ik.ik_figures`) of the marker-error table [m] and
    the coordinates (rotational columns in degrees), with the ``reference`` motion file."""
    from tsmc.plots.ik import ik_figures

    if reference is None:
        return ik_figures(errors, stem=stem)
    ref = read_reference(reference, rotational=rotational)
    rms, _ = _statistics(motion_deg, ref, str(reference))
    return ik_figures(errors, stem=stem, motion=motion_deg, reference=ref, rms=rms,
                      rotational=rotational)


def ik_run_plots(run: Any, *, stem: str, reference: str | Path | None = None
                 ) -> list[tuple[str, Any]]:
    """:func:`ik_plots` of an :class:`tsmc.pipelines.ik_outputs.IkRun` in memory."""
    from tsmc.reports.markers import marker_error_table

    return ik_plots(marker_error_table(run.errors), _degrees(run.coordinates, run.rotational),
                    stem=stem, rotational=run.rotational, reference=reference)


def cmc_plots(tables: Mapping[str, pd.DataFrame], summary: Mapping[str, Any], *, stem: str,
              reference: str | Path | None = None,
              reference_forces: str | Path | None = None) -> list[tuple[str, Any]]:
    """The CMC figures (:func:`tsmc.plots.cmc.cmc_figures`) of its tables and summary, with
    the reference controls (r per muscle) and actuation forces."""
    from tsmc.plots.cmc import cmc_figures, muscle_names

    controls = forces = r = None
    if reference is not None:
        controls = read_reference(reference)
        muscles = [m for m in muscle_names(tables["states"]) if m in controls.columns]
        if muscles:
            _, r = _statistics(tables["controls"][muscles], controls[muscles], str(reference))
    if reference_forces is not None:
        forces = read_reference(reference_forces)
    return cmc_figures(tables, summary, stem=stem, reference_controls=controls, r=r,
                       reference_forces=forces)


def command_figures(command: str, tables: Mapping[str, pd.DataFrame],
                    summary: Mapping[str, Any], *, stem: str) -> list[tuple[str, Any]]:
    """The figures of an ``rra``, ``id`` or ``so`` run from its tables."""
    from tsmc.plots import dynamics

    if command == "rra":
        return dynamics.rra_figures(tables, summary, stem=stem)
    if command == "id":
        return dynamics.id_figures(tables["forces"], stem=stem)
    if command == "so":
        return dynamics.so_figures(tables["activation"], tables["force"], summary, stem=stem)
    raise InputError(f"no figures for command {command!r}")


def analyze_plots(result: Any, *, stem: str) -> list[tuple[str, Any]]:
    """The figures of a :class:`tsmc.pipelines.analyze.AnalysisResult`: its path lengths
    [m] and body origins [m], as ``tsmc analyze`` writes them."""
    from tsmc.plots.dynamics import analyze_figures

    index = pd.Index(result.time, name="time")
    tables = {"body_kinematics": pd.DataFrame(
        {f"{body}_{axis}": result.body_positions[:, b, k] for b, body in
         enumerate(result.bodies) for k, axis in enumerate("XYZ")}, index=index)}
    if result.tendons:
        tables["muscle_lengths"] = pd.DataFrame(result.tendon_lengths, index=index,
                                                columns=list(result.tendons))
    return analyze_figures(tables, stem=stem)


def check_comparison_plot(path_a: str | Path) -> None:
    """Refuse to draw a comparison of TRC files (before any work).

    Raises:
        InputError: ``path_a`` is a TRC file.
    """
    if Path(path_a).suffix.lower() == ".trc":
        raise InputError(f"{path_a}: --plot draws storage comparisons (.sto/.mot/.csv), "
                         "not TRC marker files")


def compare_plots(result: Any, path_a: str | Path, *, stem: str) -> list[tuple[str, Any]]:
    """The figures of ``tsmc compare`` (:func:`tsmc.plots.compare.compare_figures`) of two
    storage files; A is read again, as the comparison read it (unconverted).

    Raises:
        InputError: A is a TRC file (marker comparisons are not drawn).
    """
    from tsmc.plots.compare import compare_figures

    check_comparison_plot(path_a)
    frame_a, _ = read_storage(path_a, to_radians=False)
    frame_a = frame_a[~frame_a.index.duplicated(keep="last")]  # as the comparison keeps
    return compare_figures(result, frame_a, stem=stem, degrees_a=result.converted == "A")


def command_of(summary: Mapping[str, Any], path: Path) -> str:
    """Which command wrote a ``_summary.json``: its ``command``, else told by its keys."""
    command = summary.get("command")
    if command in COMMANDS:
        return str(command)
    if "markers_used" in summary:
        return "ik"
    if "residual_average" in summary:
        return "rra"
    if "actuation" in summary and "mode" in summary:
        return "cmc"
    raise FileFormatError(path, "not the summary of a tsmc ik, cmc, rra, id or so run "
                          "(no 'command' key)")


@dataclass(frozen=True)
class ResultFolder:
    """A finished run's folder: the command, the file stem, the summary and the tables."""

    command: str
    stem: str
    summary: Any
    tables: dict[str, pd.DataFrame]


_PARTS = {
    "ik": (("marker_errors", "_marker_errors"), ("motion", "_ik")),
    "cmc": (("controls", "_controls"), ("states", "_states"),
            ("actuation_force", "_actuation_force"), ("task_errors", "_task_errors")),
    "rra": (("kinematics_q", "_rra_kinematics_q"), ("actuation_force", "_actuation_force")),
    "id": (("forces", "_inverse_dynamics"),),
    "so": (("activation", "_StaticOptimization_activation"),
           ("force", "_StaticOptimization_force"),),
}
"""Each command's tables: key and file-name suffix after the stem (any storage extension)."""


def _find(folder: Path, name: str) -> Path:
    for ext in (".sto", ".mot", ".csv"):
        if (folder / f"{name}{ext}").is_file():
            return folder / f"{name}{ext}"
    raise FileFormatError(folder / f"{name}.sto", "no such file (expected beside the summary)")


def read_result_folder(folder: str | Path) -> ResultFolder:
    """Read a run's folder: its one ``*_summary.json`` (or ``study_summary.json``) and the
    tables of its command.

    Raises:
        FileFormatError: No summary, several, or a missing or malformed output file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileFormatError(folder, "no such folder")
    if (folder / STUDY_TABLE).is_file():
        rows = _json(folder / STUDY_TABLE)
        return ResultFolder("batch", "study", rows, {})
    found = sorted(folder.glob("*_summary.json"))
    if len(found) != 1:
        what = "no *_summary.json" if not found else "several *_summary.json: " + ", ".join(
            p.name for p in found)
        raise FileFormatError(folder, f"{what}; give the output folder of one tsmc run")
    summary = _json(found[0])
    command = command_of(summary, found[0])
    stem = found[0].name[: -len("_summary.json")]
    tables = {}
    for key, suffix in _PARTS[command]:
        tables[key], _ = read_storage(_find(folder, f"{stem}{suffix}"), to_radians=False)
    return ResultFolder(command, stem, summary, tables)


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(path, f"not readable JSON ({exc})") from None


def folder_figures(result: ResultFolder, *, reference: str | Path | None = None,
                   reference_forces: str | Path | None = None) -> list[tuple[str, Any]]:
    """The figures of a :class:`ResultFolder`."""
    if result.command == "batch":
        from tsmc.plots.batch import dashboard_figure

        fig = dashboard_figure(result.summary, title="study: worst trials first")
        return [] if fig is None else [("study_dashboard.png", fig)]
    if result.command == "ik":
        motion = result.tables["motion"]
        return ik_plots(result.tables["marker_errors"], motion, stem=result.stem,
                        rotational=_rotational(list(motion.columns)), reference=reference)
    if result.command == "cmc":
        return cmc_plots(result.tables, result.summary, stem=result.stem,
                         reference=reference, reference_forces=reference_forces)
    return command_figures(result.command, result.tables, result.summary, stem=result.stem)


def plot_folder(folder: str | Path, *, reference: str | Path | None = None,
                reference_forces: str | Path | None = None,
                outdir: str | Path | None = None) -> list[Path]:
    """Draw the figures of a finished run into ``outdir`` (default: its folder; ``tsmc
    plot``); returns the PNG files written.

    Raises:
        PlotDependencyError: matplotlib is missing (checked first).
        FileFormatError: The folder is not a tsmc run's (:func:`read_result_folder`).
        InputError: A reference is given for a command that takes none.
    """
    require_matplotlib()
    result = read_result_folder(folder)
    if result.command not in ("ik", "cmc") and reference is not None:
        raise InputError(f"--reference is for ik and cmc folders; {folder} is a "
                         f"{result.command} run's")
    if result.command != "cmc" and reference_forces is not None:
        raise InputError(f"--reference-forces is for cmc folders; {folder} is a "
                         f"{result.command} run's")
    figures = folder_figures(result, reference=reference, reference_forces=reference_forces)
    return write_figures(figures, folder if outdir is None else outdir)
