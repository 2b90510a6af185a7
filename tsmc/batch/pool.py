"""Local worker processes (``python -m tsmc.batch.worker``) that run tasks and survive their
deaths.

:class:`LocalWorkers` holds up to ``jobs`` workers, each with one math-library thread
(:data:`tsmc.batch.worker.THREAD_VARIABLES`). :meth:`LocalWorkers.run` gives each worker
one task at a time through its stdin and reads the task's rows from its stdout. A worker
that dies (a crash, the out-of-memory killer) fails only the task it held, with the signal
or exit code and the end of its stderr as the reason; a new worker takes its place. The
workers stay up between runs, with what their steps imported (numpy, pandas, SciPy,
MuJoCo: about a second of start-up each), until :meth:`LocalWorkers.close`. A run that
ends by an exception (``KeyboardInterrupt``, SIGTERM's) closes the stdin of the workers
that hold a task, so that each rolls back the step it is writing and exits, and waits for
them.
"""

from __future__ import annotations

import contextlib
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from typing import IO, Any

from tsmc.batch.worker import THREAD_VARIABLES

Rows = list[dict[str, Any]]
Failed = Callable[[int, str], Rows]
"""``failed(index, reason)``: the rows of the task ``index`` whose worker died."""
_STOP_WAIT_S = 30.0


class _Worker:
    """One worker process and the task it holds."""

    def __init__(self) -> None:
        env = dict(os.environ, MUJOCO_GL="disable", PYTHONUNBUFFERED="1")
        env.update(dict.fromkeys(THREAD_VARIABLES, "1"))
        self.stderr: IO[bytes] = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tsmc.batch.worker"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self.stderr, env=env, text=True, bufsize=1)
        self.task: int | None = None

    def send(self, index: int, task: dict) -> None:
        self.task = index
        assert self.process.stdin is not None
        with contextlib.suppress(BrokenPipeError):  # it died: its stdout tells
            self.process.stdin.write(json.dumps(task) + "\n")
            self.process.stdin.flush()

    def death(self) -> str:
        """Why the worker ended: its signal or exit code and the end of its stderr."""
        code = self.process.wait()
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            how = f"killed by {name}" + (" (out of memory?)" if -code == signal.SIGKILL else "")
        else:
            how = f"exit code {code}"
        self.stderr.seek(0)
        tail = " ".join(self.stderr.read().decode(errors="replace").split()[-30:])
        return f"worker died: {how}" + (f"; stderr: {tail}" if tail else "")

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            assert self.process.stdin is not None
            self.process.stdin.close()

    def wait(self) -> None:
        try:
            self.process.wait(timeout=_STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.stderr.close()
        if self.process.stdout is not None:
            self.process.stdout.close()


def _end(workers: Sequence[_Worker]) -> None:
    """Close the stdin of each of ``workers``, then wait for each to exit."""
    for worker in workers:
        worker.stop()
    for worker in workers:
        worker.wait()


class LocalWorkers:
    """Up to ``jobs`` local worker processes, kept between runs (see the module notes).

    ``with LocalWorkers(2) as workers: tsmc.batch.run(study, out, workers=workers)``; a
    second run on the same workers skips their start-up. Not for use by two runs at once.
    """

    def __init__(self, jobs: int) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1, not {jobs}")
        self.jobs = jobs
        self._idle: list[_Worker] = []

    def __enter__(self) -> LocalWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def pids(self) -> tuple[int, ...]:
        """The process ids of the workers up between runs."""
        return tuple(worker.process.pid for worker in self._idle)

    def close(self) -> None:
        """End the workers (they exit when their stdin closes); a later run starts new ones."""
        idle, self._idle = self._idle, []
        _end(idle)

    def _take(self) -> _Worker:
        """An idle worker that is still alive, or a new one."""
        while self._idle:
            worker = self._idle.pop()
            if worker.process.poll() is None:
                return worker
            worker.wait()
        return _Worker()

    def run(self, tasks: Sequence[dict], *, failed: Failed,
            order: Sequence[int] | None = None) -> Iterator[tuple[int, Rows]]:
        """Run ``tasks``; yields ``(index, rows)`` as each ends.

        ``failed(index, reason)`` gives the rows of a task whose worker died; ``order`` is
        the order in which the tasks are handed out (default: theirs).
        """
        pending = list(range(len(tasks)) if order is None else order)[::-1]
        busy: list[_Worker] = []
        selector = selectors.DefaultSelector()

        def hand(worker: _Worker) -> None:
            index = pending.pop()
            worker.send(index, tasks[index])
            if worker not in busy:
                busy.append(worker)
                selector.register(worker.process.stdout, selectors.EVENT_READ, worker)

        completed = False
        try:
            for _ in range(min(self.jobs, len(tasks))):
                hand(self._take())
            while busy:
                for key, _ in selector.select():
                    worker = key.data
                    index = worker.task
                    line = worker.process.stdout.readline()
                    try:
                        rows = json.loads(line) if line else None
                    except ValueError:
                        rows = None
                    if rows is None or not pending:
                        selector.unregister(worker.process.stdout)
                        busy.remove(worker)
                    if rows is None:  # the worker died with its task
                        reason = worker.death()
                        worker.wait()
                        if pending:
                            hand(_Worker())
                        yield index, failed(index, reason)
                        continue
                    if pending:
                        hand(worker)
                    else:
                        self._idle.append(worker)
                    yield index, rows
            completed = True
        finally:
            selector.close()
            if not completed:  # each rolls back the step it is writing
                _end(busy)

