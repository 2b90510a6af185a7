"""Run a study: its trials in parallel on local workers or a Dask cluster, then its table.

:func:`run` reads the study (:func:`tsmc.batch.study.read_study`), keeps the trials of a
shard when asked, makes one task per trial (:func:`tasks`), after one per subject that
scales its model (:func:`subject_tasks`), and runs them, the costliest first
(:func:`longest_first`): on local worker processes (:class:`tsmc.batch.pool.LocalWorkers`:
``jobs`` of them for the run, its scales and its trials, or given ones kept between runs)
or, given a ``distributed.Client``, as tasks of its Dask cluster, the same function
(:func:`tsmc.batch.worker.run_trial`) either way. A task that the cluster loses (its
worker died more often than the scheduler's ``allowed-failures``) or that raises fails
only its trial. At the end it writes the study table (:mod:`tsmc.batch.summary`).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tsmc
from tsmc.batch.pool import LocalWorkers
from tsmc.batch.steps import estimated_cost, scaled_model
from tsmc.batch.study import Study, TrialPlan, read_study
from tsmc.batch.summary import write_tables
from tsmc.batch.worker import one_line, row, run_trial
from tsmc.errors import InputError
from tsmc.io.destinations import check_output_folder

Progress = Callable[[int, int, float], None]
"""``progress(steps_done, steps_total, elapsed_s)``, called at the start and as each trial
ends."""


@dataclass(frozen=True)
class BatchResult:
    """What a batch run did.

    Attributes:
        rows: The study table's rows (:mod:`tsmc.batch.summary`), in the study's order.
        tables: The files written: ``csv``, ``json`` and ``report``.
        wall_s: Wall time of the run [s].
    """

    rows: tuple[dict[str, Any], ...]
    tables: dict[str, Path]
    wall_s: float

    @property
    def failed(self) -> int:
        """How many trial steps failed."""
        return sum(r["status"] == "failed" for r in self.rows)


def parse_shard(text: str) -> tuple[int, int]:
    """``'i/N'`` (1 ≤ i ≤ N) as ``(i, N)``; :class:`InputError` otherwise."""
    try:
        i, n = (int(part) for part in text.split("/"))
    except ValueError:
        i = n = 0
    if not 1 <= i <= n:
        raise InputError(f"--shard {text!r}: expected i/N with 1 <= i <= N, e.g. 1/4")
    return i, n


def tasks(trials: tuple[TrialPlan, ...], out: Path, *, force: bool) -> list[dict]:
    """The task of each trial (JSON-ready; see :func:`tsmc.batch.worker.run_trial`)."""
    return [{"out": str(out), "subject": t.subject, "trial": t.name, "force": force,
             "steps": [{"name": s.name, "argv": list(s.argv), "source": s.source}
                       for s in t.steps]} for t in trials]


def subject_tasks(trials: tuple[TrialPlan, ...], out: Path, *, force: bool) -> list[dict]:
    """The scale task of each subject of ``trials`` that has a ``scale_setup``, in their
    order (the trial ``""``: its folder is ``OUT/<subject>/scale/``)."""
    setups = {t.subject: t.scale_setup for t in trials if t.scale_setup is not None}
    return [{"out": str(out), "subject": subject, "trial": "", "force": force,
             "steps": [{"name": "scale", "argv": [], "source": setup}]}
            for subject, setup in setups.items()]


def _failed_rows(task: dict, reason: str) -> list[dict[str, Any]]:
    return [row(task["subject"], task["trial"], s["name"], "failed", reason=reason)
            for s in task["steps"]]


def longest_first(work: list[dict]) -> list[int]:
    """The task indices by :func:`tsmc.batch.steps.estimated_cost`, largest first (ties in
    the study's order), the order in which workers take them: long trials started last
    would leave the other workers idle at the end."""
    return sorted(range(len(work)), key=lambda k: -estimated_cost(work[k]["steps"]))


def _run_dask(client: Any, work: list[dict]):
    """Yield ``(index, rows)`` of each task as the cluster finishes it (the costlier first:
    :func:`longest_first`, as Dask priorities)."""
    from distributed import as_completed

    order = longest_first(work)
    futures = {client.submit(run_trial, work[k], pure=False, retries=0,
                             priority=len(order) - rank): k
               for rank, k in enumerate(order)}
    try:
        for future in as_completed(futures):
            k = futures[future]
            try:
                yield k, future.result()
            except Exception as exc:
                yield k, _failed_rows(work[k], f"task lost on the cluster: {one_line(exc)}")
    finally:
        client.cancel(list(futures))


def connect(address: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``.

    Raises:
        InputError: Dask is not installed, or no scheduler answers at ``address``.
    """
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'tsmc[distributed]'") from None
    try:
        return Client(address, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {address}: no Dask scheduler answers ({exc})") from None


def _run_tasks(scales: list[dict], work: list[dict], out: Path, *, client: Any,
               workers: LocalWorkers | None, progress: Progress | None,
               started: float) -> tuple[dict[str, Any], ...]:
    """Run every subject's scale (``scales``), then the trials (``work``) of the subjects
    whose scale did not fail, on the cluster of ``client`` or on ``workers``; the rows,
    scales first, each in its list's order."""
    total = sum(len(t["steps"]) for t in (*scales, *work))
    done = 0

    def execute(batch: list[dict]) -> dict[int, list[dict[str, Any]]]:
        nonlocal done
        if client is not None:
            finished = _run_dask(client, batch)
        else:
            finished = workers.run(batch, order=longest_first(batch),
                                   failed=lambda k, reason: _failed_rows(batch[k], reason))
        results = {}
        for k, rows in finished:
            results[k] = rows
            done += len(rows)
            if progress is not None:
                progress(done, total, time.perf_counter() - started)
        return results

    if progress is not None:
        progress(0, total, time.perf_counter() - started)
    scaled = execute(scales)  # every subject's scale before its trials
    rows_of: dict[int, list[dict[str, Any]]] = {}
    models: dict[str, str | None] = {}
    for k, task in enumerate(scales):
        ok = scaled[k][0]["status"] != "failed"
        models[task["subject"]] = str(scaled_model(
            task["steps"][0]["source"], out / task["subject"] / "scale")) if ok else None
    runnable = []
    for k, task in enumerate(work):
        if task["subject"] not in models:
            runnable.append(k)
        elif models[task["subject"]] is None:
            rows_of[k] = _failed_rows(task, f"not run: the scale of subject {task['subject']} "
                                      "failed")
            done += len(rows_of[k])
        else:
            task["scaled_model"] = models[task["subject"]]
            runnable.append(k)
    for j, found in execute([work[k] for k in runnable]).items():
        rows_of[runnable[j]] = found
    return (*(r for k in range(len(scales)) for r in scaled[k]),
            *(r for k in range(len(work)) for r in rows_of[k]))


def run(study: str | Path | Study, out: str | Path, client: Any = None, *,
        jobs: int | None = None, workers: LocalWorkers | None = None, force: bool = False,
        shard: tuple[int, int] | None = None, progress: Progress | None = None) -> BatchResult:
    """Run every trial step of ``study`` into ``out`` and write the study table.

    Args:
        study: A study file (:mod:`tsmc.batch.study`) or a :class:`Study` read from one.
        out: Output folder: ``<subject>/<trial>/<step>/`` each with the files of its
            subcommand, ``<subject>/<trial>/<step>.log``, the manifest
            (:mod:`tsmc.batch.manifest`) and the study table.
        client: A ``distributed.Client``: run the trials on its cluster; ``None``: on
            local worker processes.
        jobs: Local worker processes, started for this run and ended after it (default:
            the number of cores); without ``client`` or ``workers``.
        workers: Local worker processes kept between runs (a run on them skips their
            start-up); without ``client`` or ``jobs``.
        force: Run every step, up to date or not.
        shard: ``(i, N)``: only the trials ``i, i + N, i + 2N, …`` (1-based, in the
            study's order); the table files are then ``study_summary.shard<i>of<N>.csv``
            and so on.
        progress: Called as each trial ends (:data:`Progress`).

    Returns:
        The rows, the table files and the wall time; ``failed`` counts the failed steps.

    Raises:
        TsmcError: A bad study file or an unusable output folder (before any step runs).
        ValueError: More than one of ``client``, ``jobs`` and ``workers``.
    """
    started = time.perf_counter()
    if sum(x is not None for x in (client, jobs, workers)) > 1:
        raise ValueError("give at most one of client, jobs and workers")
    study = study if isinstance(study, Study) else read_study(study)
    out = Path(os.path.abspath(out))
    check_output_folder(out, option="-o/--outdir")
    trials = study.trials
    suffix = ""
    if shard is not None:
        i, n = shard
        trials = trials[i - 1::n]
        suffix = f".shard{i}of{n}"
    work, scales = tasks(trials, out, force=force), subject_tasks(trials, out, force=force)
    with contextlib.ExitStack() as stack:
        if client is None and workers is None:  # the same workers for scales and trials
            workers = stack.enter_context(LocalWorkers(jobs or os.cpu_count() or 1))
        rows = _run_tasks(scales, work, out, client=client, workers=workers,
                          progress=progress, started=started)
    tables = write_tables(out, rows, study=study.path, tsmc_version=tsmc.__version__,
                          suffix=suffix)
    return BatchResult(rows, tables, time.perf_counter() - started)
