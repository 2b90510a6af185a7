"""``tsmc cmc`` end to end: :func:`run_cmc` reads the inputs and runs the loop, writing
nothing; :func:`write_cmc` writes the outputs."""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass
from pathlib import Path

from tsmc.io.atomic import atomic_text, output_set
from tsmc.io.storage import write_storage
from tsmc.pipelines.cmc.config import CmcConfig
from tsmc.pipelines.cmc.loop import simulate_cmc
from tsmc.pipelines.cmc.problem import prepare_cmc
from tsmc.pipelines.cmc.result import CmcResult
from tsmc.plant import Plant

__all__ = ["CmcRun", "run_cmc", "trial_name", "write_cmc"]


@dataclass(frozen=True, eq=False)
class CmcRun:
    """A finished run, not yet written.

    Attributes:
        result: The sampled run.
        goals: The goals file the run tracked (names the outputs, :func:`trial_name`).
        started: ``time.perf_counter()`` when :func:`run_cmc` began to read the inputs [s];
            :func:`write_cmc` measures ``wall_s`` from it.
    """

    result: CmcResult
    goals: Path
    started: float


def trial_name(goals: str | Path) -> str:
    """Default trial name: the goals file's stem without a trailing ``_goals``."""
    stem = Path(goals).stem
    return stem.removesuffix("_goals") or stem


def run_cmc(
    plant: Plant,
    goals: str | Path,
    *,
    config: CmcConfig,
    tasks: str | Path | None = None,
    external_loads: str | Path | None = None,
    actuators: str | Path | None = None,
) -> CmcRun:
    """Read the inputs and run the loop (``tsmc cmc``); nothing is written.

    Args:
        plant: The model's plant (its data are overwritten).
        goals: A task goals ``.sto`` (task mode) or a coordinates ``.mot``/``.sto``.
        config: Settings.
        tasks: OpenSim CMC task set (joint mode: kp, kv, on/active per coordinate).
        external_loads: OpenSim ExternalLoads XML.
        actuators: OpenSim CMC actuator force set (residuals and reserves).

    Raises:
        TsmcError: A bad input or a failure of the simulation.
    """
    started = _time.perf_counter()
    problem = prepare_cmc(goals, plant, config=config, tasks=tasks,
                          external_loads=external_loads, actuators=actuators)
    return CmcRun(simulate_cmc(problem), Path(goals), started)


STORAGE_PARTS = ("controls", "states", "actuation_force", "task_errors")
"""The storage outputs of a CMC run, in the order they are written."""


def output_paths(run: CmcRun, outdir: str | Path, *, trial: str | None = None,
                 format: str = "sto") -> dict[str, Path]:
    """The files :func:`write_cmc` writes, in its order: each of :data:`STORAGE_PARTS`
    (``<trial>_<part>.sto`` or ``.csv``), then ``summary`` and ``report``."""
    outdir = Path(outdir)
    trial = trial or trial_name(run.goals)
    suffix = "csv" if format == "csv" else "sto"
    paths = {part: outdir / f"{trial}_{part}.{suffix}" for part in STORAGE_PARTS}
    paths["summary"] = outdir / f"{trial}_summary.json"
    paths["report"] = outdir / f"{trial}_report.md"
    return paths


def write_cmc(
    run: CmcRun, outdir: str | Path, *, trial: str | None = None, format: str = "sto",
) -> dict:
    """Write the storage files, then the summary JSON and the report.

    Storage files are ``<outdir>/<trial>_{controls,states,actuation_force,task_errors}``
    (``.sto``, or ``.csv`` with ``format='csv'``), then ``<trial>_summary.json`` and
    ``<trial>_report.md``, all or none: a failure or an interrupt leaves ``outdir`` as it was
    (:func:`tsmc.io.atomic.output_set`).

    Args:
        run: From :func:`run_cmc`.
        outdir: Output folder (created).
        trial: File name prefix (default: :func:`trial_name` of ``run.goals``).
        format: ``'sto'`` or ``'csv'``.

    Returns:
        The summary written; its ``wall_s`` spans ``run.started`` to just before the
        summary is written [s].
    """
    result = run.result
    trial = trial or trial_name(run.goals)
    paths = output_paths(run, outdir, trial=trial, format=format)
    tables = result.tables()
    with output_set():
        for part in STORAGE_PARTS:
            write_storage(paths[part], tables[part], name=f"{trial}_{part}", format=format,
                          metadata=result.metadata)
        wall = _time.perf_counter() - run.started
        summary = result.summary(wall)
        with atomic_text(paths["summary"]) as handle:
            handle.write(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        with atomic_text(paths["report"]) as handle:
            handle.write(result.report(wall, trial))
    return summary
