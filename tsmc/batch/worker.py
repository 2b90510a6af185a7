"""One trial's steps in order, in one process: the task that local workers and Dask run.

:func:`run_trial` takes a task (a JSON-ready dict made by :func:`tsmc.batch.runner.tasks`:
the output folder, the subject, the trial, ``force``, each step's name, arguments and
input, and the subject's ``scaled_model`` when it has one) and returns one study-table
row per step. Each step runs in ``OUT/<subject>/<trial>/<step>/`` unless it is up to date
(:func:`tsmc.batch.manifest.is_up_to_date`, status ``skipped``); its outputs appear all or
none (:func:`tsmc.io.atomic.output_set`), then its manifest entry (a step stopped between
the two, by SIGTERM say, removes its outputs: only a recorded step leaves files). A step
that raises is
``failed`` with a one-line reason and the traceback in ``OUT/<subject>/<trial>/<step>.log``
(every step writes that log: the equivalent command, the status, warnings); the steps
after it are ``failed`` with the reason that it failed, and the trial's other work and
every other trial go on. A subject's scale is a task of its own with the trial ``""``:
``OUT/<subject>/scale/``.

``python -m tsmc.batch.worker`` is a local worker: it reads one task a line (JSON) on
stdin and writes each task's rows as one line on its original stdout (what the steps
print goes to stderr). When stdin closes, because the batch finished or its process died,
it ends as on SIGTERM: a step being written is rolled back. It then flushes its streams and
leaves by ``os._exit``, as :mod:`multiprocessing`'s workers do: every output is written by
then, and the interpreter's teardown of the modules the steps loaded (pandas, SciPy,
MuJoCo: about half a second) would only delay the end of the batch.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import shutil
import signal
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path
from typing import Any

import tsmc
from tsmc.batch.manifest import (
    entry_path,
    input_hashes,
    is_up_to_date,
    output_hashes,
    read_entry,
    step_key,
    write_entry,
)
from tsmc.batch.steps import (
    METRICS,
    STEPS,
    SUBJECT_STEPS,
    chained_inputs,
    command_line,
    parse_step,
    products,
    summary_metrics,
)
from tsmc.errors import TsmcError
from tsmc.io.atomic import STAGING_PREFIX, atomic_text
from tsmc.pipelines.options import PATH_OPTIONS

KINDS = {**SUBJECT_STEPS, **STEPS}
"""Every step a task can hold: a subject's (scale) or a trial's."""

ROW_KEYS = ("subject", "trial", "step", "status", "wall_s", *METRICS, "reason", "log")
"""The columns of the study table, in order."""

_FILE_DESTS = frozenset(name.replace("-", "_") for name in PATH_OPTIONS)

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables that pin a worker's math libraries to one thread."""


class Terminated(BaseException):
    """Raised in a local worker by SIGTERM (a ``BaseException``: steps roll back)."""


def one_line(exc: BaseException) -> str:
    """The one-line reason of a failure."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if isinstance(exc, TsmcError) else f"internal error: {type(exc).__name__}: {text}"


def row(subject: str, trial: str, step: str, status: str, **values: Any) -> dict[str, Any]:
    """A study-table row with every column of :data:`ROW_KEYS` (``None`` where unknown)."""
    out = dict.fromkeys(ROW_KEYS)
    out.update(subject=subject, trial=trial, step=step, status=status, **values)
    return out


def _remove_stale_staging(folder: Path) -> None:
    """Remove staging folders left in ``folder`` by a process that was killed."""
    if folder.is_dir():
        for path in folder.glob(f"{STAGING_PREFIX}*"):
            shutil.rmtree(path, ignore_errors=True)


def _run_step(task: dict, step: dict, folders: dict[str, Path],
              produced: dict[str, dict[str, Path]]) -> dict[str, Any]:
    """Run ``step`` (or skip it, up to date) and return its row; when it ends ``ok`` or
    ``skipped``, ``produced[step]`` gets what later steps take from it."""
    out, subject, trial = Path(task["out"]), task["subject"], task["trial"]
    kind = KINDS[step["name"]]
    folder = folders[kind.name]
    log = Path(subject) / trial / f"{kind.name}.log"
    argv = list(step["argv"])
    chained = None
    if kind.name in STEPS:
        chained, more = chained_inputs(kind.name, produced, argv)
        argv += more  # the scaled model, rra's adjusted model, c3d's external loads
    source = Path(step["source"]) if step["source"] is not None else chained
    lines = [command_line(kind, source, argv, folder)]
    started = time.perf_counter()
    status, values = "ok", {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            args = parse_step(kind, argv)
            files = {k: v for k, v in vars(args).items()
                     if k in _FILE_DESTS and isinstance(v, str)}
            inputs = input_hashes({**files, "source": source})
            key = step_key(tsmc.__version__, kind.name, args, inputs)
            entry_file = entry_path(out, subject, trial, kind.name)
            entry = read_entry(entry_file)
            if not task["force"] and is_up_to_date(entry, key, folder):
                status = "skipped"
                recorded = entry.get("row", {})
                values = {k: recorded.get(k) for k in ("wall_s", *METRICS)}
                produced[kind.name] = products(kind.name, args, source, folder)
            else:
                for stale in (folder, folder.parent, entry_file.parent):
                    _remove_stale_staging(stale)
                summary = kind.run(args, source, folder)
                try:
                    values = {"wall_s": time.perf_counter() - started,
                              **summary_metrics(summary)}
                    write_entry(entry_file, key=key, version=tsmc.__version__,
                                options=argv, inputs=inputs,
                                outputs=output_hashes(folder),
                                row=row(subject, trial, kind.name, "ok", **values,
                                        log=str(log)))
                except BaseException:  # outputs without an entry would look finished
                    shutil.rmtree(folder, ignore_errors=True)
                    raise
            produced[kind.name] = products(kind.name, args, source, folder)
        except Exception as exc:
            status, values = "failed", {"reason": one_line(exc),
                                        "wall_s": time.perf_counter() - started}
            lines.append(traceback.format_exc().rstrip())
    lines.insert(1, f"status: {status}")
    lines += [f"warning: {w.category.__name__}: {w.message}" for w in caught]
    with atomic_text(out / log) as handle:
        handle.write("\n".join(lines) + "\n")
    return row(subject, trial, kind.name, status, **values, log=str(log))


def run_trial(task: dict) -> list[dict[str, Any]]:
    """Run a trial's steps in order (see the module notes); one row per step."""
    import numpy  # noqa: F401  (loads the BLAS that threadpool_limits pins)
    from threadpoolctl import threadpool_limits

    out = Path(task["out"]) / task["subject"] / task["trial"]
    folders = {name: out / name for name in KINDS}
    rows: list[dict[str, Any]] = []
    produced: dict[str, dict[str, Path]] = {}
    if task.get("scaled_model"):
        produced["scale"] = {"model": Path(task["scaled_model"])}
    with threadpool_limits(limits=1):
        for step in task["steps"]:
            if rows and rows[-1]["status"] == "failed":
                rows.append(row(task["subject"], task["trial"], step["name"], "failed",
                                reason=f"not run: step {rows[-1]['step']} failed"))
                continue
            rows.append(_run_step(task, step, folders, produced))
    return rows


def _read_stdin(tasks: queue.Queue) -> None:
    """Put each line of stdin on ``tasks``; at its end, end this process as SIGTERM does."""
    for line in sys.stdin:
        tasks.put(line)
    os.kill(os.getpid(), signal.SIGTERM)


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


def main() -> int:
    """The local worker's loop (see the module notes)."""
    protocol = os.fdopen(os.dup(sys.stdout.fileno()), "w", encoding="utf-8")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    signal.signal(signal.SIGTERM, _terminate)
    tasks: queue.Queue = queue.Queue()
    with contextlib.suppress(Terminated, KeyboardInterrupt, BrokenPipeError):
        threading.Thread(target=_read_stdin, args=(tasks,), daemon=True).start()
        while True:
            rows = run_trial(json.loads(tasks.get()))
            protocol.write(json.dumps(rows) + "\n")
            protocol.flush()
    with contextlib.suppress(BrokenPipeError):
        protocol.close()
    return 0


if __name__ == "__main__":
    for variable in THREAD_VARIABLES:
        os.environ.setdefault(variable, "1")
    os.environ.setdefault("MUJOCO_GL", "disable")
    code = main()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)
