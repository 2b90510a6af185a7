"""``tsmc cmc`` end to end: :func:`run_cmc` reads the inputs, runs the loop and writes the
outputs (:func:`write_outputs`)."""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass
from pathlib import Path

from tsmc.io._atomic import atomic_text
from tsmc.io.storage import write_storage
from tsmc.pipelines.cmc.config import CmcConfig
from tsmc.pipelines.cmc.loop import simulate_cmc
from tsmc.pipelines.cmc.problem import prepare_cmc
from tsmc.pipelines.cmc.result import CmcResult
from tsmc.plant import Plant

__all__ = ["CmcRun", "run_cmc", "trial_name", "write_outputs"]


@dataclass(frozen=True, eq=False)
class CmcRun:
    """A finished run: the result, its summary and the files written.

    Attributes:
        result: The sampled run.
        summary: The ``_summary.json`` payload.
        paths: Files written, in order.
        wall_s: Wall time from reading the inputs to writing the outputs [s].
    """

    result: CmcResult
    summary: dict
    paths: tuple[Path, ...]
    wall_s: float


def trial_name(goals: str | Path) -> str:
    """Default trial name: the goals file's stem without a trailing ``_goals``."""
    stem = Path(goals).stem
    return stem.removesuffix("_goals") or stem


def write_outputs(
    result: CmcResult, outdir: str | Path, trial: str, *, format: str = "sto",
    start: float | None = None,
) -> tuple[tuple[Path, ...], dict, float]:
    """Write the storage files, then the summary JSON and the report.

    Storage files are ``<outdir>/<trial>_{controls,states,actuation_force,task_errors}``
    (``.sto``, or ``.csv`` with ``format='csv'``); a failure while writing removes the
    files already written, so that no partial output is left.

    Args:
        result: The run.
        outdir: Output folder (created).
        trial: File name prefix.
        format: ``'sto'`` or ``'csv'``.
        start: ``time.perf_counter()`` when the inputs started to be read (for ``wall_s``).

    Returns:
        ``(paths, summary, wall_s)``.
    """
    outdir = Path(outdir)
    suffix = "csv" if format == "csv" else "sto"
    written: list[Path] = []
    try:
        for part, table in result.tables().items():
            path = outdir / f"{trial}_{part}.{suffix}"
            write_storage(path, table, name=f"{trial}_{part}", format=format,
                          metadata=result.metadata)
            written.append(path)
        wall = _time.perf_counter() - start if start is not None else 0.0
        summary = result.summary(wall)
        path = outdir / f"{trial}_summary.json"
        with atomic_text(path) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        written.append(path)
        path = outdir / f"{trial}_report.md"
        with atomic_text(path) as handle:
            handle.write(result.report(wall, trial))
        written.append(path)
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise
    return tuple(written), summary, wall


def run_cmc(
    goals: str | Path,
    plant: Plant,
    *,
    config: CmcConfig,
    outdir: str | Path,
    trial: str | None = None,
    tasks: str | Path | None = None,
    external_loads: str | Path | None = None,
    actuators: str | Path | None = None,
    format: str = "sto",
) -> CmcRun:
    """Read the inputs, run the loop, write the outputs (``tsmc cmc``).

    Args:
        goals: A task goals ``.sto`` (task mode) or a coordinates ``.mot``/``.sto``.
        plant: The model's plant (its data are overwritten).
        config: Settings.
        outdir: Output folder.
        trial: File prefix (default: :func:`trial_name` of ``goals``).
        tasks: OpenSim CMC task set (joint mode: kp, kv, on/active per coordinate).
        external_loads: OpenSim ExternalLoads XML.
        actuators: OpenSim CMC actuator force set (residuals and reserves).
        format: Storage output format, ``'sto'`` or ``'csv'``.

    Raises:
        TsmcError: A bad input (nothing is written) or a failure of the simulation.
    """
    start = _time.perf_counter()
    problem = prepare_cmc(goals, plant, config=config, tasks=tasks,
                          external_loads=external_loads, actuators=actuators)
    result = simulate_cmc(problem)
    paths, summary, wall = write_outputs(result, outdir, trial or trial_name(goals),
                                         format=format, start=start)
    return CmcRun(result, summary, paths, wall)
